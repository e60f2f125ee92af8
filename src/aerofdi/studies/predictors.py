"""`aerofdi study predictors`: every predictor variant, several seeds, several training-set sizes.

Each training is the pipeline's own `train_predictor` on the pipeline's split (data/processed,
data/physics), with only `variant`, `seed` and `train_samples` changed, so the rows differ by nothing
else. A finished training is kept as JSON under `reports/studies/predictors/runs/`, keyed by its params
and the md5 of its input data, so an interrupted study resumes where it stopped and a changed input
retrains. Every training is an MLflow run under one study run, with the stage's metric names.

Sizes: `paper` is the paper's training set (about 5,300 healthy samples, here 4 fault-free stretches of
different recordings); `full` is the whole healthy training split. The linear model alone is the
`physics` row; it does not depend on size or seed (its std is 0).
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.channels import SENSORS, physics_column
from aerofdi.config import load_params
from aerofdi.predictor.params import VARIANTS, PredictorParams

STUDY = "predictors"
RUNS = paths.REPORTS / "studies" / STUDY / "runs"
FIGURES = Path("figures") / "predictor_study"  # under the report's folder
REFERENCE = "physics"
# The two headline names the report's readers look for; every other metric keeps the stage's name.
RENAMED = {"rmse_norm": "rmse_mean", "rmse_true_norm": "rmse_true_mean"}


@dataclass(frozen=True)
class Size:
    """A training-set size of the study: its name, cap on healthy samples (None: all), and seeds."""

    name: str
    samples: int | None
    seeds: int


def parse_sizes(text: str, seeds: int, prefix: str = "") -> list[Size]:
    """`paper=5300,full` -> sizes; a bare number is named `<prefix><number>`, `full` means every sample."""
    sizes = []
    for item in filter(None, (t.strip() for t in text.split(","))):
        name, _, value = item.partition("=")
        value = value or name
        samples = None if value == "full" else int(value)
        sizes.append(Size(name if "=" in item or value == "full" else f"{prefix}{value}", samples, seeds))
    return sizes


def study_key(metric: str) -> str:
    """`test/rmse_norm` -> `test_rmse_mean`, `test/rmse_true_norm_N1` -> `test_rmse_true_norm_N1`."""
    split, _, name = metric.rpartition("/")
    name = RENAMED.get(name, name)
    return f"{split}_{name}" if split else name


def summarise(runs: Sequence[dict]) -> dict:
    """{size: {variant: {metric: {"mean", "std", "n"}}}} over the seeds of each (size, variant)."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for run in runs:
        groups.setdefault((run["size"], run["variant"]), []).append(run["metrics"])
    summary: dict = {}
    for (size, variant), seeds in groups.items():
        names = sorted(set().union(*seeds))
        summary.setdefault(size, {})[variant] = {
            name: seed_spread([m[name] for m in seeds if name in m]) for name in names
        }
    return summary


def seed_spread(values: list[float]) -> dict[str, float]:
    finite = np.asarray([v for v in values if v == v], dtype=float)
    if not finite.size:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {
        "mean": float(finite.mean()),
        "std": float(finite.std(ddof=1)) if finite.size > 1 else 0.0,
        "n": int(finite.size),
    }


def physics_metrics(
    frames: dict[str, pd.DataFrame], scaler, params: PredictorParams, table
) -> dict[str, float]:
    """The linear model alone, scored as the predictors are (its phys_* columns as the prediction)."""
    import torch

    from aerofdi.predictor.data import PHYSICS_SLICE, probe_batch, split_arrays
    from aerofdi.predictor.metrics import inconsistency_metrics, rmse_metrics
    from aerofdi.predictor.predict import prediction_column

    metrics: dict[str, float] = {}
    w, m = params.window, params.mono
    for split, frame in frames.items():
        predicted = pd.DataFrame({prediction_column(s): frame[physics_column(s)].to_numpy() for s in SENSORS})
        metrics |= rmse_metrics(frame, predicted, scaler, split)
        probes = probe_batch(split_arrays(frame), w.length, w.burn_in, m.probe_windows)
        physics: Callable[[torch.Tensor], torch.Tensor] = lambda x: x[..., PHYSICS_SLICE]  # noqa: E731
        metrics |= inconsistency_metrics(physics, probes, table, params.priors, m.levels, m.span, split)
        metrics |= noise_floor(frame, split)
    return {study_key(k): v for k, v in metrics.items()}


def noise_floor(frame: pd.DataFrame, split: str) -> dict[str, float]:
    """RMSE of the readings against the truth where the sensor is normal: what a perfect predictor scores
    against the readings (normalised, mean over the sensors as `rmse_norm`)."""
    from aerofdi.channels import NORMAL, fault_column, true_column

    if not all(true_column(s) in frame for s in SENSORS):
        return {}
    floors = []
    for s in SENSORS:
        ok = frame[fault_column(s)].to_numpy() == NORMAL
        floors.append(
            float(
                np.sqrt(np.mean((frame[s].to_numpy(float) - frame[true_column(s)].to_numpy(float))[ok] ** 2))
            )
        )
    return {f"{split}/noise_floor_norm": float(np.mean(floors))}


def data_md5(folders: Sequence[Path]) -> str:
    """One md5 of the study's inputs (processed data, physics predictions, scaler, linear model)."""
    from aerofdi.tracking import input_md5

    return hashlib.md5(json.dumps(input_md5(*folders), sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class Inputs:
    """What every training of the study shares: the pipeline's scaler, linear model and data."""

    scaler: object
    linear_model: object
    md5: str
    example: pd.DataFrame  # the test recording of the predicted-vs-measured figure
    physics_dir: Path = paths.PHYSICS
    runs_dir: Path = RUNS
    study: str = STUDY


def run_predictor_study(
    variants: Sequence[str],
    sizes: Sequence[Size],
    out_dir: Path = paths.REPORTS,
    steps: int | None = None,
    fresh: bool = False,
    progress: Callable[[str], None] = print,
) -> str:
    """Train what is not yet done, write the report and JSON, and return the report's main table."""
    import mlflow

    from aerofdi.data.normalise import Scaler
    from aerofdi.physics.model_file import load_linear_model
    from aerofdi.predictor.data import load_split
    from aerofdi.predictor.loss import gain_table
    from aerofdi.predictor.plots import example_recording
    from aerofdi.tracking import KIND_TAG, connect, git_state

    unknown = sorted(set(variants) - set(VARIANTS))
    if unknown:
        raise ValueError(f"unknown variants {unknown}: choose from {', '.join(VARIANTS)}")
    params = load_params(paths.PARAMS)
    base = params.predictor if steps is None else params.predictor.model_copy(update={"steps": steps})
    scaler = Scaler.from_json(paths.SCALER)
    linear_model = load_linear_model(paths.LINEAR_MODEL)
    frames = {s: load_split(paths.PROCESSED, paths.PHYSICS, s, scaler) for s in ("val", "test")}
    test = frames["test"]
    example = example_recording(test)
    shared = Inputs(
        scaler,
        linear_model,
        data_md5([paths.PROCESSED, paths.PHYSICS, paths.SCALER, paths.LINEAR_MODEL]),
        example,
    )
    reference = physics_metrics(frames, scaler, base, gain_table(linear_model, scaler))

    _, experiment_id = connect(params.tracking.experiment)
    runs = []
    tags = {KIND_TAG: "study", "aerofdi.study": STUDY, "aerofdi.data_md5": shared.md5} | git_state()
    with mlflow.start_run(experiment_id=experiment_id, run_name=f"study {STUDY}", tags=tags):
        for size in sizes:
            for variant in variants:
                for seed in range(size.seeds):
                    setting = base.model_copy(
                        update={"variant": variant, "seed": seed, "train_samples": size.samples}
                    )
                    runs.append(trial(setting, size.name, shared, fresh, progress))
        summary = summarise(runs)
        for size in summary:
            summary[size][REFERENCE] = {k: {"mean": v, "std": 0.0, "n": 1} for k, v in reference.items()}
        table = write_report(summary, runs, Path(out_dir), shared, base)
        mlflow.log_artifacts(str(Path(out_dir) / FIGURES), artifact_path="figures")
        mlflow.log_artifact(str(Path(out_dir) / "predictor_comparison.md"))
    return table


def trial(params: PredictorParams, size: str, shared: Inputs, fresh: bool, progress) -> dict:
    """One training: reused from its JSON when params and data are unchanged, else trained and saved."""
    import mlflow

    from aerofdi.predictor.model import load_predictor
    from aerofdi.predictor.predict import predict_recordings
    from aerofdi.predictor.train import HPARAMS, WEIGHTS, train_predictor
    from aerofdi.tracking import KIND_TAG, flatten, lightning_metrics_callback

    name = f"{size}-{params.variant}-s{params.seed}"
    key = hashlib.md5((params.model_dump_json() + shared.md5).encode()).hexdigest()
    saved = shared.runs_dir / f"{name}.json"
    if not fresh and saved.exists():
        done = json.loads(saved.read_text())
        if done.get("key") == key:
            progress(f"{name}: done before, reused")
            return done
    progress(f"{name}: training ({params.steps} steps)")
    shared.runs_dir.mkdir(parents=True, exist_ok=True)
    tags = {
        KIND_TAG: "study_run",
        "aerofdi.study": shared.study,
        "aerofdi.variant": params.variant,
        "aerofdi.size": size,
        "aerofdi.seed": str(params.seed),
    }
    with (
        tempfile.TemporaryDirectory(prefix="aerofdi-study-") as work,
        mlflow.start_run(run_name=name, nested=True, tags=tags),
    ):
        items = [
            (k, "" if v is None else str(v)) for k, v in flatten({"predictor": params.model_dump()}).items()
        ]
        for i in range(0, len(items), 100):  # MLflow caps a batch at 100 params
            mlflow.log_params(dict(items[i : i + 100]))
        metrics = train_predictor(
            params,
            paths.PROCESSED,
            shared.physics_dir,
            shared.scaler,
            shared.linear_model,
            Path(work),
            callbacks=[lightning_metrics_callback("pgnn")],
        )
        mlflow.log_metrics({f"pgnn/{k}": v for k, v in metrics.items() if v == v})
        if params.seed == 0:  # the figure's prediction, kept beside the run's JSON
            module = load_predictor(Path(work) / WEIGHTS, Path(work) / HPARAMS)
            p = params.predict
            predicted = predict_recordings(module, shared.example, p.chunk, p.warmup, p.batch_chunks)
            predicted.to_parquet(shared.runs_dir / f"{name}.example.parquet", index=False)
    done = {
        "key": key,
        "size": size,
        "variant": params.variant,
        "seed": params.seed,
        "metrics": {study_key(k): v for k, v in metrics.items()},
    }
    atomic_write_text(saved, json.dumps(done, indent=1, sort_keys=True) + "\n")
    progress(
        f"{name}: test RMSE against the truth (normalised) {done['metrics'].get('test_rmse_true_mean', float('nan')):.4f}"
    )
    return done


def write_report(
    summary: dict, runs: Sequence[dict], out_dir: Path, shared: Inputs, params: PredictorParams
) -> str:
    """predictor_comparison.{json,md} and the figures; returns the report's main table."""
    from aerofdi.predictor.plots import plot_predictions, plot_size_curve
    from aerofdi.tracking import git_state

    samples = {run["size"]: run["metrics"].get("train_healthy_samples") for run in runs}
    plot_size_curve(summary, samples, out_dir / FIGURES / "rmse_vs_size.png")
    largest = max((s for s in samples if samples[s]), key=lambda s: samples[s], default=None)
    examples = {v: shared.runs_dir / f"{largest}-{v}-s0.example.parquet" for v in summary.get(largest, {})}
    recording = str(shared.example["recording"].iloc[0])
    plot_predictions(
        shared.example,
        {v: pd.read_parquet(f) for v, f in examples.items() if f.exists()},
        shared.scaler,
        out_dir / FIGURES / "test_recording.png",
        f"test recording {recording}, size {largest}, seed 0",
    )
    atomic_write_text(
        out_dir / "predictor_comparison.json", json.dumps(summary, indent=1, sort_keys=True) + "\n"
    )
    table = _table(summary)
    state = git_state()
    lines = [
        "# Predictor comparison (`aerofdi study predictors`)",
        "",
        f"Commit {state['git.commit'][:10]}{' (dirty)' if state['git.dirty'] == 'true' else ''}, input data md5 "
        f"{shared.md5[:10]}, {params.steps} optimiser steps per training. RMSE in normalised units (z-scores of "
        "the healthy training data), mean over the six sensors; `truth` is against the virtual rig's noise-free "
        "signals, `readings` against the noisy measurements where the sensor is normal. Mean ± std over seeds "
        "(n in brackets). Mono: % of probe pairs violating a prior of params.yaml (dropout off).",
        "",
        table,
        "",
        "Noise floor (readings against the truth where the sensor is normal, normalised, mean of the sensors): "
        f"test {summary[next(iter(summary))][REFERENCE].get('test_noise_floor_norm', {}).get('mean', float('nan')):.4f}; "
        "a perfect predictor scores this against the readings.",
        "",
        "Healthy training samples per size: "
        + ", ".join(f"{k} {int(v)}" for k, v in samples.items() if v)
        + ".",
        "",
        f"Figures: `{FIGURES}/rmse_vs_size.png` (test RMSE against the truth by training-set size), "
        f"`{FIGURES}/test_recording.png` (recording {recording}, seed 0 of each variant at size {largest}; "
        "the analogue of the paper's Fig. 10).",
        "",
    ]
    atomic_write_text(out_dir / "predictor_comparison.md", "\n".join(lines))
    return table


def _table(summary: dict) -> str:
    def cell(row: dict, key: str, digits: int = 4) -> str:
        v = row.get(key)
        if not v or v["mean"] != v["mean"]:
            return "–"
        return f"{v['mean']:.{digits}f} ± {v['std']:.{digits}f} ({v['n']})"

    head = (
        "| size | variant | test RMSE truth | test RMSE readings | val RMSE truth | test mono % "
        "| train s |\n|---|---|---|---|---|---|---|"
    )
    rows = [head]
    for size, variants in summary.items():
        for variant, row in variants.items():
            rows.append(
                f"| {size} | {variant} | {cell(row, 'test_rmse_true_mean')} | {cell(row, 'test_rmse_mean')} "
                f"| {cell(row, 'val_rmse_true_mean')} | {cell(row, 'test_mono_violation_pct', 3)} "
                f"| {cell(row, 'train_time_s', 0)} |"
            )
    return "\n".join(rows)
