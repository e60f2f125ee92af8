"""Rig files on disk: one recording per CSV, Parquet, MAT, NI TDMS or ASAM MDF4 file; writes are atomic.

A MAT file is v5/v7 (read by scipy) or v7.3, HDF5 behind MATLAB's 512-byte header (read by h5py).
A TDMS file holds one group of channels, one channel per column; without a `time` channel the time
comes from the channels' waveform timing (`wf_start_offset`, `wf_increment`), as NI DAQ software writes it.
An MDF4 file holds one channel group, its master channel the time. TDMS and MDF4 state units
(`unit_string`, the channel unit): they are read into `frame.attrs[UNITS_ATTR]` for the contract to check.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd
from nptdms import ChannelObject, TdmsFile, TdmsWriter

from aerofdi.atomic import atomic_write
from aerofdi.channels import UNITS
from aerofdi.config import ContractParams
from aerofdi.data.contract import UNITS_ATTR, ContractError, Problem, check_recording, validate_recording

# The formats write_recording writes, by name, and the suffix of each; read_recording reads them all.
WRITE_FORMATS: dict[str, str] = {
    "csv": ".csv",
    "parquet": ".parquet",
    "mat": ".mat",
    "mat73": ".mat",
    "tdms": ".tdms",
    "mf4": ".mf4",
}
RECORDING_SUFFIXES: tuple[str, ...] = tuple(dict.fromkeys(WRITE_FORMATS.values()))
TDMS_GROUP = "recording"  # the group write_recording puts the channels in
# MATLAB's header of a v7.3 file: 116 bytes of text, 8 of subsystem offset, version 0x0200, endian.
_MAT73_HEADER = (
    b"MATLAB 7.3 MAT-file, Created by: aerofdi, HDF5 schema 1.00 .".ljust(116) + bytes(8) + b"\x00\x02IM"
)
# MATLAB's class of each numeric dtype; a logical is stored as uint8.
_MATLAB_CLASSES = {"float64": "double", "float32": "single", "bool": "logical"} | {
    f"{sign}int{bits}": f"{sign}int{bits}" for sign in ("", "u") for bits in (8, 16, 32, 64)
}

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
        if suffix == ".mf4":
            return _frame_from_mdf(path)
        if _is_hdf5(path):
            content = _mat73_variables(path)
        else:
            import scipy.io  # 0.1 s of import that only .mat files need

            content = scipy.io.loadmat(path, simplify_cells=True)
    except ContractError:
        raise
    # Parsers raise all sorts on a corrupt file (scipy even IndexError): the file is the problem.
    except Exception as err:
        raise ContractError([Problem(str(path), _unreadable(err, suffix))]) from err
    return _frame_from_mat(path, content)


def _unreadable(err: Exception, suffix: str) -> str:
    """Why a file could not be read, in one line and without the library's internals."""
    if isinstance(err, NotImplementedError) and suffix == ".mat":  # scipy's answer to a v7.3 header
        return "MAT v7.3 header, but no HDF5 data after it"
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
    units = {channel.name: channel.properties.get("unit_string", "") for channel in channels}
    return _frame_from_vectors(path, variables, units)


def _frame_from_mdf(path: Path) -> pd.DataFrame:
    """Columns from the channels of the file's one channel group; time from its master channel."""
    from asammdf import MDF

    with MDF(path) as mdf:
        masters = [mdf.masters_db.get(i) for i in range(len(mdf.groups))]
        data_channels = {
            i: [j for j in range(len(group.channels)) if j != masters[i]]
            for i, group in enumerate(mdf.groups)
        }
        groups = [i for i, channels in data_channels.items() if channels]
        if len(groups) != 1:
            reason = f"{len(groups)} MDF4 channel groups hold channels: a recording is one, on one time base"
            raise ContractError([Problem(str(path), reason)])
        signals = [mdf.get(group=groups[0], index=j) for j in data_channels[groups[0]]]
    variables: dict[str, object] = {"time": signals[0].timestamps}
    for signal in signals:  # text channels are bytes in MDF4
        samples = signal.samples
        variables[signal.name] = np.char.decode(samples, "utf-8") if samples.dtype.kind == "S" else samples
    return _frame_from_vectors(path, variables, {signal.name: signal.unit for signal in signals})


def _is_hdf5(path: Path) -> bool:
    """A MAT v7.3 file, which is HDF5 behind MATLAB's header (v5/v7 files are not)."""
    import h5py

    return h5py.is_hdf5(path)


def _mat73_variables(path: Path) -> dict[str, object]:
    """The variables of a MAT v7.3 file as scipy gives those of v5: vectors, a struct as a dict of fields."""
    import h5py

    def value(item: h5py.Dataset | h5py.Group, name: str) -> object:
        matlab_class = item.attrs.get("MATLAB_class", b"").decode()
        if isinstance(item, h5py.Group) and matlab_class == "struct":
            return {field: value(member, field) for field, member in item.items()}
        if isinstance(item, h5py.Group) or matlab_class not in {"char", "cell", *_MATLAB_CLASSES.values()}:
            reason = f"MATLAB class {matlab_class or 'unknown'}: expected a numeric, char or cellstr vector"
            raise ContractError([Problem(str(path), reason, column=name)])
        if item.attrs.get("MATLAB_empty", 0):
            return np.array([], dtype=str if matlab_class == "char" else float)
        array = item[()].T  # HDF5 lists MATLAB's dimensions in reverse
        if matlab_class == "char":  # a char matrix: one string per row
            codes = np.ascontiguousarray(array, dtype=np.uint32)
            return codes.view(f"U{codes.shape[1]}")[:, 0]
        if matlab_class == "cell":  # a cellstr: each cell a reference to a char row
            return np.array(["".join(value(item.file[ref], name)) for ref in array.ravel()], dtype=object)
        return array.ravel() if min(array.shape, default=0) == 1 else array

    with h5py.File(path, "r") as content:
        # MATLAB keeps a cell's contents and its object data in "#refs#" and "#subsystem#".
        return {name: value(item, name) for name, item in content.items() if not name.startswith("#")}


def _frame_from_vectors(
    path: Path, variables: dict[str, object], units: dict[str, str] | None = None
) -> pd.DataFrame:
    """One column per named vector (numbers or strings), all of one length; the units the file states."""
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
    frame = pd.DataFrame(columns)
    frame.attrs[UNITS_ATTR] = {name: unit for name, unit in (units or {}).items() if unit}
    return frame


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


def write_recording(df: pd.DataFrame, path: Path, file_format: str | None = None) -> None:
    """Write one recording atomically, the index left out, in `file_format` (one of WRITE_FORMATS).

    The format defaults to the one the suffix names; `mat73` (MAT v7.3) needs saying, as it shares `.mat`.
    """
    suffix = path.suffix.lower()
    file_format = file_format or suffix[1:]
    if WRITE_FORMATS.get(file_format) != suffix:
        raise ValueError(
            f"cannot write {file_format!r} to a {suffix!r} file: expected one of {WRITE_FORMATS}"
        )
    with atomic_write(path) as temp:
        if file_format == "csv":
            df.to_csv(temp, index=False)
        elif file_format == "parquet":
            df.to_parquet(temp, engine="pyarrow", index=False)
        elif file_format == "tdms":
            with TdmsWriter(temp) as writer:
                writer.write_segment(
                    [
                        ChannelObject(TDMS_GROUP, name, values, properties=_unit(name, "unit_string"))
                        for name, values in _vectors(df).items()
                    ]
                )
        elif file_format == "mf4":
            _write_mdf(_vectors(df), temp)
        elif file_format == "mat73":
            _write_mat73(_matlab_vectors(df), temp)
        else:
            import scipy.io

            scipy.io.savemat(temp, _matlab_vectors(df), appendmat=False, oned_as="column")


def _vectors(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """One vector per column: numbers as they are, text as fixed-width strings (a MATLAB char matrix)."""
    return {
        str(name): column.to_numpy(dtype=str if column.dtype.kind in "OSU" else None)
        for name, column in df.items()
    }


def _matlab_vectors(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """The vectors of `df`, each a variable MATLAB can load."""
    bad = [str(name) for name in df.columns if not _MATLAB_NAME.fullmatch(str(name))]
    if bad:
        raise ValueError(f"not valid MATLAB variable names: {bad}")
    return _vectors(df)


def _unit(name: str, key: str) -> dict[str, str]:
    """The contract's unit of a channel under `key`, for the formats that carry units; none for others."""
    return {key: UNITS[name]} if name in UNITS else {}


def _write_mdf(vectors: dict[str, np.ndarray], path: Path) -> None:
    """One MDF4 channel group on the `time` column as master, the contract's units on its channels."""
    from asammdf import MDF, Signal

    if "time" not in vectors:
        raise ValueError("an MDF4 recording needs a time column: it is the master channel")
    time = vectors["time"]
    signals = [
        Signal(np.char.encode(values, "utf-8"), time, name=name, encoding="utf-8")
        if values.dtype.kind == "U"
        else Signal(values, time, name=name, **_unit(name, "unit"))
        for name, values in vectors.items()
        if name != "time"
    ]
    mdf = MDF(version="4.10")
    mdf.append(signals, common_timebase=True)
    with open(path, "wb") as out:  # a file object: given a path, asammdf would rename it to .mf4
        mdf.save(out, overwrite=True)


def _write_mat73(vectors: dict[str, np.ndarray], path: Path) -> None:
    """A MAT v7.3 file MATLAB loads: HDF5 behind MATLAB's header, each column an n×1 variable."""
    import h5py

    with h5py.File(path, "w", userblock_size=512, track_order=True) as content:
        for name, values in vectors.items():
            if values.dtype.kind == "U":  # a char matrix, padded with blanks as MATLAB pads it
                padded = np.char.ljust(values, max(values.dtype.itemsize // 4, 1))
                codes = padded.view(np.uint32).reshape(len(values), -1)
                if codes.max(initial=0) > 0xFFFF:
                    raise ValueError(f"{name}: MATLAB's char holds 16-bit characters only")
                data, matlab_class = codes.astype(np.uint16), "char"
            elif values.dtype.name in _MATLAB_CLASSES:
                matlab_class = _MATLAB_CLASSES[values.dtype.name]
                data = values.astype(np.uint8) if matlab_class == "logical" else values
            else:
                raise ValueError(f"{name}: {values.dtype} has no MATLAB class")
            dataset = content.create_dataset(name, data=data.reshape(len(values), -1).T)  # n×1 is HDF5's 1×n
            dataset.attrs["MATLAB_class"] = np.bytes_(matlab_class)
            if matlab_class == "char":
                dataset.attrs["MATLAB_int_decode"] = np.int32(2)
    with open(path, "r+b") as out:
        out.write(_MAT73_HEADER)


def load_recording(path: Path, contract: ContractParams, check_plausibility: bool = True) -> pd.DataFrame:
    """Read and validate one rig file (absent ambient inputs at the standard day); a file that cannot be
    read is a ContractError too."""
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
