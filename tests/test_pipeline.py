"""End to end: `dvc repro` of the tiny profile in a scratch clone, on the virtual rig and on a rig folder."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from aerofdi.config import SPLITS

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def sh(cwd: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    env["DVC_NO_ANALYTICS"] = "1"
    result = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)
    if check and result.returncode != 0:
        raise AssertionError(f"{args} failed:\n{result.stdout}\n{result.stderr}")
    return result


def set_params(repo: Path, **sections) -> None:
    path = repo / "params.yaml"
    params = yaml.safe_load(path.read_text())
    for dotted, value in sections.items():
        section, key = dotted.split("__")
        params[section][key] = value
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def tree_md5(folder: Path) -> str:
    digest = hashlib.md5()
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            digest.update(path.relative_to(folder).as_posix().encode() + path.read_bytes())
    return digest.hexdigest()


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A scratch clone of the working tree with the tiny profile, after one `dvc repro`."""
    clone = tmp_path_factory.mktemp("clone")
    files = sh(ROOT, "git", "ls-files", "-co", "--exclude-standard").stdout.split()
    for name in files:
        if (ROOT / name).is_file():
            (clone / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, clone / name)
    sh(clone, "git", "init", "-q")
    sh(clone, "aerofdi", "profile", "profiles/tiny.yaml")
    sh(clone, sys.executable, "-m", "dvc", "repro")
    return clone


def test_repro_writes_splits_scaler_and_physics_metrics(repo):
    manifest = json.loads((repo / "data/interim/manifest.json").read_text())
    by_split = {s: {m["recording"] for m in manifest if m["split"] == s} for s in SPLITS}
    for split in SPLITS:
        frame = pd.read_parquet(repo / f"data/interim/{split}.parquet")
        assert set(frame["recording"].unique()) == by_split[split]
        assert len(frame) > 0
    assert all(r.startswith("holdout/") for r in by_split["holdout"])
    scaler = json.loads((repo / "models/scaler.json").read_text())
    assert set(scaler["mean"]) >= {"LM", "N1", "PH"}
    train = pd.read_parquet(repo / "data/processed/train.parquet")
    healthy = np.logical_and.reduce([train[c] == "normal" for c in train if c.startswith("fault_")])
    assert abs(train.loc[healthy, "N1"].mean()) < 1e-6
    metrics = json.loads((repo / "reports/metrics/physics.json").read_text())
    assert set(metrics) == set(SPLITS)
    assert metrics["test"]["N1"]["rmse"] > 0
    assert (repo / "models/linear_model.yaml").read_text().startswith("format: aerofdi-linear-model/1")


def test_no_recording_is_in_two_splits(repo):
    seen: dict[str, str] = {}
    for split in SPLITS:
        for rec in pd.read_parquet(repo / f"data/interim/{split}.parquet")["recording"].unique():
            assert rec not in seen, f"{rec} in {seen.get(rec)} and {split}"
            seen[rec] = split


def test_second_repro_does_nothing(repo):
    lock = (repo / "dvc.lock").read_text()
    out = sh(repo, sys.executable, "-m", "dvc", "repro").stdout
    assert "Running stage" not in out
    assert (repo / "dvc.lock").read_text() == lock


def stale_stages(repo: Path) -> set[str]:
    return set(json.loads(sh(repo, sys.executable, "-m", "dvc", "status", "--json").stdout))


CLASSIFY = {f"classify@{s}" for s in ("N1", "N2", "P31", "P6", "T25", "PH")}


def test_a_changed_param_makes_stale_only_the_stages_that_read_it(repo):
    set_params(repo, physics__operating_pla=[50.0])
    assert stale_stages(repo) == {"physics"}  # DVC re-runs what follows once physics' outputs change
    set_params(repo, physics__operating_pla=[52.5], classifier__seed=8)
    assert stale_stages(repo) == CLASSIFY
    set_params(repo, classifier__seed=7)
    assert stale_stages(repo) == set()


def test_predictor_residuals_and_one_cnn_per_sensor(repo):
    assert (repo / "models/predictor/predictor.pt").exists()
    predictor = json.loads((repo / "reports/metrics/predictor.json").read_text())
    assert predictor["pgnn/test/rmse_norm"] > 0
    residuals = pd.read_parquet(repo / "data/residuals/test.parquet")
    interim = pd.read_parquet(repo / "data/interim/test.parquet")
    assert len(residuals) == len(interim) and residuals.filter(like="residual_").notna().all().all()
    for sensor in ("N1", "N2", "P31", "P6", "T25", "PH"):
        assert (repo / f"models/cnn/{sensor}/cnn.pt").exists()
        metrics = json.loads((repo / f"reports/metrics/cnn_{sensor}.json").read_text())
        assert 0 <= metrics[f"cnn_{sensor}/test/balanced_accuracy"] <= 1


def test_every_stage_is_one_mlflow_run_under_the_execution(repo):
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{repo / 'mlflow.db'}")
    experiment = client.get_experiment_by_name("aerofdi")
    runs = client.search_runs([experiment.experiment_id])
    parents = [r for r in runs if r.data.tags.get("aerofdi.kind") == "execution"]
    stages = [r for r in runs if r.data.tags.get("aerofdi.kind") == "stage"]
    assert len(parents) == 1
    assert {r.data.tags["aerofdi.stage"] for r in stages} == {"physics", "train_predictor"} | {
        f"cnn_{s}" for s in ("N1", "N2", "P31", "P6", "T25", "PH")
    }
    assert all(r.data.tags["mlflow.parentRunId"] == parents[0].info.run_id for r in stages)
    physics = next(r for r in stages if r.data.tags["aerofdi.stage"] == "physics")
    assert "physics/test/rmse_N1" in physics.data.metrics
    assert physics.data.params["physics.model"] == "virtual"


def test_rig_folder_with_its_own_yaml_model_runs_the_same_pipeline(repo):
    from aerofdi.physics.model_file import save_linear_model
    from aerofdi.physics.virtual import virtual_linear_model

    bench = repo / "data/raw/bench_b"
    # Healthy runs without labels, as real rigs mostly record: the residual stage injects faults.
    sh(repo, "aerofdi", "simulate", "--out", str(bench), "--recordings", "10", "--duration", "60",
       "--faults", "0", "--format", "csv", "--seed", "11")
    save_linear_model(virtual_linear_model([48.0, 57.0]), repo / "data/raw/bench_b_model.yaml")
    set_params(repo, ingest__source="data/raw/bench_b", physics__model="data/raw/bench_b_model.yaml")
    out = sh(repo, sys.executable, "-m", "dvc", "repro").stdout
    assert "Running stage 'physics'" in out
    manifest = json.loads((repo / "data/interim/manifest.json").read_text())
    assert {m["recording"] for m in manifest} == {f"rig-011-{i:04d}" for i in range(10)}
    assert "faults injected" in out
    assert (repo / "data/residuals/injected_faults.json").exists()
    model = yaml.safe_load((repo / "models/linear_model.yaml").read_text())
    assert model["schedule"] == "LM" and len(model["points"]) == 2
    before = tree_md5(repo / "data/interim")

    # A bad file fails ingestion with the file, column and row, and the cache gives the data back.
    bad = pd.read_csv(bench / "rig-011-0003.csv")
    bad.loc[57, "P6"] = np.nan
    bad.to_csv(bench / "rig-011-0003.csv", index=False)
    broken = bench / "rig-011-0005.csv"
    broken.write_text(broken.read_text().replace("T25", "T2X", 1))
    result = sh(repo, sys.executable, "-m", "dvc", "repro", check=False)
    assert result.returncode != 0
    assert "rig-011-0003.csv: column P6, row 57: NaN or inf" in result.stderr
    assert "rig-011-0005.csv: column T25" in result.stderr
    assert "2 of 10 files failed" in result.stderr
    assert "dvc checkout" in result.stderr
    assert not list((repo / "data").glob(".interim*"))  # nothing half-written
    sh(repo, sys.executable, "-m", "dvc", "checkout", "data/interim")
    assert tree_md5(repo / "data/interim") == before
