"""`aerofdi retrain`: the whole retrain in order, its dry run, and the summary it ends with.

lock -> validate every incoming file (one bad file: stop, nothing changed) -> intake -> `dvc add` of the
rig folder -> `dvc repro` -> gate -> with `--commit`, git commit and `dvc push`. Every step can be
repeated, so a retrain killed anywhere is finished by the next: the intake skips files already taken
in, `dvc repro` runs what is stale, and the gate decides the registered version that has no decision.
When nothing is new and nothing is stale, nothing runs: no stage, no MLflow run, no model version.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

import pandas as pd

from aerofdi import paths
from aerofdi.config import ContractParams, Params, load_params
from aerofdi.data.contract import format_report
from aerofdi.data.recordings import RECORDING_SUFFIXES, find_recordings, load_recording, recording_id
from aerofdi.data.splits import HOLDOUT_FOLDER
from aerofdi.retrain import RetrainError, vcs
from aerofdi.retrain.gate import DECIDING, PROMOTED, Recordings, compared_version, decided, record, run_gate
from aerofdi.retrain.intake import (
    BATCHES,
    batch_names,
    check_incoming,
    next_batch_name,
    plan_intake,
    remove_leftovers,
    rig_source,
    take_in,
)
from aerofdi.retrain.lock import describe, lock_holder, retrain_lock
from aerofdi.retrain.params import RetrainParams
from aerofdi.retrain.score import metric_names

Progress = Callable[[str], None]


class InvalidBatch(RetrainError):
    """An incoming file broke the rig-data contract: nothing was taken in."""


@dataclass
class Summary:
    """What a retrain did, for its closing summary and its commit message."""

    incoming: Path
    files: int = 0
    taken_in: list[str] = field(default_factory=list)
    batch: str | None = None  # the batch taken in now, or the last one (what the gate scores)
    stages: list[str] = field(default_factory=list)
    version: str | None = None  # the registered challenger
    already: str | None = None  # its decision, when an earlier retrain made it
    gate: dict | None = None  # the gate's report, when this retrain decided
    commit: str | None = None
    pushed: bool = False

    def format(self) -> str:
        new = f"{len(self.taken_in)} taken in as batch {self.batch}" if self.taken_in else "none new"
        lines = [
            "retrain summary",
            f"  files:    {self.files} in {self.incoming}: {new}, {self.files - len(self.taken_in)} "
            "already in the dataset",
            f"  stages:   {', '.join(self.stages) if self.stages else 'none (the pipeline was up to date)'}",
        ]
        if self.gate is None:
            lines.append(
                f"  decision: version {self.version} was {self.already} by an earlier retrain: nothing to decide"
            )
        else:
            lines += _score_table(self.gate)
            lines.append(
                f"  decision: {self.gate['model']} version {self.version} {self.gate['decision']}: "
                f"{self.gate['reason']}"
            )
        if self.commit:
            lines.append(f"  commit:   {self.commit}" + (" (data and models pushed)" if self.pushed else ""))
        return "\n".join(lines)


def _score_table(gate: dict) -> list[str]:
    champion = f"champion v{gate['champion']}" if gate["champion"] else "no champion"
    lines = [f"  {'metric':44} {champion:>14} {'challenger v' + gate['challenger']:>15} {'change':>8}"]
    for set_name, roles in gate["scores"].items():
        for key in metric_names(set_name):
            after, before = roles["challenger"][key], roles.get("champion", {}).get(key)
            shown = "-" if before is None else f"{before:.3f}"
            change = "-" if before is None else f"{after - before:+.3f}"
            lines.append(f"  {key:44} {shown:>14} {after:>15.3f} {change:>8}")
    for metric, (lo, hi) in gate.get("change_ci95", {}).items():
        lines.append(f"  change of {metric} on the {DECIDING}, 95 % interval: [{lo:+.3f}, {hi:+.3f}]")
    return lines


def _incoming(incoming: Path, progress: Progress) -> list[Path]:
    """The rig files of the incoming folder; other files are named and left alone."""
    if not incoming.is_dir():
        raise RetrainError(f"{incoming}: no such folder")
    files = find_recordings(incoming)
    other = sorted(
        p.relative_to(incoming).as_posix()
        for p in incoming.rglob("*")
        if p.is_file()
        and p.suffix.lower() not in RECORDING_SUFFIXES
        and not any(part.startswith(".") for part in p.relative_to(incoming).parts)
    )
    if other:
        progress(
            f"validate: not rig files ({', '.join(RECORDING_SUFFIXES)}), left alone: {', '.join(other[:5])}"
            + (f" and {len(other) - 5} more" if len(other) > 5 else "")
        )
    return files


def _validate(files: list[Path], incoming: Path, contract: ContractParams, progress: Progress) -> None:
    progress(f"validate: {len(files)} rig files in {incoming}")
    problems = check_incoming(files, incoming, contract)
    if any(problems.values()):
        raise InvalidBatch(
            f"{format_report(problems)}\nNothing was taken in and nothing changed: "
            "fix or remove the files above, then run the retrain again."
        )


def retrain(incoming: Path, commit: bool = False, progress: Progress = print) -> Summary:
    """Take in the incoming folder, reproduce the pipeline and gate its new model (run in the repo root).

    Raises:
        RetrainLocked: another retrain is running.
        InvalidBatch: an incoming file is bad; nothing changed.
        RetrainError: the setup or a step failed; the message says which and what to do.
    """
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # a log file, not a terminal
    params = load_params(paths.PARAMS)
    source = rig_source(params.ingest.source)
    check_holdout(source, params)
    summary = Summary(incoming)
    with retrain_lock(paths.RETRAIN_LOCK) as stale:
        if stale:
            progress(f"lock: taking over from a retrain that is gone ({describe(stale)})")
        _take_in(summary, source, params.contract, progress)
        vcs.track(source)
        progress("pipeline: dvc repro")
        summary.stages = vcs.repro(progress)
        progress(
            f"pipeline: ran {len(summary.stages)} stages"
            if summary.stages
            else "pipeline: up to date, no stage ran"
        )
        _gate(summary, params, source, progress)
        if commit:
            summary.commit = vcs.commit(vcs.pipeline_records(source), commit_message(summary))
            progress(
                f"commit: {summary.commit}"
                if summary.commit
                else "commit: nothing changed, nothing committed"
            )
            summary.pushed = bool(summary.commit) and vcs.push_if_remote(progress)
    return summary


def _take_in(summary: Summary, source: Path, contract: ContractParams, progress: Progress) -> None:
    """Validate the incoming folder whole, then copy what is new into a batch (or name the last batch)."""
    remove_leftovers(source, progress)
    files = _incoming(summary.incoming, progress)
    _validate(files, summary.incoming, contract, progress)
    summary.files = len(files)
    intake = plan_intake(files, source)
    if not intake.new:
        progress(f"intake: nothing new: the {len(files)} files are in the dataset already")
        summary.batch = (batch_names(source) or [None])[-1]
        return
    summary.batch = next_batch_name(source, date.today())
    progress(
        f"intake: {len(intake.new)} new files into {source / BATCHES / summary.batch}, "
        f"{len(intake.known)} already in the dataset"
    )
    summary.taken_in = take_in(intake, summary.incoming, source, summary.batch, progress)


def _gate(summary: Summary, params: Params, source: Path, progress: Progress) -> None:
    """Decide the registered challenger, unless an earlier retrain did; the store or a model failing is named."""
    from mlflow.exceptions import MlflowException  # here, not at the top: a refused retrain exits at once

    from aerofdi.diagnoser.files import DiagnoserFileError

    try:
        _decide(summary, params, source, progress)
    except (MlflowException, DiagnoserFileError) as error:
        raise RetrainError(
            f"gate: {error}\nThe pipeline is up to date; run the retrain again to gate "
            f"version {summary.version}."
        ) from error


def _decide(summary: Summary, params: Params, source: Path, progress: Progress) -> None:
    """Score the challenger and its champion on the holdout and the batch, decide, record."""
    from aerofdi.tracking import connect

    if not paths.REGISTERED.is_file():
        raise RetrainError(f"{paths.REGISTERED} is missing: the pipeline's `register` stage has not run")
    registered = json.loads(paths.REGISTERED.read_text())
    name, summary.version = registered["name"], registered["version"]
    client, _ = connect(params.tracking.experiment)
    summary.already = decided(client, name, summary.version)
    if summary.already:
        progress(f"gate: {name} version {summary.version} was {summary.already} already: nothing to decide")
        return
    sets = {DECIDING: holdout_recordings()}
    if not sets[DECIDING]:
        raise RetrainError(_no_holdout(source))
    if summary.batch:
        sets["batch"] = batch_recordings(source, summary.batch, params.contract)
    champion = compared_version(client, name, summary.version)
    report = run_gate(name, summary.version, champion, sets, params.retrain, progress)
    summary.gate = report | {
        "batch": summary.batch,
        "taken_in": summary.taken_in,
        "stages_run": summary.stages,
    }
    record(summary.gate, client, params.tracking.experiment)


def check_holdout(source: Path, params: Params) -> None:
    """Refuse at once, before anything is taken in or run, a rig whose holdout split will be empty: no
    `holdout/` folder of recordings, and no share of the others hashed into it."""
    folder = source / HOLDOUT_FOLDER
    if params.ingest.split.holdout == 0 and not (folder.is_dir() and find_recordings(folder)):
        raise RetrainError(_no_holdout(source) + "; nothing was taken in and nothing ran")


def _no_holdout(source: Path) -> str:
    return (
        f"no holdout recordings to gate on: put a frozen set in {source}/{HOLDOUT_FOLDER}/ "
        "(or set ingest.split.holdout) and run the retrain again"
    )


def holdout_recordings() -> Recordings:
    """The holdout split as ingestion left it: labelled recordings in physical units."""
    frame = pd.read_parquet(paths.split_file(paths.INTERIM, "holdout"))
    return [(str(rec), part.reset_index(drop=True)) for rec, part in frame.groupby("recording", sort=True)]


def batch_recordings(source: Path, batch: str, contract: ContractParams) -> Recordings:
    """A batch's recordings as ingestion reads them, named by their recording id."""
    return [
        (recording_id(path, source), load_recording(path, contract))
        for path in find_recordings(source / BATCHES / batch)
    ]


def commit_message(summary: Summary) -> str:
    """One line naming the batch and the decision; the reason and the files below it."""
    batch = f"batch {summary.batch}" if summary.batch else "no batch"
    gate = summary.gate
    if gate is None:
        head = f"retrain, {batch}: version {summary.version} already {summary.already}"
    elif gate["decision"] == PROMOTED:
        head = f"retrain, {batch}: {gate['model']} v{summary.version} promoted to champion"
    else:
        head = f"retrain, {batch}: {gate['model']} v{summary.version} rejected, champion stays v{gate['champion']}"
    body = [gate["reason"]] if gate else []
    if summary.taken_in:
        body.append(f"{len(summary.taken_in)} files taken in from {summary.incoming}")
    return "\n\n".join([head, "\n".join(body)]) if body else head


def preview(incoming: Path, progress: Progress = print) -> list[str]:
    """What a retrain would do now, changing nothing (no lock taken, no file written)."""
    params = load_params(paths.PARAMS)
    source = rig_source(params.ingest.source)
    check_holdout(source, params)
    holder = lock_holder(paths.RETRAIN_LOCK)
    if holder is not None:
        return [
            f"a retrain is running ({describe(holder)}): a retrain now would exit at once without changes"
        ]
    files = _incoming(incoming, progress)
    _validate(files, incoming, params.contract, progress)
    intake = plan_intake(files, source)
    stale = vcs.stale_stages()
    lines = []
    if not vcs.dvc_file(source).exists():
        lines.append(
            f"would start tracking {source} with DVC ({vcs.dvc_file(source)}): once, that alone makes "
            "ingest and physics stale, as both depend on data/raw"
        )
        stale = sorted({*stale, "ingest", "physics"})
    if intake.new:
        lines.append(
            f"would take in {len(intake.new)} of {len(files)} files as "
            f"{source / BATCHES / next_batch_name(source, date.today())}: "
            + ", ".join(p.relative_to(incoming).as_posix() for p, _ in intake.new)
        )
        lines.append(
            "would run dvc repro: ingest, physics and every stage after them (new data)"
            + (f"; stale already: {', '.join(stale)}" if stale else "")
        )
    else:
        lines.append(f"nothing new: the {len(files)} files are in the dataset already")
        lines.append(
            f"would run dvc repro: {', '.join(stale)}"
            if stale
            else "the pipeline is up to date: no stage would run"
        )
    lines.append(_gate_preview(params.retrain, fresh=bool(intake.new or stale)))
    return lines


def _gate_preview(retrain: RetrainParams, fresh: bool) -> str:
    rule = (
        f"promoting it only if on the {DECIDING} its isolation drops at most {retrain.isolation_tolerance:g} "
        f"and its false alarms per sensor-hour rise at most {retrain.false_alarm_tolerance:g}"
    )
    if fresh or not paths.REGISTERED.is_file():
        return f"would gate the new version against the champion, {rule}"
    from mlflow import MlflowClient

    from aerofdi.tracking import tracking_uri

    registered = json.loads(paths.REGISTERED.read_text())
    already = decided(MlflowClient(tracking_uri()), registered["name"], registered["version"])
    if already:
        return f"version {registered['version']} was {already} already: nothing to decide"
    return f"would gate version {registered['version']}, which has no decision yet, {rule}"
