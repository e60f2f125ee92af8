"""The way back after a failed stage, as the stage prints it: a committed tiny-profile state, a rig folder with
one bad file, a failed `dvc repro`, then exactly the printed commands, and the committed bytes are back."""

from __future__ import annotations

import hashlib
import json
import re
import shlex
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from aerofdi.stages import GIT_RESTORED, RESTORE_COMMANDS
from shell import sh
from test_pipeline import repo, set_params  # noqa: F401 (repo: the tiny profile after `dvc repro`)

ROOT = Path(__file__).resolve().parents[1]
RESTORED = ("data", "models", "reports")  # the outputs, DVC-cached and git-tracked, and the rig files


def md5s(clone: Path) -> dict[str, str]:
    """md5 of every file of the state, by its path in the repository."""
    return {
        p.relative_to(clone).as_posix(): hashlib.md5(p.read_bytes()).hexdigest()
        for folder in RESTORED
        for p in sorted((clone / folder).rglob("*"))
        if p.is_file()
    } | {name: hashlib.md5((clone / name).read_bytes()).hexdigest() for name in ("params.yaml", "dvc.lock")}


def dvc_status(clone: Path) -> str:
    return sh(clone, sys.executable, "-m", "dvc", "status", "dvc.yaml", "--json").stdout


def uncached_outputs(pipeline: dict) -> set[str]:
    """The paths of dvc.yaml's outputs, metrics and plots kept in git (`cache: false`), foreach expanded."""
    found = set()
    for stage in pipeline["stages"].values():
        items, body = (stage["foreach"], stage["do"]) if "foreach" in stage else ([None], stage)
        for kind in ("outs", "metrics", "plots"):
            for entry in body.get(kind, []):
                if isinstance(entry, dict):
                    (path, options), *_ = entry.items()
                    if options.get("cache") is False:
                        found |= {path.replace("${item}", str(i)) for i in items}
    return found


def test_every_output_dvc_cannot_restore_is_one_git_restores():
    gitted = [Path(p) for p in GIT_RESTORED]
    for path in uncached_outputs(yaml.safe_load((ROOT / "dvc.yaml").read_text())):
        assert any(Path(path).is_relative_to(p) for p in gitted), f"{path}: neither git nor DVC restores it"


def test_the_docs_give_the_way_back_the_stages_print():
    docs = (ROOT / "docs/pipeline.md").read_text()
    assert all(f"\n{command}\n" in docs for command in RESTORE_COMMANDS)


@pytest.mark.slow
def test_the_printed_way_back_after_a_bad_rig_file_restores_the_committed_data_models_and_metrics(
    repo,  # noqa: F811 (the fixture)
    tmp_path,
):
    sh(repo, "git", "add", "-A")
    sh(repo, "git", "-c", "user.name=t", "-c", "user.email=t@example.org", "commit", "-qm", "good state")
    before = md5s(repo)

    rig = tmp_path / "rig"  # a user's rig folder: some of the virtual rig's files, one with a NaN
    rig.mkdir()
    for path in sorted((repo / "data/raw/virtual").glob("*.parquet"))[:4]:
        shutil.copy2(path, rig / path.name)
    bad = sorted(rig.iterdir())[1]
    frame = pd.read_parquet(bad)
    frame.loc[57, "P6"] = np.nan
    frame.to_parquet(bad, index=False)
    set_params(repo, ingest__source=str(rig))
    failed = sh(repo, sys.executable, "-m", "dvc", "repro", check=False)
    assert failed.returncode != 0 and f"{bad.name}: column P6, row 57: NaN or inf" in failed.stderr
    assert "Running stage 'normalise'" not in failed.stdout
    # What the failure left: simulate re-ran for the new source, DVC deleted ingest's outputs.
    assert [p.name for p in (repo / "data/raw/virtual").iterdir()] == ["README.md"]
    assert not (repo / "reports/metrics/ingest.json").exists()

    printed = re.findall(r"^  ((?:git|dvc) .+)$", failed.stderr, flags=re.MULTILINE)
    assert printed == list(RESTORE_COMMANDS)
    for command in printed:
        sh(repo, *shlex.split(command))
    assert md5s(repo) == before
    assert sh(repo, "git", "status", "--porcelain").stdout == ""
    assert json.loads(dvc_status(repo)) == {}  # the pipeline up to date, as committed
