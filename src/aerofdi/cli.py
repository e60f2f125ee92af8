"""The `aerofdi` command line: the virtual rig, the data contract, and the pipeline's tools."""

from __future__ import annotations

from pathlib import Path

import typer

from aerofdi import paths
from aerofdi.predictor.params import VARIANTS

app = typer.Typer(help="Physics-guided sensor fault diagnosis for aeroengine rigs.", no_args_is_help=True)
study_app = typer.Typer(
    help="Comparison studies on the pipeline's data (minutes to an hour; resumable).", no_args_is_help=True
)
app.add_typer(study_app, name="study")


@app.command()
def simulate(
    out: Path = typer.Option(..., "--out", help="Folder to write the rig files into (created)."),
    recordings: int = typer.Option(4, help="Number of recordings."),
    duration: float = typer.Option(120.0, help="Length of each recording in seconds."),
    faults: int = typer.Option(1, help="Faults per recording (0 for healthy runs), on different sensors."),
    seed: int = typer.Option(0, help="Seed of throttle profiles, noise and faults."),
    file_format: str = typer.Option("csv", "--format", help="csv, parquet, mat or tdms."),
    params_file: Path = typer.Option(
        paths.PARAMS, "--params", help="params.yaml with the rig, fault and contract settings."
    ),
) -> None:
    """Run the virtual rig and write recordings in the rig-data contract."""
    import numpy as np

    from aerofdi.channels import FAULT_TYPES, SENSORS
    from aerofdi.config import load_params
    from aerofdi.data.recordings import write_recording
    from aerofdi.rig.scenario import RecordingPlan, place_faults, simulate_scenario

    if file_format not in ("csv", "parquet", "mat", "tdms"):
        raise typer.BadParameter("choose csv, parquet, mat or tdms", param_hint="--format")
    params = load_params(params_file)
    rig = params.rig.model_copy(update={"duration_s": duration, "faults_per_recording": max(faults, 1)})
    params = params.model_copy(update={"rig": rig})
    rng = np.random.default_rng(seed)
    plans = []
    for i in range(recordings):
        queue = {s: [(str(rng.choice(FAULT_TYPES)), int(rng.choice([-1, 1])))] for s in SENSORS}
        try:
            events = place_faults(params, queue, rng) if faults else []
        except ValueError as error:  # too short a recording for its fault slots
            raise typer.BadParameter(f"{error} (--duration {duration:g}, --faults {faults})") from error
        plans.append(RecordingPlan(f"rig-{seed:03d}-{i:04d}", "", int(rng.integers(2**31)), events))
    out.mkdir(parents=True, exist_ok=True)
    with typer.progressbar(simulate_scenario(plans, params), length=len(plans), label="simulating") as bar:
        for plan, frame in bar:
            write_recording(frame, out / f"{plan.recording_id}.{file_format}")
    typer.echo(f"wrote {len(plans)} recordings of {duration:g} s to {out}")


@app.command()
def validate(
    files: list[Path] = typer.Argument(
        ..., help="Rig files (.csv, .parquet, .mat, .tdms) or folders of them."
    ),
    params_file: Path = typer.Option(
        paths.PARAMS, "--params", help="params.yaml with the contract settings."
    ),
    plausibility: bool = typer.Option(True, help="Also check readings against the plausibility limits."),
) -> None:
    """Check rig files against the data contract and print every problem found."""
    from aerofdi.config import load_params
    from aerofdi.data.contract import format_report
    from aerofdi.data.recordings import find_recordings, validate_files

    contract = load_params(params_file).contract
    targets = [p for f in files for p in (find_recordings(f) if f.is_dir() else [f])]
    problems = validate_files(targets, contract, check_plausibility=plausibility)
    typer.echo(format_report(problems))
    if any(problems.values()):
        raise typer.Exit(1)


@app.command()
def bench(
    out: Path = typer.Option(paths.REPORTS / "bench.json", help="Where to write the figures (JSON)."),
    pipeline: bool = typer.Option(
        True, help="Also run the default `dvc repro` from a clean state (minutes)."
    ),
    hours: str = typer.Option("0.1667,1,10", help="Recording lengths (hours) the diagnosis is timed on."),
    steps: int = typer.Option(100, help="Optimiser steps of each predictor-training measurement."),
) -> None:
    """Measure what the pipeline costs and how fast its parts run; print a table, write JSON."""
    import json
    import tempfile

    from aerofdi.atomic import atomic_write_text
    from aerofdi.bench import format_table, run_bench

    with tempfile.TemporaryDirectory(prefix="aerofdi-bench-") as work:
        report = run_bench(
            Path.cwd(),
            Path(work),
            with_pipeline=pipeline,
            hours=[float(h) for h in hours.split(",")],
            steps=steps,
        )
    typer.echo(format_table(report))
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(report, indent=2) + "\n")


@app.command()
def profile(
    profile_file: Path = typer.Argument(..., help="A profile of params overrides, e.g. profiles/tiny.yaml."),
    params_file: Path = typer.Option(paths.PARAMS, "--params", help="params.yaml to rewrite."),
) -> None:
    """Apply a params profile (for a scratch clone: it rewrites params.yaml)."""
    from aerofdi.config import apply_profile

    apply_profile(profile_file, params_file)
    typer.echo(f"{params_file}: applied {profile_file}")


@study_app.command("physics")
def study_physics(
    points: str = typer.Option(
        "1pt=52.5;3pt=47.5,52.5,57.5;5pt=45,48.75,52.5,56.25,60",
        help="name=PLA,PLA,... linearisation point sets of the virtual rig, `;`-separated.",
    ),
    variants: str = typer.Option("pgnn_lstm,pgnn_lstm_paper", help="Predictor variants trained on each."),
    seeds: int = typer.Option(1, help="Seeds per (point set, variant)."),
    steps: int | None = typer.Option(None, help="Optimiser steps per training (default: params.yaml's)."),
    fresh: bool = typer.Option(False, help="Retrain everything instead of reusing finished runs."),
    out_dir: Path = typer.Option(paths.REPORTS, help="Where physics_comparison.{md,json} go."),
) -> None:
    """Linear models at one or several operating points: their error, and the PGNN trained on each."""
    from aerofdi.studies.physics import parse_point_sets, run_physics_study

    table = run_physics_study(
        parse_point_sets(points),
        [v.strip() for v in variants.split(",") if v.strip()],
        seeds,
        out_dir,
        steps=steps,
        fresh=fresh,
        progress=typer.echo,
    )
    typer.echo(table)


@study_app.command("predictors")
def study_predictors(
    variants: str = typer.Option(",".join(VARIANTS), help="Comma-separated predictor variants."),
    seeds: int = typer.Option(3, help="Seeds per (size, variant): mean and std are over these."),
    sizes: str = typer.Option(
        "paper=5300,full", help="name=healthy samples (or `full`) for each training-set size."
    ),
    curve: str = typer.Option(
        "", help="Extra sizes for the RMSE-vs-size curve, e.g. 20000,60000 (seed 0 only)."
    ),
    steps: int | None = typer.Option(None, help="Optimiser steps per training (default: params.yaml's)."),
    fresh: bool = typer.Option(False, help="Retrain everything instead of reusing finished runs."),
    out_dir: Path = typer.Option(paths.REPORTS, help="Where predictor_comparison.{md,json} go."),
) -> None:
    """Train every predictor variant at several training-set sizes and seeds; compare RMSE and consistency."""
    from aerofdi.studies.predictors import parse_sizes, run_predictor_study

    plan = parse_sizes(sizes, seeds) + parse_sizes(curve, 1, prefix="n")
    summary = run_predictor_study(
        [v.strip() for v in variants.split(",") if v.strip()],
        plan,
        out_dir,
        steps=steps,
        fresh=fresh,
        progress=typer.echo,
    )
    typer.echo(summary)


@study_app.command("diagnoser")
def study_diagnoser(
    split: str = typer.Option(
        "holdout", help="The labelled split (data/interim) whose recordings are diagnosed."
    ),
    model: Path = typer.Option(paths.MODELS, help="The models/ folder (or a diagnoser folder) to evaluate."),
    out_dir: Path = typer.Option(paths.REPORTS, help="Where diagnoser_evaluation.{md,json} go."),
) -> None:
    """The diagnoser on whole recordings: detection delay per fault type, false alarms per hour, reconstruction."""
    from aerofdi.studies.diagnoser import markdown, run_diagnoser_study

    typer.echo(markdown(run_diagnoser_study(split, model, out_dir, progress=typer.echo)))


@study_app.command("diagnosis")
def study_diagnosis(
    rows: str = typer.Option(
        "all",
        help="Comma-separated rows (pgnn_cnn, pgnn_svm, pgnn_rf, lstm_data_cnn, "
        "physics_cnn, physics_rf, kf_bank), or all.",
    ),
    fresh: bool = typer.Option(
        False, help="Recompute every row (and retrain lstm_data) instead of reusing the cache."
    ),
    out_dir: Path = typer.Option(
        paths.REPORTS, help="Where diagnosis_comparison.{md,json}, the cache and figures go."
    ),
) -> None:
    """Every diagnoser (CNN, SVM, random forest on PGNN, data-only LSTM and physics residuals) on the same windows."""
    import torch

    from aerofdi.config import load_params
    from aerofdi.studies.diagnosis import ROWS, STUDY, run_diagnosis_study
    from aerofdi.studies.diagnosis_report import summary_table
    from aerofdi.studies.diagnosis_sources import project_sources

    torch.set_num_threads(1)  # the small networks gain nothing from more threads, and lose much under load
    chosen = list(ROWS) if rows == "all" else [r.strip() for r in rows.split(",") if r.strip()]
    unknown = sorted(set(chosen) - set(ROWS))
    if unknown:
        raise typer.BadParameter(
            f"unknown rows {unknown}: choose from {', '.join(ROWS)}", param_hint="--rows"
        )
    params = load_params(paths.PARAMS)
    sources = project_sources(params, out_dir / "studies" / STUDY, fresh)
    report = run_diagnosis_study(params, sources, out_dir, chosen, fresh=fresh, progress=typer.echo)
    typer.echo(summary_table(report))


@app.command()
def diagnose(
    files: list[Path] = typer.Argument(..., help="Rig files (.csv, .parquet, .mat, .tdms) to diagnose."),
    model: str = typer.Option(
        "models:/aerofdi-diagnoser@champion",
        help="A registered model "
        "(models:/name@alias, from the project's MLflow store), an MLflow model folder, "
        "or a folder in the models/ layout (its settings from --params).",
    ),
    out: Path = typer.Option(paths.DIAGNOSIS, help="Folder for <recording>_windows.csv and <recording>.png."),
    params_file: Path = typer.Option(
        paths.PARAMS, "--params", help="params.yaml: the settings of a models/ folder."
    ),
    threads: int | None = typer.Option(
        None, min=1, help="torch CPU threads (default: torch's; 1 on busy cores)."
    ),
) -> None:
    """Diagnose recordings: the fault intervals per sensor, a per-window CSV and a figure per recording."""
    import torch

    from aerofdi.atomic import atomic_write
    from aerofdi.config import load_params
    from aerofdi.data.contract import ContractError
    from aerofdi.data.recordings import read_recording
    from aerofdi.diagnoser.files import DiagnoserFileError, settings_from_params
    from aerofdi.diagnoser.pyfunc import open_diagnoser
    from aerofdi.diagnoser.report import format_intervals, plot_diagnosis

    if threads:
        torch.set_num_threads(threads)
    try:
        settings = settings_from_params(load_params(params_file)) if params_file.is_file() else None
        diagnoser = open_diagnoser(model, settings)
    except (DiagnoserFileError, ValueError) as error:
        typer.echo(f"aerofdi diagnose: {error}", err=True)
        raise typer.Exit(1) from None
    failed = 0
    for path in files:
        try:
            diagnosis = diagnoser.diagnose(read_recording(path), name=str(path))
        except ContractError as error:  # a bad file never hides the files after it
            typer.echo(str(error), err=True)
            failed += 1
            continue
        typer.echo(format_intervals(diagnosis, str(path)) + "\n")
        with atomic_write(out / f"{path.stem}_windows.csv") as temp:
            diagnosis.windows.to_csv(temp, index=False)
        plot_diagnosis(diagnosis, out / f"{path.stem}.png", title=str(path))
    if failed:
        typer.echo(f"{failed} of {len(files)} files could not be diagnosed", err=True)
        raise typer.Exit(1)


@app.command()
def retrain(
    incoming: Path = typer.Option(
        ..., "--incoming", help="Folder of new rig files; those already taken in are skipped."
    ),
    dry_run: bool = typer.Option(False, "--dry-run", help="Say what would happen and change nothing."),
    commit: bool = typer.Option(
        False,
        "--commit",
        help="Git-commit dvc.lock and the .dvc files; dvc push if a default remote is configured.",
    ),
) -> None:
    """Take in new rig files, reproduce the pipeline, and promote the new model only if it is not worse.

    Exit status: 0 done or nothing to do; 1 a bad file or a failed step; 75 another retrain is running.
    """
    from aerofdi.retrain import RetrainError
    from aerofdi.retrain.lock import RetrainLocked
    from aerofdi.retrain.run import preview
    from aerofdi.retrain.run import retrain as run_retrain

    try:
        if dry_run:
            typer.echo("dry run, nothing changes:\n  " + "\n  ".join(preview(incoming, progress=typer.echo)))
            return
        summary = run_retrain(incoming, commit=commit, progress=typer.echo)
    except RetrainLocked as error:
        typer.echo(f"aerofdi retrain: {error}", err=True)
        raise typer.Exit(75) from None
    except RetrainError as error:
        typer.echo(f"aerofdi retrain: {error}", err=True)
        raise typer.Exit(1) from None
    typer.echo(summary.format())


if __name__ == "__main__":
    app()
