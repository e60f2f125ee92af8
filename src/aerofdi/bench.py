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


def predictor_training(root: Path, steps: int = 100, repeats: int = 2) -> dict:
    """`pgnn_lstm` steps through Lightning and through a plain PyTorch loop on the same module and batches.

    Both skip validation and checkpoints (the same work: forward, loss, backward, Adam, schedule), on the
    pipeline's own training windows. The monotonicity loss is priced as the ratio of a step with the
    params' schedule (from step 0), and with R_mono on every window of every step, to a step without it. Runs are
    interleaved and each figure is the fastest of `repeats`: other load on the cores only adds time.
    """
    import lightning as L
    import torch

    from aerofdi.config import load_params
    from aerofdi.normalise import Scaler
    from aerofdi.physics.model_file import load_linear_model
    from aerofdi.predictor.data import PredictorDataModule
    from aerofdi.predictor.loss import gain_table
    from aerofdi.predictor.params import resolve
    from aerofdi.predictor.train import build_module

    params = load_params(root / "params.yaml").predictor.model_copy(update={"variant": "pgnn_lstm"})
    if params.trainer.threads:
        torch.set_num_threads(params.trainer.threads)
    scaler = Scaler.from_json(root / "models/scaler.json")
    table = gain_table(load_linear_model(root / "models/linear_model.yaml"), scaler)
    data = PredictorDataModule.from_dirs(root / "data/processed", root / "data/physics", scaler, params.window)
    data.setup()

    def module(**mono):
        p = params.model_copy(update={"mono": params.mono.model_copy(update=mono)})
        L.seed_everything(params.seed, verbose=False)
        return build_module(p, resolve(p), table)

    def lightning(net) -> float:
        trainer = L.Trainer(
            accelerator="cpu", devices=1, max_steps=steps, limit_val_batches=0, logger=False,
            enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False, deterministic=True,
        )
        start = time.perf_counter()
        trainer.fit(net, train_dataloaders=data.train_dataloader())
        return time.perf_counter() - start

    def plain(net) -> float:
        optimiser = torch.optim.Adam(net.parameters(), lr=params.optimiser.lr)
        schedule = torch.optim.lr_scheduler.StepLR(optimiser, params.optimiser.period, params.optimiser.decay)
        net.train()
        start, step = time.perf_counter(), 0
        while step < steps:
            for batch in data.train_dataloader():
                loss, _, _ = net.loss_terms(batch, net.mono_due(step))
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                schedule.step()
                step += 1
                if step == steps:
                    break
        return time.perf_counter() - start

    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", ".*does not have many workers.*")
        runs = {
            "lightning": lambda: lightning(module(start=0)),  # the steady state: R_mono every `every` steps
            "plain": lambda: plain(module(start=0)),
            "no_mono": lambda: lightning(module(start=steps)),  # R_mono never due
            "mono_every_window": lambda: lightning(module(every=1, start=0, share=1.0)),
        }
        times = {name: float("inf") for name in runs}
        for _ in range(repeats):
            for name, go in runs.items():
                times[name] = min(times[name], go())
    t_lightning, t_plain, t_none, t_every = times.values()
    batch = params.window.batch_size
    steps_per_epoch = len(data.train_set) / batch
    return {
        "steps": steps,
        "train_windows": len(data.train_set),
        "lightning_s_per_step": round(t_lightning / steps, 4),
        "plain_s_per_step": round(t_plain / steps, 4),
        "lightning_overhead_pct": round(100 * (t_lightning / t_plain - 1), 1),
        "windows_per_s_lightning": round(steps * batch / t_lightning, 1),
        "windows_per_s_plain": round(steps * batch / t_plain, 1),
        "epoch_s_lightning": round(steps_per_epoch * t_lightning / steps, 1),
        "mono_cost_ratio": round(t_lightning / t_none, 2),
        "mono_every_window_cost_ratio": round(t_every / t_none, 2),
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
    report["predictor_training"] = predictor_training(clone if with_pipeline else root)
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
    t = report["predictor_training"]
    lines.append(f"{'predictor training, Lightning (windows/s)':48s} {t['windows_per_s_lightning']:>14.1f}")
    lines.append(f"{'  plain PyTorch loop (windows/s)':48s} {t['windows_per_s_plain']:>14.1f}")
    lines.append(f"{'  Lightning overhead (%)':48s} {t['lightning_overhead_pct']:>14.1f}")
    lines.append(f"{'  epoch, Lightning (s)':48s} {t['epoch_s_lightning']:>14.1f}")
    lines.append(f"{'  R_mono cost (x a step without it)':48s} {t['mono_cost_ratio']:>14.2f}")
    lines.append(f"{'  R_mono on every window (x)':48s} {t['mono_every_window_cost_ratio']:>14.2f}")
    return "\n".join(lines)
