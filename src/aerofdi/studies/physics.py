"""Stage `physics_report`: how does the linear model's quality move the physics error and the PGNN's?

For each linear model of `studies.physics.models` (`physics_model@<name>`), its error against the readings
and the noise-free truth, and the chosen predictor variants trained on its predictions with everything
else as in the pipeline (`physics_train@<name>-<variant>-<seed>`). More points should follow the engine
better; a model made to err on purpose shows whether the learned correction is capped by the model's
quality; `pgnn_lstm_paper` (w_phy = 1) shows whether a better model makes the consistency term help.
Issue 15's targets are judged on each model as the predictor study judges them per size. Writes
physics_comparison.{json,md}: {"<name>": {"points": [PLA...], "gain", "lag", "physics": {metric: value},
<variant>: {metric: {"mean", "std", "n"}}}}.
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
from aerofdi.studies.targets import HEADLINE, METHOD, MONO_CHECK, target_table
from aerofdi.studies.tracking import resumed_study_run

STUDY = "physics"
REPORT = paths.REPORTS / "physics_comparison"  # .json and .md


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
        model = f"{name} | {points} | {row['gain']:g}, {row['lag']:g}"
        own = row["physics"]
        lines.append(
            f"| {model} | physics | "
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
            lines.append(f"| {model} | {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def model_targets(models: Mapping[str, Mapping], runs: Mapping[str, list], data_only: list) -> str:
    """Issue 15's targets for the method on each model, judged on every seed against that model's physics.

    The data-only LSTM reads no physics, so its seeds (the predictor study's, at full size) are every
    model's `lstm_data` baseline.
    """
    parts = []
    for name, model in models.items():
        parts += [f"### {name}", "", target_table(runs[name] + data_only, model["metrics"]), ""]
    return "\n".join(parts)


def markdown(summary: Mapping, targets: str, steps: int, written: str) -> str:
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
            f"## Issue 15's targets for {METHOD} on each model (full training size)",
            "",
            "Each target on every seed, against that model's own physics error; `lstm_data` reads no "
            "physics, so its seeds are the predictor study's at full size (none where that grid lacks it).",
            "",
            targets,
        ]
    )


def main() -> None:
    params = load_params(paths.PARAMS)
    grid = params.studies.physics
    summary, models, runs = {}, {}, {}
    for name in grid.models:
        models[name] = read_outcome(layout.physics_model(name))
        runs[name] = [read_outcome(layout.physics_run(name, v, s)) for v in grid.variants for s in grid.seeds]
        row = {k: models[name][k] for k in ("points", "gain", "lag")} | {"physics": models[name]["metrics"]}
        for v in grid.variants:
            row[v] = spread_by_metric([r["metrics"] for r in runs[name] if r["variant"] == v])
        summary[name] = row
    predictors = params.studies.predictors
    trained = "lstm_data" in predictors.variants and "full" in predictors.sizes
    data_only = (
        [read_outcome(layout.predictor_run("lstm_data", s, "full")) for s in predictors.seeds]
        if trained
        else []
    )
    atomic_write_text(REPORT.with_suffix(".json"), json.dumps(summary, indent=1, sort_keys=True) + "\n")
    written = provenance(paths.PROCESSED, paths.SCALER)
    atomic_write_text(
        REPORT.with_suffix(".md"),
        markdown(summary, model_targets(models, runs, data_only), params.predictor.steps, written),
    )
    with resumed_study_run(STUDY, params.tracking.experiment):
        mlflow.log_artifact(str(REPORT.with_suffix(".md")))
    print(comparison_table(summary))


if __name__ == "__main__":
    main()
