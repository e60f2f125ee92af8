"""A sweep as docs/pipeline.md tells it: queued DVC experiments, compared in `dvc exp show` and MLflow."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow
SWEEP = {"wphy05": 0.5, "wphy2": 2.0}  # experiment name -> predictor.loss.w_phy


def sh(cwd: Path, *args: str) -> str:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    env["DVC_NO_ANALYTICS"] = "1"
    env.pop("MLFLOW_TRACKING_URI", None)  # the default store, which queued runs must find from their copies
    result = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)
    if result.returncode != 0:
        raise AssertionError(f"{args} failed:\n{result.stdout}\n{result.stderr}")
    return result.stdout


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    """A committed tiny-profile clone after two queued experiments ran to the end."""
    clone = tmp_path_factory.mktemp("sweep")
    for name in sh(ROOT, "git", "ls-files", "-co", "--exclude-standard").split():
        if (ROOT / name).is_file():
            (clone / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, clone / name)
    sh(clone, "git", "init", "-q")
    sh(clone, "aerofdi", "profile", "profiles/tiny.yaml")
    sh(clone, "git", "add", "-A")
    sh(clone, "git", "-c", "user.name=t", "-c", "user.email=t@example.org", "commit", "-qm", "tiny")
    for name, w_phy in SWEEP.items():
        sh(clone, "dvc", "exp", "run", "--queue", "-n", name, "-S", f"predictor.loss.w_phy={w_phy}")
    sh(clone, "dvc", "queue", "start", "-j", "1")
    deadline = time.monotonic() + 1800
    while re.search(r"\b(Queued|Running)\b", status := sh(clone, "dvc", "queue", "status")):
        assert time.monotonic() < deadline, f"the queue did not finish in 30 min:\n{status}"
        time.sleep(5)
    assert all(re.search(rf"\b{name}\b.*\bSuccess\b", status) for name in SWEEP), status
    return clone


def test_exp_show_has_each_experiment_with_its_setting_and_headline(swept):
    shown = json.loads(sh(swept, "dvc", "exp", "show", "--json"))
    found = {}
    for baseline in shown:
        for exp in baseline.get("experiments") or []:
            data = exp["revs"][0]["data"]
            w_phy = data["params"]["params.yaml"]["data"]["predictor"]["loss"]["w_phy"]
            metrics = data["metrics"]["reports/metrics/predictor.json"]["data"]
            found[exp["name"]] = (w_phy, metrics["pgnn/test/rmse_true_norm"])
    assert {name: w for name, (w, _) in found.items()} == SWEEP
    assert all(rmse > 0 for _, rmse in found.values())


def test_each_experiment_is_one_parent_run_in_mlflow_with_its_params_and_headline(swept):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{swept / 'mlflow.db'}")
    experiment = client.get_experiment_by_name("aerofdi")
    parents = client.search_runs(
        [experiment.experiment_id], filter_string="tags.`aerofdi.kind` = 'execution'"
    )
    by_name = {r.data.tags["dvc.exp_name"]: r for r in parents}
    assert set(by_name) == set(SWEEP)
    for name, w_phy in SWEEP.items():
        assert float(by_name[name].data.params["predictor.loss.w_phy"]) == w_phy
        assert by_name[name].data.metrics["pgnn/test/rmse_true_norm"] > 0


def test_the_winner_is_kept_as_a_branch_with_its_params_and_lock(swept):
    sh(swept, "dvc", "exp", "branch", "wphy2", "w-phy-2")
    params = yaml.safe_load(sh(swept, "git", "show", "w-phy-2:params.yaml"))
    assert params["predictor"]["loss"]["w_phy"] == 2.0
    assert "train_predictor" in yaml.safe_load(sh(swept, "git", "show", "w-phy-2:dvc.lock"))["stages"]
