"""Intake of an incoming folder: all files valid or none taken; what the dataset holds already is skipped.

The dataset is the rig folder that `ingest.source` names, under data/raw (the ingest and physics stages
depend on data/raw, so new files there make them stale). New files go to `<source>/batches/<date>-<n>/`,
keeping their paths below the incoming folder, so recording ids stay unique and never move an old
recording to another split. A batch appears whole or not at all: it is copied into a hidden folder
beside its final place, each file fsync'ed, then renamed (`atomic.atomic_dir`); ingestion skips hidden
folders, and the next retrain removes one that a killed intake left (`remove_leftovers`).

`<source>/intake.json` keeps the md5 of every recording by its path below the source, so that a file
already taken in (by any name) is known by its content without hashing the whole dataset each time;
a recording it does not list (placed by hand, or by an intake killed before writing it) is hashed.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from datetime import date
from pathlib import Path

from aerofdi import paths
from aerofdi.atomic import atomic_dir, atomic_write_text, file_md5
from aerofdi.config import ContractParams
from aerofdi.data.contract import Problem
from aerofdi.data.recordings import find_recordings, recording_id, validate_files
from aerofdi.retrain import RetrainError

MANIFEST = "intake.json"
FORMAT = "aerofdi-intake/1"
BATCHES = "batches"


@dataclass(frozen=True)
class Intake:
    """What an incoming folder brings: its new files (with their md5) and those the dataset holds."""

    new: list[tuple[Path, str]]  # (incoming file, md5), in path order
    known: list[Path]  # same content as a recording of the dataset, or as an earlier file of the batch
    hashes: dict[str, str]  # the dataset's recordings before intake: path below the source -> md5


def rig_source(source: str) -> Path:
    """The rig folder that `ingest.source` names, if retraining can take files into it."""
    if source == "virtual":
        raise RetrainError(
            "ingest.source is 'virtual': the virtual rig makes its own recordings and takes in none. "
            "To retrain on rig data, set ingest.source in params.yaml to a folder under data/raw "
            "(for example data/raw/rig) holding the rig's recordings, with the frozen holdout set in its "
            "holdout/ subfolder, and run `aerofdi retrain --incoming DIR` again."
        )
    folder = Path(source)
    raw = paths.RAW.resolve()
    if raw not in folder.resolve().parents:
        raise RetrainError(
            f"ingest.source {source} is not a folder under {paths.RAW}: the pipeline depends on "
            f"{paths.RAW}, so DVC would not see files taken into it. Move it under {paths.RAW}/."
        )
    if not folder.is_dir():
        raise RetrainError(f"ingest.source {source}: no such folder")
    return folder


def check_incoming(files: list[Path], incoming: Path, contract: ContractParams) -> dict[str, list[Problem]]:
    """Problems per file, as ingestion would find them, and two files that would be one recording id."""
    problems = validate_files(files, contract)
    seen: dict[str, Path] = {}
    for path in files:
        rec = recording_id(path, incoming)
        if rec in seen:
            problems[str(path)].append(Problem(str(path), f"same recording id {rec!r} as {seen[rec]}"))
        seen.setdefault(rec, path)
    return problems


def dataset_hashes(source: Path) -> dict[str, str]:
    """md5 of every recording of the dataset by its path below `source`: intake.json's, else hashed now."""
    manifest = source / MANIFEST
    listed = json.loads(manifest.read_text())["files"] if manifest.is_file() else {}
    hashes = {}
    for path in find_recordings(source):
        name = path.relative_to(source).as_posix()
        hashes[name] = listed.get(name) or file_md5(path)
    return hashes


def plan_intake(files: list[Path], source: Path) -> Intake:
    """Which incoming files are new: by content, against the dataset and the files before them."""
    hashes = dataset_hashes(source)
    seen = set(hashes.values())
    new, known = [], []
    for path in files:
        md5 = file_md5(path)
        if md5 in seen:
            known.append(path)
        else:
            seen.add(md5)
            new.append((path, md5))
    return Intake(new, known, hashes)


def batch_names(source: Path) -> list[str]:
    """The batches taken in, oldest first (hidden leftovers of a killed intake aside)."""
    folder = source / BATCHES
    names = (
        [p.name for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")]
        if folder.is_dir()
        else []
    )
    return sorted(names, key=_batch_key)


def _batch_key(name: str) -> tuple[str, int]:
    day, _, n = name.rpartition("-")
    return (day, int(n)) if n.isdigit() else (name, 0)


def next_batch_name(source: Path, day: date) -> str:
    """`<day>-<n>`, n counting the day's batches from 1."""
    prefix = f"{day.isoformat()}-"
    taken = [
        int(name[len(prefix) :])
        for name in batch_names(source)
        if name.startswith(prefix) and name[len(prefix) :].isdigit()
    ]
    return f"{prefix}{max(taken, default=0) + 1}"


def remove_leftovers(source: Path, progress: Callable[[str], None] = print) -> None:
    """Remove what a killed intake left: a hidden batch folder or manifest temp file.

    Run under the retrain lock, before `dvc add`: no intake can be writing them, and DVC, which does not
    skip hidden files as ingestion does, would track them.
    """
    for leftover in [*(source / BATCHES).glob(".*"), *source.glob(f".{MANIFEST}.*")]:
        progress(f"intake: removing {leftover}, left by an intake that did not finish")
        shutil.rmtree(leftover) if leftover.is_dir() else leftover.unlink()


def take_in(
    intake: Intake, incoming: Path, source: Path, batch: str, progress: Callable[[str], None] = print
) -> list[str]:
    """Copy the new files into the batch folder, whole or not at all; then record them in intake.json.

    Returns the recordings' paths below the source.
    """
    batches = source / BATCHES
    batches.mkdir(parents=True, exist_ok=True)
    names = []
    with atomic_dir(batches / batch) as folder:
        folder.chmod(batches.stat().st_mode & 0o777)  # readable like the rest of the data, not mkdtemp's 0700
        for i, (path, _) in enumerate(intake.new, 1):
            target = folder / path.relative_to(incoming)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, target)
            with open(target, "rb") as copied:
                os.fsync(copied.fileno())
            names.append(f"{BATCHES}/{batch}/{path.relative_to(incoming).as_posix()}")
            if i == len(intake.new) or i % 20 == 0:
                progress(f"intake: {i}/{len(intake.new)} files copied")
    _fsync_dir(batches)  # the rename itself survives a power cut
    hashes = intake.hashes | dict(zip(names, (md5 for _, md5 in intake.new)))
    atomic_write_text(
        source / MANIFEST,
        json.dumps({"format": FORMAT, "files": dict(sorted(hashes.items()))}, indent=1) + "\n",
    )
    return names


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
