"""Stage `physics_report`: does a multi-point linear model shrink the physics error, and help the PGNN?

For each linear model of `studies.physics.points` (`physics_model@<n>`), its error against the readings
and the noise-free truth, and the chosen predictor variants trained on its predictions with everything
else as in the pipeline (`physics_train@<n>-<variant>-<seed>`). `pgnn_lstm_paper` (w_phy = 1) shows
whether a better physics model makes the consistency term help. Writes physics_comparison.{json,md}:
{"<n>pt": {"points": [PLA...], "physics": {metric: value}, <variant>: {metric: {"mean", "std", "n"}}}}.
"""

from __future__ import annotations

import json
from collections.abc import Mapping

import mlflow

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.config import load_params
from aerofdi.studies import layout
from aerofdi.studies.scores import read_outcome, spread_by_metric
from aerofdi.studies.tracking import resumed_study_run

STUDY = "physics"
REPORT = paths.REPORTS / "physics_comparison"  # .json and .md
HEADLINE = "test/rmse_true_norm"
MONO = "test/mono_violation_pct"


def comparison_table(summary: Mapping) -> str:
    """One line per linear model: its own error, and each variant's error and consistency trained on it."""
    variants = sorted({v for row in summary.values() for v in row} - {"points", "physics"})
    head = "| physics model | PLA points | physics test RMSE truth | " + " | ".join(
        f"{v} test RMSE truth | {v} mono %" for v in variants
    )
    lines = [head + " |", "|" + "---|" * (3 + 2 * len(variants))]
    for name, row in summary.items():
        cells = [name, ", ".join(f"{p:g}" for p in row["points"]), f"{row['physics'][HEADLINE]:.4f}"]
        for v in variants:
            rmse, mono = row[v][HEADLINE], row[v][MONO]
            cells += [f"{rmse['mean']:.4f} ± {rmse['std']:.4f} ({rmse['n']})", f"{mono['mean']:.3f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown(summary: Mapping, steps: int) -> str:
    return "\n".join(
        [
            "# Physics model comparison (`dvc repro studies/dvc.yaml:physics_report`)",
            "",
            "The virtual rig linearised at the centres of n equal slices of its throttle range, blended "
            "piecewise-linearly by fuel flow LM. RMSE in normalised units, mean over the six sensors, against "
            f"the noise-free truth; predictors trained for {steps} optimiser steps on the whole healthy "
            "training split, mean ± std over seeds.",
            "",
            comparison_table(summary),
            "",
        ]
    )


def main() -> None:
    params = load_params(paths.PARAMS)
    grid = params.studies.physics
    summary = {}
    for n in grid.points:
        model = read_outcome(layout.physics_model(n))
        row = {"points": model["points"], "physics": model["metrics"]}
        for v in grid.variants:
            row[v] = spread_by_metric(
                [read_outcome(layout.physics_run(n, v, s))["metrics"] for s in grid.seeds]
            )
        summary[f"{n}pt"] = row
    atomic_write_text(REPORT.with_suffix(".json"), json.dumps(summary, indent=1, sort_keys=True) + "\n")
    atomic_write_text(REPORT.with_suffix(".md"), markdown(summary, params.predictor.steps))
    with resumed_study_run(STUDY, params.tracking.experiment):
        mlflow.log_artifact(str(REPORT.with_suffix(".md")))
    print(comparison_table(summary))


if __name__ == "__main__":
    main()
