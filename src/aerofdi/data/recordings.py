"""Rig files on disk: one recording per CSV, Parquet, MAT (v5/v7) or NI TDMS file; writes are atomic.

A TDMS file holds one group of channels, one channel per column; without a `time` channel the time
comes from the channels' waveform timing (`wf_start_offset`, `wf_increment`), as NI DAQ software writes it.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.io
from nptdms import ChannelObject, TdmsFile, TdmsWriter

from aerofdi.atomic import atomic_write
from aerofdi.config import ContractParams
from aerofdi.data.contract import ContractError, Problem, check_recording, validate_recording

RECORDING_SUFFIXES: tuple[str, ...] = (".csv", ".parquet", ".mat", ".tdms")
TDMS_GROUP = "recording"  # the group write_recording puts the channels in

# MATLAB cannot load other variable names; savemat even skips some (a leading "_") with a warning.
_MATLAB_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,62}")


def read_recording(path: Path) -> pd.DataFrame:
    """Read one recording as its columns are stored; the contract checks and converts them later."""
    suffix = path.suffix.lower()
    if suffix not in RECORDING_SUFFIXES:
        reason = f"unknown file type {suffix!r}: expected {', '.join(RECORDING_SUFFIXES)}"
        raise ContractError([Problem(str(path), reason)])
    if not path.is_file():
        raise ContractError([Problem(str(path), "no such file")])
    try:
        if suffix == ".csv":
            return pd.read_csv(path)
        if suffix == ".parquet":
            return pd.read_parquet(path, engine="pyarrow")
        if suffix == ".tdms":
            return _frame_from_tdms(path, TdmsFile.read(path))
        content = scipy.io.loadmat(path, simplify_cells=True)
    except ContractError:
        raise
    # Parsers raise all sorts on a corrupt file (scipy even IndexError): the file is the problem.
    except Exception as err:
        raise ContractError([Problem(str(path), _unreadable(err, suffix))]) from err
    return _frame_from_mat(path, content)


def _unreadable(err: Exception, suffix: str) -> str:
    """Why a file could not be read, in one line and without the library's internals."""
    if isinstance(err, NotImplementedError) and suffix == ".mat":  # scipy's answer to HDF5
        return "MAT v7.3 (HDF5) is not supported: save with -v7"
    if isinstance(err, pd.errors.EmptyDataError):
        return "empty file"
    if isinstance(err, OSError) and err.strerror:
        return f"cannot read: {err.strerror}"
    message = str(err).strip().splitlines()
    return f"cannot read as {suffix[1:].upper()}: {message[0] if message else type(err).__name__}"


def _frame_from_mat(path: Path, content: dict[str, object]) -> pd.DataFrame:
    """Columns from one vector per top-level variable, or from the fields of a single struct."""
    variables = {name: value for name, value in content.items() if not name.startswith("__")}
    if len(variables) == 1 and isinstance(only := next(iter(variables.values())), dict):
        variables = only
    if not variables:
        raise ContractError([Problem(str(path), "MAT file holds no variables")])
    return _frame_from_vectors(path, variables)


def _frame_from_tdms(path: Path, tdms: TdmsFile) -> pd.DataFrame:
    """Columns from the channels of the file's one group; time from the waveform timing if no channel has it."""
    groups = [group for group in tdms.groups() if group.channels()]
    if len(groups) != 1:
        found = ", ".join(group.name for group in groups) or "none"
        raise ContractError(
            [Problem(str(path), f"TDMS groups with channels: {found}; a recording is one group")]
        )
    channels = groups[0].channels()
    variables: dict[str, object] = {channel.name: channel[:] for channel in channels}
    timed = [channel for channel in channels if "wf_increment" in channel.properties]
    if "time" not in variables and timed:
        variables = {"time": timed[0].time_track()} | variables
    return _frame_from_vectors(path, variables)


def _frame_from_vectors(path: Path, variables: dict[str, object]) -> pd.DataFrame:
    """One column per named vector (numbers or strings), all of one length."""
    columns: dict[str, np.ndarray] = {}
    problems: list[Problem] = []
    for name, value in variables.items():
        vector = np.atleast_1d(np.asarray(value))
        if isinstance(value, dict) or vector.ndim != 1 or vector.dtype.kind not in "biufUO":
            problems.append(Problem(str(path), "not a vector of numbers or strings", column=name))
            continue
        # A MATLAB char matrix pads shorter rows with blanks.
        columns[name] = np.char.rstrip(vector) if vector.dtype.kind == "U" else vector
    lengths = {len(vector) for vector in columns.values()}
    if len(lengths) > 1:
        sizes = ", ".join(f"{name} {len(vector)}" for name, vector in columns.items())
        problems.append(Problem(str(path), f"columns differ in length: {sizes}"))
    if problems:
        raise ContractError(problems)
    return pd.DataFrame(columns)


def find_recordings(root: Path) -> list[Path]:
    """Every rig file below `root`, sorted; skips hidden files and folders (`.dvc/`, temp files)."""
    if not root.is_dir():
        raise FileNotFoundError(f"no such directory: {root}")
    found: list[Path] = []
    for folder, subfolders, files in os.walk(root):
        subfolders[:] = [name for name in subfolders if not name.startswith(".")]
        found += [
            Path(folder, name)
            for name in files
            if not name.startswith(".") and Path(name).suffix.lower() in RECORDING_SUFFIXES
        ]
    return sorted(found)


def recording_id(path: Path, root: Path) -> str:
    """Stable name of a recording, e.g. `holdout/rig-0003`: its path below `root` minus suffix."""
    return path.relative_to(root).with_suffix("").as_posix()


def write_recording(df: pd.DataFrame, path: Path) -> None:
    """Write one recording in the format its suffix names, atomically; the index is not written."""
    suffix = path.suffix.lower()
    if suffix not in RECORDING_SUFFIXES:
        raise ValueError(f"unknown file type {suffix!r}: expected one of {RECORDING_SUFFIXES}")
    with atomic_write(path) as temp:
        if suffix == ".csv":
            df.to_csv(temp, index=False)
        elif suffix == ".parquet":
            df.to_parquet(temp, engine="pyarrow", index=False)
        elif suffix == ".tdms":
            with TdmsWriter(temp) as writer:
                writer.write_segment(
                    [ChannelObject(TDMS_GROUP, name, values) for name, values in _vectors(df).items()]
                )
        else:
            bad = [str(name) for name in df.columns if not _MATLAB_NAME.fullmatch(str(name))]
            if bad:
                raise ValueError(f"not valid MATLAB variable names: {bad}")
            scipy.io.savemat(temp, _vectors(df), appendmat=False, oned_as="column")


def _vectors(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """One vector per column: numbers as they are, text as fixed-width strings (a MATLAB char matrix)."""
    return {
        str(name): column.to_numpy(dtype=str if column.dtype.kind in "OSU" else None)
        for name, column in df.items()
    }


def load_recording(path: Path, contract: ContractParams, check_plausibility: bool = True) -> pd.DataFrame:
    """Read and validate one rig file; a file that cannot be read is a ContractError too."""
    return validate_recording(read_recording(path), str(path), contract, check_plausibility)


def validate_files(
    paths: Iterable[Path], contract: ContractParams, check_plausibility: bool = True
) -> dict[str, list[Problem]]:
    """Problems per file (none for a good one): a bad file never hides the files after it."""
    problems: dict[str, list[Problem]] = {}
    for path in paths:
        try:
            df = read_recording(path)
        except ContractError as err:
            problems[str(path)] = err.problems
        else:
            problems[str(path)] = check_recording(df, str(path), contract, check_plausibility)
    return problems
