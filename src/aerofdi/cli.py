"""The `aerofdi` command line: the virtual rig, the data contract, and the pipeline's tools."""

from __future__ import annotations

import atexit
import os
import sys
import time
from pathlib import Path

import typer

from aerofdi import paths

app = typer.Typer(help="Physics-guided sensor fault diagnosis for aeroengine rigs.", no_args_is_help=True)


@app.command()
def simulate(
    out: Path = typer.Option(..., "--out", help="Folder to write the rig files into (created)."),
    recordings: int = typer.Option(4, help="Number of recordings."),
    duration: float = typer.Option(120.0, help="Length of each recording in seconds."),
    faults: int = typer.Option(
        1, min=0, max=6, help="Faults per recording (0 for healthy runs), on different sensors."
    ),
    seed: int = typer.Option(0, help="Seed of throttle profiles, noise and faults."),
    file_format: str = typer.Option(
        "csv", "--format", help="csv, parquet, mat (v7), mat73 (MAT v7.3, HDF5), tdms or mf4 (ASAM MDF4)."
    ),
    params_file: Path = typer.Option(
        paths.PARAMS, "--params", help="params.yaml with the rig, fault and contract settings."
    ),
) -> None:
    """Run the virtual rig and write recordings in the rig-data contract."""
    import numpy as np

    from aerofdi.channels import FAULT_TYPES, SENSORS
    from aerofdi.config import load_params
    from aerofdi.data.recordings import WRITE_FORMATS, write_recording
    from aerofdi.rig.scenario import RecordingPlan, place_faults, simulate_scenario

    if file_format not in WRITE_FORMATS:
        raise typer.BadParameter(f"choose one of {', '.join(WRITE_FORMATS)}", param_hint="--format")
    params = load_params(params_file)
    rig = params.rig.model_copy(update={"duration_s": duration, "faults_per_recording": max(faults, 1)})
    rng = np.random.default_rng(seed)
    plans = []
    for i in range(recordings):
        sensors = rng.choice(SENSORS, size=faults, replace=False) if faults else []
        items = [(str(s), str(rng.choice(FAULT_TYPES)), int(rng.choice([-1, 1]))) for s in sensors]
        try:
            events = place_faults(rig, params.faults, items, rng)
        except ValueError as error:  # too short a recording for its fault slots
            raise typer.BadParameter(f"{error} (--duration {duration:g}, --faults {faults})") from error
        hours = rig.plant.campaign_hours.draw(rng)
        plans.append(RecordingPlan(f"rig-{seed:03d}-{i:04d}", "", int(rng.integers(2**31)), events, hours))
    out.mkdir(parents=True, exist_ok=True)
    frames = simulate_scenario(plans, rig, params.faults, params.contract)
    with typer.progressbar(frames, length=len(plans), label="simulating") as bar:
        for plan, frame in bar:
            write_recording(frame, out / f"{plan.recording_id}{WRITE_FORMATS[file_format]}", file_format)
    typer.echo(f"wrote {len(plans)} recordings of {duration:g} s to {out}")


@app.command()
def validate(
    files: list[Path] = typer.Argument(
        ..., help="Rig files (.csv, .parquet, .mat, .tdms, .mf4) or folders of them."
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
def describe(
    folder: Path = typer.Argument(
        ..., exists=True, file_okay=False, help="Folder of a rig's files (any format validate reads)."
    ),
    params_file: Path | None = typer.Option(
        None,
        "--params",
        help="Write the proposed limits into this params file (only contract.sensor_range and "
        "contract.plausible change); without it the block is only printed.",
    ),
) -> None:
    """Summarise a rig's files per channel and propose the contract limits they pass, for you to check."""
    from aerofdi.channels import INPUTS, SENSORS
    from aerofdi.data.describe import (
        MARGIN,
        RANGE_MARGIN,
        contract_yaml,
        describe_recordings,
        format_description,
        propose_limits,
        write_limits,
    )
    from aerofdi.data.recordings import RECORDING_SUFFIXES, find_recordings

    recordings = find_recordings(folder)
    if not recordings:
        typer.echo(f"{folder}: no rig files ({', '.join(RECORDING_SUFFIXES)})", err=True)
        raise typer.Exit(1)
    description = describe_recordings(recordings)
    limits = propose_limits(description)
    typer.echo(format_description(description))
    typer.echo(
        f"\n# plausible: the healthy range ± {MARGIN:.0%} of its span. sensor_range: what short and open"
        f"\n# circuits read where seen, else plausible ± {RANGE_MARGIN:.0%} of the span; check the data sheets.\n"
        + contract_yaml(limits).rstrip()
    )
    missing = [name for name in (*SENSORS, *INPUTS) if name not in limits["plausible"]]
    if missing:
        typer.echo(f"no healthy readings of {', '.join(missing)}: no limits proposed for them", err=True)
        raise typer.Exit(1)
    if params_file is not None:
        try:
            write_limits(params_file, limits)
        except (OSError, ValueError) as error:
            typer.echo(f"aerofdi describe: {error}", err=True)
            raise typer.Exit(1) from None
        typer.echo(f"\nwrote contract.sensor_range and contract.plausible to {params_file}")


@app.command()
def bench(
    out: Path = typer.Option(
        paths.REPORTS / "bench.json", help="Where to write the figures (JSON; the table beside it as .md)."
    ),
    pipeline: bool = typer.Option(
        True, help="Also run the default `dvc repro` from a clean state (minutes)."
    ),
    hours: str = typer.Option("0.1667,1,10", help="Recording lengths (hours) the diagnosis is timed on."),
    steps: int = typer.Option(100, help="Optimiser steps of each predictor-training measurement."),
) -> None:
    """Measure what the pipeline costs and how fast its parts run; print a table, write it and the JSON."""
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
    table = format_table(report)
    typer.echo(table)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(report, indent=2) + "\n")
    heading = "# What the pipeline and diagnosis cost (`aerofdi bench`)\n\n"
    atomic_write_text(out.with_suffix(".md"), f"{heading}```\n{table}\n```\n")


@app.command()
def profile(
    profile_file: Path = typer.Argument(..., help="A profile of params overrides, e.g. profiles/tiny.yaml."),
    params_file: Path = typer.Option(paths.PARAMS, "--params", help="params.yaml to rewrite."),
) -> None:
    """Apply a params profile (for a scratch clone: it rewrites params.yaml)."""
    from aerofdi.config import apply_profile

    apply_profile(profile_file, params_file)
    typer.echo(f"{params_file}: applied {profile_file}")


# The report stage of each study; `dvc repro` of it runs the study's stages that are not up to date.
STUDIES = {
    "predictors": "predictors_report",
    "physics": "physics_report",
    "diagnosis": "diagnosis_report",
    "diagnoser": "diagnoser",
}


@app.command()
def study(
    name: str = typer.Argument(..., help=f"{', '.join(STUDIES)}, or all."),
) -> None:
    """Reproduce a comparison study (studies/dvc.yaml): `dvc repro` of its report, so DVC runs what is stale.

    studies/README.md shows how to spread a study's stages over cores and machines.
    """
    import subprocess
    import sys

    if name != "all" and name not in STUDIES:
        raise typer.BadParameter(f"{name!r}: choose {', '.join(STUDIES)} or all", param_hint="NAME")
    target = "studies/dvc.yaml" + ("" if name == "all" else f":{STUDIES[name]}")
    raise typer.Exit(subprocess.run([sys.executable, "-m", "dvc", "repro", target]).returncode)


def _open_diagnoser(command: str, model: str | None, params_file: Path, threads: int | None):
    """The diagnoser `--model` names (default: the champion of --params' registered model) and its URI."""
    import torch

    from aerofdi.config import TrackingParams, load_params
    from aerofdi.diagnoser.files import DiagnoserFileError, open_diagnoser, settings_from_params
    from aerofdi.tracking import CHAMPION

    if threads:
        torch.set_num_threads(threads)
    params = load_params(params_file) if params_file.is_file() else None
    settings, name = None, TrackingParams.model_fields["registered_model"].default
    if params:
        settings = settings_from_params(
            params.residuals, params.diagnoser, params.predictor.predict, params.contract
        )
        name = params.tracking.registered_model
    uri = model or f"models:/{name}@{CHAMPION}"
    try:
        return open_diagnoser(uri, settings), uri
    except (DiagnoserFileError, ValueError) as error:
        hint = ""
        if model is None and "not found" in str(error):  # a store that never saw this clone's `register`
            hint = (
                "\nThis MLflow store has no champion. On a fresh clone `dvc repro` skips `register` when the "
                "models match dvc.lock: `dvc repro -f -s register` registers them here (without -s, -f "
                "re-runs every stage before it), or pass --model models."
            )
        typer.echo(f"aerofdi {command}: {error}{hint}", err=True)
        raise typer.Exit(1) from None


@app.command()
def diagnose(
    files: list[Path] = typer.Argument(
        ..., help="Rig files (.csv, .parquet, .mat, .tdms, .mf4) to diagnose."
    ),
    model: str | None = typer.Option(
        None,
        help="A registered model (models:/name@alias, from the project's MLflow store; default: the "
        "champion of --params' tracking.registered_model), an MLflow model folder, "
        "or a folder in the models/ layout (its settings from --params).",
    ),
    out: Path = typer.Option(paths.DIAGNOSIS, help="Folder for <recording>_windows.csv and <recording>.png."),
    params_file: Path = typer.Option(
        paths.PARAMS,
        "--params",
        help="params.yaml: the registered model's name, the settings of a models/ folder.",
    ),
    threads: int | None = typer.Option(
        None, min=1, help="torch CPU threads (default: torch's; 1 on busy cores)."
    ),
) -> None:
    """Diagnose recordings: the fault intervals per sensor, a per-window CSV and a figure per recording."""
    from aerofdi.atomic import atomic_write
    from aerofdi.data.contract import ContractError
    from aerofdi.data.recordings import read_recording
    from aerofdi.diagnoser.report import format_intervals, plot_diagnosis

    diagnoser, _ = _open_diagnoser("diagnose", model, params_file, threads)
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
def benchmark(
    seed: int = typer.Option(..., help="The campaign's seed: one no pipeline stage uses (checked)."),
    model: str | None = typer.Option(
        None, help="As `aerofdi diagnose --model` takes it; default the registered champion."
    ),
    recordings: Path | None = typer.Option(
        None,
        exists=True,
        file_okay=False,
        help="Healthy recordings of the rig that the pipeline never read: the campaign's events are "
        "injected into them (a rig folder as ingest.source needs it). Default: the virtual rig simulates it.",
    ),
    virtual: bool = typer.Option(
        False,
        "--virtual",
        help="Let the virtual rig simulate the campaign though ingest.source is a folder (one that holds "
        "the virtual rig's own recordings).",
    ),
    healthy_hours: float | None = typer.Option(
        None, min=0, help="Hours of healthy recordings the virtual rig simulates [default: 30]."
    ),
    events: int | None = typer.Option(
        None, min=1, help="Events per (sensor, fault type) [default: 40, enough to bound a rate of 0.3]."
    ),
    unknown_events: int = typer.Option(10, min=0, help="Events per (sensor, kind no model was trained on)."),
    rows: list[str] = typer.Option(
        [],
        "--rows",
        help="Diagnosers scored beside the model (repeat or comma-separate): the reference rows physics_rf "
        "and pgnn_rf, fitted on this checkout's pipeline data and calibrated on its validation recordings, "
        "or another model as --model takes it (models:/name/version, a folder): say, the version before "
        "(opened before any row is fitted).",
    ),
    out_dir: Path = typer.Option(paths.REPORTS, help="Folder for benchmark.json, .md and the figures."),
    data_dir: Path = typer.Option(
        paths.BENCHMARK_CAMPAIGNS, help="Where the campaign is generated (reused)."
    ),
    params_file: Path = typer.Option(paths.PARAMS, "--params", help="params.yaml of the rig and models."),
    resamples: int = typer.Option(1000, min=1, help="Bootstrap resamples of whole recordings."),
    track: bool = typer.Option(True, help="Log an MLflow run and tag the model version with the headline."),
    threads: int | None = typer.Option(
        None, min=1, help="torch CPU threads of one process (alone, it means --workers 1)."
    ),
    workers: int | None = typer.Option(
        None,
        min=1,
        help="Processes that generate and diagnose the recordings side by side, one torch thread each "
        "[default: the cores this process may use, or 1 with --threads]. The campaign's files are the "
        "same bits for any number, the diagnoses the same up to float rounding.",
    ),
) -> None:
    """A blind campaign of the rig, diagnosed whole and scored as an operator meets it."""
    from aerofdi.benchmark import run
    from aerofdi.benchmark.campaign import CampaignParams
    from aerofdi.benchmark.injected import CampaignSourceError
    from aerofdi.benchmark.rows import ROWS, reference_diagnoser
    from aerofdi.config import load_params
    from aerofdi.tracking import git_state
    from aerofdi.workers import available_cores

    git = git_state()  # the commit whose code runs, before any report of this or another run is written
    params = load_params(params_file)
    if recordings is None and params.ingest.source != "virtual" and not virtual:
        raise typer.BadParameter(
            f"ingest.source is {params.ingest.source}: a campaign of the virtual rig would score another "
            "engine than the models learnt. Give a folder of this rig's healthy recordings that the pipeline "
            "never read (a later test week): the benchmark injects its events into them. (If the folder "
            "holds the virtual rig's own recordings, --virtual benchmarks on its campaign.)",
            param_hint="--recordings",
        )
    if recordings is not None and virtual:
        raise typer.BadParameter("--virtual simulates the campaign, --recordings injects it: give one")
    if recordings is not None and healthy_hours is not None:
        raise typer.BadParameter(
            "a rig campaign's healthy running is its recordings, each scored once unchanged: "
            "--healthy-hours is for the virtual rig's",
            param_hint="--healthy-hours",
        )
    if recordings is not None:
        healthy_hours = 0.0  # none simulated
    campaign = CampaignParams(
        seed=seed,
        unknown_events=unknown_events,
        **({} if events is None else {"events_per_combo": events}),
        source=None if recordings is None else recordings.as_posix(),
        **({} if healthy_hours is None else {"healthy_hours": healthy_hours}),
    )
    started = time.perf_counter()
    try:
        folder = run.campaign_folder(data_dir, campaign, params, _every("generated", 32), workers)
    except CampaignSourceError as error:
        raise typer.BadParameter(str(error), param_hint="--recordings") from error
    except ValueError as error:
        raise typer.BadParameter(str(error), param_hint="--seed") from error
    names = [name.strip() for value in rows for name in value.split(",") if name.strip()]
    unknown = sorted(n for n in set(names) - set(ROWS) if not _is_model(n))
    if unknown:
        raise typer.BadParameter(
            f"{', '.join(unknown)}: a row is one of {', '.join(ROWS)}, a models:/ URI or a model folder",
            param_hint="--rows",
        )
    typer.echo(f"campaign ready in {time.perf_counter() - started:.0f} s: {folder}")
    diagnoser, uri = _open_diagnoser("benchmark", model, params_file, threads)
    names = list(dict.fromkeys(names))  # each row once, in the order given
    models = {n: _open_diagnoser("benchmark", n, params_file, threads)[0] for n in names if n not in ROWS}
    references = {}
    for name in names:
        if name in models:
            references[name] = models[name]
            continue
        typer.echo(f"fitting and calibrating the reference row {name}")
        try:
            references[name] = reference_diagnoser(name, diagnoser, params)
        except FileNotFoundError as error:
            raise typer.BadParameter(str(error), param_hint="--rows") from error
    summary, scored = run.benchmark(
        diagnoser,
        folder,
        run.registered_version(uri),
        seed,
        _every("diagnosed", 32),
        resamples,
        references,
        workers or (1 if threads else available_cores()),
    )
    provenance = run.write_reports(summary, scored, folder, out_dir, git)
    h = summary["headline"]
    typer.echo(
        f"benchmark seed {seed}: {summary['events']} events, {summary['healthy_sensor_hours']:.0f} healthy "
        f"sensor-hours; detection {h['detection_rate']['value']:.1%}, isolation "
        f"{h['isolation_accuracy']['value']:.1%}, false alarms per sensor-hour "
        f"{h['false_alarms_per_sensor_hour']['value']:.3f} (upper 95 % "
        f"{h['false_alarms_per_sensor_hour']['upper95']:.3f}); {out_dir / 'benchmark.md'}"
    )
    if track:
        run.track(summary, provenance, out_dir, params.tracking.experiment)


def _is_model(name: str) -> bool:
    """Whether a --rows name is a model as --model takes it: a URI (models:/, runs:/, ...) or a folder."""
    return ":/" in name or Path(name).is_dir()


def _every(what: str, step: int):
    """Progress printed each time `step` more recordings are done (they may come a batch at a time)."""
    last = 0

    def progress(done: int, total: int) -> None:
        nonlocal last
        if done == total or done // step > last // step:
            typer.echo(f"{what} {done}/{total} recordings")
        last = done

    return progress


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


# Commands that only read models and write their own files (atomically): they may skip the teardown.
_QUICK_EXIT = {"diagnose"}


def main() -> None:
    """The `aerofdi` console script.

    Tearing an interpreter down with torch loaded takes 0.4-0.6 s, a sixth of diagnosing one file, spent
    freeing what the process is about to lose anyway. After a command in _QUICK_EXIT the exit handlers run
    and the streams are flushed, and the process ends without the teardown.
    """
    if not set(sys.argv[1:2]) & _QUICK_EXIT:
        app()
        return
    try:
        app()
        code = 0
    except SystemExit as done:
        code = done.code if isinstance(done.code, int) else int(done.code is not None)
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    main()
