"""What `dvc repro` costs: wall time and peak memory per stage from a clean state, and with nothing changed."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path


def _timed(command: list[str], cwd: Path) -> tuple[float, float, str]:
    """Wall seconds, peak resident memory (MiB) of the command and its children, and its output."""
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    start = time.perf_counter()
    proc = subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    output = proc.stdout.read().decode()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{output}")
    return wall, usage.ru_maxrss / 1024, output


def scratch_clone(root: Path, target: Path) -> Path:
    """The working tree's tracked and unignored files in a fresh folder, with no DVC outputs or cache."""
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=root, capture_output=True, text=True, check=True
    ).stdout.split()
    for name in files:
        if (root / name).is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(root / name, target / name)
    subprocess.run(["git", "init", "-q"], cwd=target, check=True)
    return target


def pipeline(clone: Path, stages: list[str]) -> dict:
    """`dvc repro` from a clean state, one stage at a time in order, then a `dvc repro` with nothing changed."""
    dvc = [sys.executable, "-m", "dvc"]
    per_stage = {}
    for stage in stages:
        wall, peak, _ = _timed([*dvc, "repro", "--single-item", stage], clone)
        per_stage[stage] = {"wall_s": round(wall, 2), "peak_mib": round(peak, 1)}
    noop, _, out = _timed([*dvc, "repro"], clone)
    return {
        "stages": per_stage,
        "total_wall_s": round(sum(s["wall_s"] for s in per_stage.values()), 2),
        "peak_mib": max(s["peak_mib"] for s in per_stage.values()),
        "noop_repro_s": round(noop, 2),
        "noop_ran_nothing": "Running stage" not in out,
    }


def stage_order(clone: Path) -> list[str]:
    """Stage names in the order dvc.yaml lists them (its order is topological)."""
    import yaml

    return list(yaml.safe_load((clone / "dvc.yaml").read_text())["stages"])
