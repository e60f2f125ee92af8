"""Ingestion: every rig file of a source validated, consolidated and split by recording.

A file without the ambient inputs T2 and P2 is taken at the standard day (`contract.standard_day`), so
every split has both; the manifest lists per recording the ones filled (`standard_day`), and the split
summary counts those recordings.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from aerofdi.atomic import file_md5
from aerofdi.channels import AMBIENT, INPUTS, NORMAL, SENSORS, fault_column, true_column
from aerofdi.config import SPLITS, ContractParams, SplitParams
from aerofdi.data.contract import ContractError, Problem, absent_ambient, format_report, validate_recording
from aerofdi.data.recordings import RECORDING_SUFFIXES, find_recordings, read_recording, recording_id
from aerofdi.data.splits import split_of

LABELS = [fault_column(s) for s in SENSORS]
TRUTH = [true_column(s) for s in SENSORS]
KEPT = ["time", "PLA", *INPUTS, *AMBIENT, *SENSORS, *LABELS, *TRUTH]


class IngestError(RuntimeError):
    """The source failed the contract; carries the report of every problem in every file."""


def read_source(
    source: Path, contract: ContractParams, split_params: SplitParams
) -> tuple[dict[str, pd.DataFrame], list[dict]]:
    """Load and validate every recording below `source`, split by id; all problems of all files in one error."""
    files = find_recordings(source)
    if not files:
        raise IngestError(f"{source}: no rig files ({', '.join(RECORDING_SUFFIXES)}) found")
    problems: dict[str, list[Problem]] = {str(path): [] for path in files}
    parts: dict[str, list[pd.DataFrame]] = {s: [] for s in SPLITS}
    manifest, seen = [], {}
    for path in files:
        rec_id = recording_id(path, source)
        if rec_id in seen:
            problems[str(path)] = [Problem(str(path), f"same recording id as {seen[rec_id]}")]
            continue
        seen[rec_id] = path
        try:
            raw = read_recording(path)
            frame = validate_recording(raw, str(path), contract)
        except ContractError as error:
            problems[str(path)] = error.problems
            continue
        split = split_of(rec_id, split_params)
        frame = frame[[c for c in KEPT if c in frame.columns]]
        frame.insert(0, "recording", rec_id)
        parts[split].append(frame)
        manifest.append(_manifest_entry(path, rec_id, split, frame, absent_ambient(raw)))
    if any(problems.values()):
        raise IngestError(format_report(problems))
    return {s: _concat(parts[s]) for s in SPLITS}, manifest


def _manifest_entry(
    path: Path, rec_id: str, split: str, frame: pd.DataFrame, standard_day: list[str]
) -> dict:
    faults = {s: sorted(set(frame[fault_column(s)].unique()) - {NORMAL}) for s in SENSORS}
    return {
        "recording": rec_id,
        "split": split,
        "file": str(path),
        "md5": file_md5(path),
        "samples": len(frame),
        "standard_day": standard_day,  # the ambient inputs the file lacks, filled with the standard day's
        "faults": {s: k for s, k in faults.items() if k},
    }


def _concat(frames: list[pd.DataFrame]) -> pd.DataFrame:
    """One split as a frame; columns absent from some recordings (PLA, truth) are NaN there."""
    if not frames:  # an empty split keeps the schema, so every stage can read it
        numeric = {c: pd.Series(dtype="float64") for c in ["time", *INPUTS, *AMBIENT, *SENSORS]}
        text = {c: pd.Series(dtype="string") for c in ["recording", *LABELS]}
        return pd.DataFrame(text | numeric)[["recording", "time", *INPUTS, *AMBIENT, *SENSORS, *LABELS]]
    data = pd.concat(frames, ignore_index=True)
    for column in LABELS + ["recording"]:
        data[column] = data[column].astype("string")
    return data


def split_summary(manifest: list[dict]) -> dict:
    """Recordings, samples and faulty recordings per (split, sensor, fault type): the class balance; and
    `standard_day`, the recordings without a T2 or P2 of their own."""
    summary: dict = {}
    for entry in manifest:
        s = summary.setdefault(
            entry["split"], {"recordings": 0, "samples": 0, "standard_day": 0, "faults": {}}
        )
        s["recordings"] += 1
        s["samples"] += entry["samples"]
        s["standard_day"] += bool(entry["standard_day"])
        for sensor, kinds in entry["faults"].items():
            for kind in kinds:
                key = f"{sensor}/{kind}"
                s["faults"][key] = s["faults"].get(key, 0) + 1
    return summary
