"""Stage `predictors_report`: the predictor study's comparison, from its trainings (`predictors@...`).

Every variant x seed x training-set size of `studies.predictors`, each trained by `aerofdi.studies.train`
on the pipeline's split. Sizes are healthy training samples: 5300 is the paper's training set (4 fault-free
stretches of different recordings), `full` the whole healthy training split. The linear model alone is the
`physics` row; it depends on neither size nor seed (its std is 0). Writes predictor_comparison.{json,md}
and the figures. The JSON is issue 15's contract, {"paper" | size | "full": {variant: {metric: {"mean",
"std", "n"}}}}, whose metric names are the stage's with `_` for `/` and the six sensors' means as
`test_rmse_true_mean`, `test_rmse_true_healthy`, `test_rmse_true_faults` (`contract_json`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from itertools import product

import mlflow
import pandas as pd

from aerofdi import paths
from aerofdi.atomic import atomic_dir, atomic_write_text
from aerofdi.config import load_params
from aerofdi.data.normalise import Scaler
from aerofdi.physics.model_file import load_linear_model
from aerofdi.predictor.data import load_split
from aerofdi.predictor.loss import gain_table
from aerofdi.predictor.plots import example_recording, plot_predictions, plot_size_curve
from aerofdi.studies import layout
from aerofdi.studies.params import PredictorStudy
from aerofdi.studies.provenance import provenance
from aerofdi.studies.scores import physics_metrics, read_outcome, spread_by_metric
from aerofdi.studies.targets import FAULTS, HEADLINE, HEALTHY, METHOD, MONO_CHECK, PAPER, target_table
from aerofdi.studies.tracking import resumed_study_run

STUDY = "predictors"
REPORT = paths.REPORTS / "predictor_comparison"  # .json and .md
FIGURES = paths.FIGURES / "predictor_study"
REFERENCE = "physics"


def grid_outcomes(grid: PredictorStudy) -> tuple[list[dict], list[str]]:
    """The outcomes of the grid's trainings that have run, and the stage names of those that have not: the
    report of a study that stopped part-way says what its figures rest on (each cell's n) and what is
    left, rather than waiting for all of it."""
    runs, missing = [], []
    for size, variant, seed in product(grid.sizes, grid.variants, grid.seeds):
        folder = layout.predictor_run(variant, seed, str(size))
        if (folder / layout.RUN_METRICS).is_file():
            runs.append(read_outcome(folder))
        else:
            missing.append(f"predictors@{folder.name}")
    return runs, missing


def summarise(runs: Sequence[Mapping], reference: Mapping[str, float]) -> dict:
    """{size: {variant: {metric: {"mean", "std", "n"}}}} over the seeds, and the linear model's row."""
    groups: dict[str, dict[str, list]] = {}
    for run in runs:
        groups.setdefault(run["size"], {}).setdefault(run["variant"], []).append(run["metrics"])
    physics = {k: {"mean": v, "std": 0.0, "n": 1} for k, v in reference.items()}
    return {
        size: {variant: spread_by_metric(seeds) for variant, seeds in variants.items()} | {REFERENCE: physics}
        for size, variants in groups.items()
    }


def contract_name(metric: str) -> str:
    """A stage metric's name in the report's JSON: `test/rmse_true_norm` is `test_rmse_true_mean`, its
    healthy and during-fault parts `test_rmse_true_healthy` and `test_rmse_true_faults`, and every other
    name has `_` for `/` (`test/mono_violation_pct` is `test_mono_violation_pct`)."""
    name = metric.replace("/", "_")
    suffixes = (("_norm_during_faults", "_faults"), ("_norm_healthy", "_healthy"), ("_norm", "_mean"))
    for stage, contract in suffixes if "_rmse" in name else ():
        if name.endswith(stage):
            return name.removesuffix(stage) + contract
    return name


def contract_json(summary: Mapping) -> dict:
    """The summary as issue 15's JSON: the paper's size as `paper`, the metrics under `contract_name`."""
    return {
        ("paper" if size == PAPER else size): {
            variant: {contract_name(k): v for k, v in row.items()} for variant, row in variants.items()
        }
        for size, variants in summary.items()
    }


def comparison_table(summary: Mapping) -> str:
    """The report's main table: RMSE against the truth (all, healthy, during faults) and the readings,
    consistency on the training probe and on the independent one, cost."""

    def cell(row: Mapping, key: str, digits: int = 4) -> str:
        v = row.get(key)
        if not v or v["mean"] != v["mean"]:
            return "–"
        return f"{v['mean']:.{digits}f} ± {v['std']:.{digits}f} ({v['n']})"

    columns = (
        (HEADLINE, 4),
        (HEALTHY, 4),
        (FAULTS, 4),
        ("test/rmse_norm", 4),
        ("val/rmse_true_norm", 4),
        ("test/mono_violation_pct", 3),
        (MONO_CHECK, 3),
        ("train_time_s", 0),
    )
    rows = [
        "| size | variant | test RMSE truth | healthy | during faults | test RMSE readings | val RMSE truth "
        "| mono % | mono % (independent probe) | train s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for size, variants in summary.items():
        for variant, row in variants.items():
            rows.append(f"| {size} | {variant} | " + " | ".join(cell(row, k, d) for k, d in columns) + " |")
    return "\n".join(rows)


def markdown(
    summary: Mapping, targets: str, samples: Mapping[str, float], steps: int, example: str, written: str
) -> str:
    floor = next(iter(summary.values()))[REFERENCE].get("test/noise_floor_norm", {}).get("mean", float("nan"))
    largest = max(samples, key=samples.get)
    return "\n".join(
        [
            "# Predictor comparison (`dvc repro studies/dvc.yaml:predictors_report`)",
            "",
            written,
            "",
            f"{steps} optimiser steps per training. RMSE in normalised units (z-scores of the healthy training "
            "data), mean over the six sensors; `truth` is against the virtual rig's noise-free signals, "
            "`readings` against the noisy measurements where the sensor is normal. Mean ± std over seeds "
            "(n in brackets). Healthy: where every sensor is normal; during faults: the other test samples. "
            "Mono: % of probe pairs violating a prior of params.yaml (dropout off), on the training's probe and "
            "on the independent one (other perturbation sizes and windows).",
            "",
            comparison_table(summary),
            "",
            f"## Issue 15's targets for {METHOD}",
            "",
            targets,
            "",
            f"Noise floor (readings against the truth where the sensor is normal, normalised, mean of the "
            f"sensors): test {floor:.4f}; a perfect predictor scores this against the readings.",
            "",
            "Healthy training samples per size: "
            + ", ".join(f"{k} {int(v)}" for k, v in samples.items())
            + ".",
            "",
            f"Figures: `{FIGURES.relative_to(paths.REPORTS)}/rmse_vs_size.png` (test RMSE against the truth by "
            f"training-set size), `{FIGURES.relative_to(paths.REPORTS)}/test_recording.png` (recording "
            f"{example}, the first seed of each variant at size {largest}; the analogue of the paper's Fig. 10).",
            "",
        ]
    )


def main() -> None:
    params = load_params(paths.PARAMS)
    grid = params.studies.predictors
    runs, missing = grid_outcomes(grid)
    scaler = Scaler.from_json(paths.SCALER)
    linear_model = load_linear_model(paths.LINEAR_MODEL)
    frames = {s: load_split(paths.PROCESSED, paths.PHYSICS, s, scaler) for s in ("val", "test")}
    gains = gain_table(linear_model, scaler)
    window, mono, priors = params.predictor.window, params.predictor.mono, params.predictor.priors
    reference = physics_metrics(frames, scaler, window, mono, priors, gains)
    summary = summarise(runs, reference)
    samples = {run["size"]: run["metrics"]["train_healthy_samples"] for run in runs}
    largest = max(samples, key=samples.get)
    example = example_recording(frames["test"])
    recording = str(example["recording"].iloc[0])
    first = {v: layout.predictor_run(v, grid.seeds[0], largest) / layout.EXAMPLE for v in grid.variants}
    written = provenance(paths.PROCESSED, paths.PHYSICS)
    written += " DVC reruns a training whose code, params or data differ from these."
    if missing:
        written += (
            f"\n\n**{len(missing)} of the grid's {len(runs) + len(missing)} trainings have not run**, so their "
            "cells rest on fewer seeds (n) or are absent: " + ", ".join(f"`{m}`" for m in missing) + ". "
            "`dvc repro studies/dvc.yaml:predictors_report` runs them and this report."
        )
    with atomic_dir(FIGURES) as figures:
        plot_size_curve(summary, samples, figures / "rmse_vs_size.png", HEADLINE)
        plot_predictions(
            example,
            {v: pd.read_parquet(f) for v, f in first.items()},
            scaler,
            figures / "test_recording.png",
            f"test recording {recording}, size {largest}, seed {grid.seeds[0]}",
        )
    atomic_write_text(
        REPORT.with_suffix(".json"), json.dumps(contract_json(summary), indent=1, sort_keys=True) + "\n"
    )
    atomic_write_text(
        REPORT.with_suffix(".md"),
        markdown(
            summary,
            target_table(runs, reference),
            samples,
            params.predictor.steps,
            recording,
            written,
        ),
    )
    with resumed_study_run(STUDY, params.tracking.experiment):
        mlflow.log_artifacts(str(FIGURES), artifact_path="figures")
        mlflow.log_artifact(str(REPORT.with_suffix(".md")))
    print(comparison_table(summary))


if __name__ == "__main__":
    main()
