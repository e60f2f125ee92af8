"""Benchmarks: what the pipeline costs and how fast its parts run on this machine (never a test).

Each section (`pipeline`, `physics`, `training`, `diagnosis`) returns a dict of figures; `run_bench`
collects them with the machine they ran on, and `format_table` prints them.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

from aerofdi import paths
from aerofdi.bench.diagnosis import HOURS, diagnosis_speed
from aerofdi.bench.physics import physics_simulation
from aerofdi.bench.pipeline import pipeline, scratch_clone
from aerofdi.bench.training import predictor_training
from aerofdi.tracking import git_state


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


def run_bench(root: Path, work: Path, with_pipeline: bool = True, hours=HOURS, steps: int = 100) -> dict:
    """Every section that can run here, with the machine; the pipeline one takes minutes."""
    from aerofdi.physics.model_file import load_linear_model

    report: dict = {"git": git_state()}  # the code measured: a scratch clone copies this working tree
    trained = root  # the folder whose data and models the speed sections use
    if with_pipeline:
        trained = scratch_clone(root, work)
        report["pipeline"] = pipeline(trained)
    report["physics_simulation"] = physics_simulation(load_linear_model(trained / paths.LINEAR_MODEL))
    report["predictor_training"] = predictor_training(trained, steps)
    report["diagnosis"] = diagnosis_speed(trained, hours)
    return {"machine": machine()} | report  # after the sections: the torch threads they ran with


def format_table(report: dict) -> str:
    m = report["machine"]
    git = report.get("git", {})
    commit = (
        git["git.commit"][:10] + (" (tree dirty)" if git["git.dirty"] == "true" else "")
        if git
        else "not recorded"
    )
    lines = [
        f"machine: {m['cpu']}, {m['cores']} cores, torch {m['torch']} with {m['torch_threads']} threads",
        f"commit: {commit}",
        "",
    ]
    lines.append(f"{'figure':48s} {'value':>14s}")
    if "pipeline" in report:
        p = report["pipeline"]
        for stage, s in p["stages"].items():
            lines.append(
                f"{'dvc repro: ' + stage + ' (s / peak MiB)':48s} {s['wall_s']:>7.1f} / {s['peak_mib']:>5.0f}"
            )
        lines.append(f"{'dvc repro: total from a clean state (s)':48s} {p['total_wall_s']:>14.1f}")
        lines.append(f"{'dvc repro: nothing changed (s)':48s} {p['noop_repro_s']:>14.2f}")
    s = report["physics_simulation"]
    lines.append(f"{'physics simulation, one point (samples/s)':48s} {s['ours_samples_per_s']:>14.3g}")
    lines.append(f"{'  control.forced_response (samples/s)':48s} {s['forced_response_samples_per_s']:>14.3g}")
    lines.append(f"{'  speed-up':48s} {s['speedup']:>14.1f}")
    if "scheduled_samples_per_s" in s:
        label = f"  scheduled, {s['scheduled_points']} points (samples/s)"
        lines.append(f"{label:48s} {s['scheduled_samples_per_s']:>14.3g}")
    t = report["predictor_training"]
    lines.append(f"{'predictor training, Lightning (windows/s)':48s} {t['windows_per_s_lightning']:>14.1f}")
    lines.append(f"{'  plain PyTorch loop (windows/s)':48s} {t['windows_per_s_plain']:>14.1f}")
    lines.append(f"{'  Lightning overhead (%)':48s} {t['lightning_overhead_pct']:>14.1f}")
    lines.append(f"{'  epoch, Lightning (s)':48s} {t['epoch_s_lightning']:>14.1f}")
    lines.append(f"{'  R_mono cost (x a step without it)':48s} {t['mono_cost_ratio']:>14.2f}")
    lines.append(f"{'  R_mono on every window (x)':48s} {t['mono_every_window_cost_ratio']:>14.2f}")
    d = report["diagnosis"]
    for length, row in d["lengths"].items():
        lines.append(
            f"{'diagnosis of ' + length + ' (s / x real time)':48s} "
            f"{row['wall_s']:>7.2f} / {row['real_time_factor']:>5.0f}"
        )
    hour = d["lengths"].get("1h")
    if hour:
        for step, seconds in hour["steps_s"].items():
            lines.append(f"{'  1h: ' + step + ' (s)':48s} {seconds:>14.3f}")
    core = d["every_core"]
    lines.append(
        f"{'diagnosis of 1h, ' + str(core['threads']) + ' threads (s / x real time)':48s} "
        f"{core['1h']['wall_s']:>7.2f} / {core['1h']['real_time_factor']:>5.0f}"
    )
    for history, row in d["streaming_1s_chunk"].items():
        label = f"streaming a 1-s chunk after {history} (median / p90 ms)"
        lines.append(f"{label:48s} {row['median_ms']:>7.1f} / {row['p90_ms']:>5.1f}")
    lines.append(f"{'  FLOP floor of 1h at the matmul rate (s)':48s} {d['hour_floor_s']:>14.3f}")
    lines.append(f"{'  matmul rate (GFLOP/s)':48s} {d['matmul_gflops']:>14.1f}")
    lines.append(
        f"{'  achieved: predictor / CNNs (GFLOP/s)':48s} "
        f"{d['achieved_gflops']['predictor']:>7.1f} / {d['achieved_gflops']['cnns']:>5.1f}"
    )
    return "\n".join(lines)
