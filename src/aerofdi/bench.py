"""Benchmarks: what the pipeline costs and how fast its parts run on this machine (never a test).

Each section returns a dict of figures; `run_bench` collects them with the machine they ran on.
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from aerofdi.channels import INPUTS, SAMPLE_RATE_HZ

DT = 1.0 / SAMPLE_RATE_HZ


def machine() -> dict:
    """CPU model, cores and torch threads: every figure is only meaningful with these."""
    import torch

    model = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "python": platform.python_version(),
        "torch": torch.__version__,
    }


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


def physics_simulation(model, n_samples: int = 1_000_000, seed: int = 0) -> dict:
    """Samples per second of the ZOH modal simulation against `control.forced_response` on the same inputs."""
    import control

    from aerofdi.physics.linear_model import discretise, to_control
    from aerofdi.physics.simulation import simulate

    rng = np.random.default_rng(seed)
    point = model.points[0]
    u = point.u0 + 0.01 * np.abs(point.u0 + 1) * np.cumsum(rng.standard_normal((n_samples, len(INPUTS))), 0) / 300
    discrete = discretise(model, DT)
    simulate(discrete, u[:1000], DT)  # warm the code path
    start = time.perf_counter()
    ours = simulate(discrete, u, DT)
    t_ours = time.perf_counter() - start
    system = to_control(discrete.points[0], DT)
    start = time.perf_counter()
    theirs = control.forced_response(system, U=(u - point.u0).T, X0=_equilibrium_deviation(discrete, u[0]))
    t_theirs = time.perf_counter() - start
    gap = np.abs(ours - (point.y0 + np.asarray(theirs.outputs).T)).max()
    return {
        "samples": n_samples,
        "ours_samples_per_s": round(n_samples / t_ours),
        "forced_response_samples_per_s": round(n_samples / t_theirs),
        "speedup": round(t_theirs / t_ours, 1),
        "max_abs_difference": float(gap),
    }


def _equilibrium_deviation(discrete, u_first):
    from aerofdi.physics.linear_model import solve_steady

    p = discrete.points[0]
    return solve_steady(np.eye(p.A.shape[0]) - p.A, p.B @ (u_first - p.u0))


def run_bench(root: Path, work: Path, with_pipeline: bool = True) -> dict:
    """Every section that can run here, with the machine; the pipeline one takes minutes."""
    from aerofdi.physics.model_file import load_linear_model

    report: dict = {"machine": machine()}
    if with_pipeline:
        clone = scratch_clone(root, work)
        stages = _stage_order(clone)
        report["pipeline"] = pipeline(clone, stages)
        model_file = clone / "models/linear_model.yaml"
    else:
        model_file = root / "models/linear_model.yaml"
    report["physics_simulation"] = physics_simulation(load_linear_model(model_file))
    return report


def _stage_order(clone: Path) -> list[str]:
    """Stage names in the order dvc.yaml lists them (its order is topological)."""
    import yaml

    return list(yaml.safe_load((clone / "dvc.yaml").read_text())["stages"])


def format_table(report: dict) -> str:
    m = report["machine"]
    lines = [f"machine: {m['cpu']}, {m['cores']} cores, torch {m['torch']} with {m['torch_threads']} threads", ""]
    lines.append(f"{'figure':48s} {'value':>14s}")
    if "pipeline" in report:
        p = report["pipeline"]
        for stage, s in p["stages"].items():
            lines.append(f"{'dvc repro: ' + stage + ' (s / peak MiB)':48s} {s['wall_s']:>7.1f} / {s['peak_mib']:>5.0f}")
        lines.append(f"{'dvc repro: total from a clean state (s)':48s} {p['total_wall_s']:>14.1f}")
        lines.append(f"{'dvc repro: nothing changed (s)':48s} {p['noop_repro_s']:>14.2f}")
    s = report["physics_simulation"]
    lines.append(f"{'physics simulation (samples/s)':48s} {s['ours_samples_per_s']:>14.3g}")
    lines.append(f"{'  control.forced_response (samples/s)':48s} {s['forced_response_samples_per_s']:>14.3g}")
    lines.append(f"{'  speed-up':48s} {s['speedup']:>14.1f}")
    return "\n".join(lines)
