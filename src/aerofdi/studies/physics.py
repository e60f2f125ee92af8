"""`aerofdi study physics`: does a multi-point linear model shrink the physics error, and help the PGNN?

For each set of linearisation points of the virtual rig (blended piecewise-linearly by fuel flow LM, an
input: a sensor fault cannot leak into the physics prediction), the physics predictions of every split
are recomputed, scored against the readings and the noise-free truth, and the chosen predictor variants
are trained on them with everything else as in the pipeline. `pgnn_lstm_paper` (w_phy = 1) shows
whether a better physics model makes the consistency term help. Trainings are kept and reused as in the
predictor study.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import pandas as pd

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.config import SPLITS, load_params
from aerofdi.studies.predictors import Inputs, data_md5, physics_metrics, seed_spread, trial

STUDY = "physics"
RUNS = paths.REPORTS / "studies" / STUDY / "runs"
POINT_SETS = {"1pt": [52.5], "3pt": [47.5, 52.5, 57.5], "5pt": [45.0, 48.75, 52.5, 56.25, 60.0]}
HEADLINE = ("test_rmse_true_mean", "test_rmse_mean", "test_mono_violation_pct")


def parse_point_sets(text: str) -> dict[str, list[float]]:
    """`1pt=52.5;3pt=47.5,52.5,57.5` -> {name: PLA points}."""
    sets = {}
    for item in filter(None, (t.strip() for t in text.split(";"))):
        name, _, points = item.partition("=")
        sets[name.strip()] = [float(v) for v in points.split(",")]
    return sets


def run_physics_study(
    point_sets: Mapping[str, Sequence[float]],
    variants: Sequence[str] = ("pgnn_lstm", "pgnn_lstm_paper"),
    seeds: int = 1,
    out_dir: Path = paths.REPORTS,
    steps: int | None = None,
    fresh: bool = False,
    progress: Callable[[str], None] = print,
) -> str:
    """Score each physics model and train `variants` on it; write physics_comparison.{md,json}."""
    import mlflow

    from aerofdi.data.normalise import Scaler
    from aerofdi.physics.model_file import save_linear_model
    from aerofdi.physics.predict import predict_recordings
    from aerofdi.physics.virtual import virtual_linear_model
    from aerofdi.predictor.data import load_split
    from aerofdi.predictor.loss import gain_table
    from aerofdi.predictor.plots import example_recording
    from aerofdi.tracking import KIND_TAG, connect, git_state

    params = load_params(paths.PARAMS)
    base = params.predictor if steps is None else params.predictor.model_copy(update={"steps": steps})
    scaler = Scaler.from_json(paths.SCALER)
    _, experiment_id = connect(params.tracking.experiment)
    summary: dict = {}
    with mlflow.start_run(
        experiment_id=experiment_id,
        run_name=f"study {STUDY}",
        tags={KIND_TAG: "study", "aerofdi.study": STUDY} | git_state(),
    ):
        for name, points in point_sets.items():
            progress(f"{name}: linearising the virtual rig at PLA {', '.join(f'{p:g}' for p in points)}")
            model = virtual_linear_model(list(points))
            with tempfile.TemporaryDirectory(prefix="aerofdi-physics-") as work:
                physics_dir, model_file = Path(work) / "physics", Path(work) / "linear_model.yaml"
                physics_dir.mkdir()
                save_linear_model(model, model_file)
                for split in SPLITS:
                    interim = pd.read_parquet(paths.split_file(paths.INTERIM, split))
                    predict_recordings(model, interim).to_parquet(
                        paths.split_file(physics_dir, split), index=False
                    )
                frames = {s: load_split(paths.PROCESSED, physics_dir, s, scaler) for s in ("val", "test")}
                shared = Inputs(
                    scaler,
                    model,
                    data_md5([paths.PROCESSED, physics_dir, paths.SCALER, model_file]),
                    example_recording(frames["test"]),
                    physics_dir,
                    RUNS,
                    STUDY,
                )
                row = {
                    "points": list(points),
                    "physics": physics_metrics(frames, scaler, base, gain_table(model, scaler)),
                }
                for variant in variants:
                    done = [
                        trial(
                            base.model_copy(update={"variant": variant, "seed": seed}),
                            name,
                            shared,
                            fresh,
                            progress,
                        )["metrics"]
                        for seed in range(seeds)
                    ]
                    row[variant] = {
                        k: seed_spread([d[k] for d in done if k in d]) for k in sorted(set().union(*done))
                    }
            summary[name] = row
        table = write_report(summary, Path(out_dir), base.steps)
        mlflow.log_artifact(str(Path(out_dir) / "physics_comparison.md"))
    return table


def write_report(summary: dict, out_dir: Path, steps: int) -> str:
    """physics_comparison.{json,md}; returns the table."""
    atomic_write_text(
        out_dir / "physics_comparison.json", json.dumps(summary, indent=1, sort_keys=True) + "\n"
    )
    variants = sorted({v for row in summary.values() for v in row} - {"points", "physics"})
    head = (
        "| physics model | PLA points | physics test RMSE truth | "
        + " | ".join(f"{v} test RMSE truth | {v} mono %" for v in variants)
        + " |"
    )
    lines = [head, "|" + "---|" * (3 + 2 * len(variants))]
    for name, row in summary.items():
        cells = [
            name,
            ", ".join(f"{p:g}" for p in row["points"]),
            f"{row['physics']['test_rmse_true_mean']:.4f}",
        ]
        for v in variants:
            r = row.get(v, {})
            rmse, mono = r.get("test_rmse_true_mean"), r.get("test_mono_violation_pct")
            cells += [
                f"{rmse['mean']:.4f} ± {rmse['std']:.4f} ({rmse['n']})" if rmse else "–",
                f"{mono['mean']:.3f}" if mono else "–",
            ]
        lines.append("| " + " | ".join(cells) + " |")
    table = "\n".join(lines)
    text = [
        "# Physics model comparison (`aerofdi study physics`)",
        "",
        "The virtual rig linearised at one or several throttle points, blended piecewise-linearly by fuel flow "
        f"LM. RMSE in normalised units, mean over the six sensors, against the noise-free truth; predictors "
        f"trained for {steps} optimiser steps on the whole healthy training split, mean ± std over seeds.",
        "",
        table,
        "",
    ]
    atomic_write_text(out_dir / "physics_comparison.md", "\n".join(text))
    return table
