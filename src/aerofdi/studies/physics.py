"""Stage `physics_report`: how does the linear model's quality move the physics error and the PGNN's?

For each linear model of `studies.physics.models` (`physics_model@<name>`), its error against the readings
and the noise-free truth, and the chosen predictor variants trained on its predictions with everything
else as in the pipeline (`physics_train@<name>-<variant>-<seed>`). More points should follow the engine
better; a model made to err on purpose shows whether the learned correction is capped by the model's
quality; `pgnn_lstm_paper` (w_phy = 1) shows whether a better model makes the consistency term help.
Writes physics_comparison.{json,md}: {"<name>": {"points": [PLA...], "gain", "lag",
"physics": {metric: value}, <variant>: {metric: {"mean", "std", "n"}}}}.
"""

from __future__ import annotations

import json
from collections.abc import Mapping

import mlflow

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.config import load_params
from aerofdi.studies import layout
from aerofdi.studies.provenance import provenance
from aerofdi.studies.scores import read_outcome, spread_by_metric
from aerofdi.studies.tracking import resumed_study_run

STUDY = "physics"
REPORT = paths.REPORTS / "physics_comparison"  # .json and .md
HEADLINE = "test/rmse_true_norm"
MONO_CHECK = "test/mono_violation_pct_check"  # on the probe the training never used


def comparison_table(summary: Mapping) -> str:
    """One line per linear model and predictor: the model's own error, then each variant trained on it."""
    keys = (HEADLINE, f"{HEADLINE}_healthy", f"{HEADLINE}_during_faults", MONO_CHECK)
    lines = [
        "| physics model | PLA points | gains x, lags x | predictor | test RMSE truth | healthy "
        "| during faults | mono % (independent probe) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, row in summary.items():
        points = ", ".join(f"{p:g}" for p in row["points"])
        points += f" | {row['gain']:g}, {row['lag']:g}"
        own = row["physics"]
        lines.append(
            f"| {name} | {points} | physics | "
            + " | ".join("–" if k == MONO_CHECK else f"{own.get(k, float('nan')):.4f}" for k in keys)
            + " |"
        )
        for v in sorted(set(row) - {"points", "gain", "lag", "physics"}):
            cells = []
            for k in keys:
                spread = row[v].get(k)
                digits = 3 if k == MONO_CHECK else 4
                cells.append(
                    "–"
                    if not spread
                    else f"{spread['mean']:.{digits}f} ± {spread['std']:.{digits}f} ({spread['n']})"
                )
            lines.append(f"| {name} | {points} | {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown(summary: Mapping, steps: int, written: str) -> str:
    return "\n".join(
        [
            "# Physics model comparison (`dvc repro studies/dvc.yaml:physics_report`)",
            "",
            written,
            "",
            "The virtual rig's nominal engine linearised at the centres of n equal slices of its throttle "
            "range, blended piecewise-linearly by fuel flow LM; the rig's unit is the production engine, so "
            "every model departs from it, the fewer points the more. A model with gains or lags other than "
            "1 was made to err on purpose: its steady-state gains and time constants scaled, as on a rig "
            "whose linear model is much poorer. RMSE in normalised units, mean over the "
            "six sensors, against the noise-free truth (healthy: where every sensor is normal; during "
            f"faults: the other test samples); predictors trained for {steps} optimiser steps on the whole "
            "healthy training split, mean ± std over seeds (n in brackets).",
            "",
            comparison_table(summary),
            "",
        ]
    )


def main() -> None:
    params = load_params(paths.PARAMS)
    grid = params.studies.physics
    summary = {}
    for name in grid.models:
        model = read_outcome(layout.physics_model(name))
        row = {k: model[k] for k in ("points", "gain", "lag")} | {"physics": model["metrics"]}
        for v in grid.variants:
            row[v] = spread_by_metric(
                [read_outcome(layout.physics_run(name, v, s))["metrics"] for s in grid.seeds]
            )
        summary[name] = row
    atomic_write_text(REPORT.with_suffix(".json"), json.dumps(summary, indent=1, sort_keys=True) + "\n")
    written = provenance(paths.PROCESSED, paths.SCALER)
    atomic_write_text(REPORT.with_suffix(".md"), markdown(summary, params.predictor.steps, written))
    with resumed_study_run(STUDY, params.tracking.experiment):
        mlflow.log_artifact(str(REPORT.with_suffix(".md")))
    print(comparison_table(summary))


if __name__ == "__main__":
    main()
