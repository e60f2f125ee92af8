"""The rig-data contract: what a rig file must hold before any stage trusts it.

One recording per file: `.csv`, `.parquet`, `.mat` (MATLAB v5/v7, or v7.3, which is HDF5), `.tdms`
(NI TDMS) or `.mf4` (ASAM MDF4), one column per channel (in a MAT file: one vector per top-level
variable, or the fields of a single struct; in a TDMS or MDF4 file: the channels of its one group,
see `aerofdi.data.recordings`).

Required columns, numeric and finite on every row:
- `time` in s: strictly increasing and uniform: every step within `contract.rate_tolerance`
  (relative) of 1 / `contract.sample_rate_hz`.
- the inputs `LM, D8, A1, A2` and the sensors `N1, N2, P31, P6, T25, PH`
  (units in `aerofdi.channels.UNITS`). Where the file states a channel's unit (TDMS `unit_string`,
  MDF4 channel unit; the reader puts them in `frame.attrs[UNITS_ATTR]`), it must be that unit
  (a common spelling of it, such as `1/min` for rpm): a file in psi, °C or % speed is refused.

Optional columns:
- `PLA` in deg; if present, numeric and finite too.
- the ambient inputs `T2` (K) and `P2` (kPa), fan-inlet total temperature and pressure: numeric and
  finite when present, with units and plausibility checked as for the other inputs. A file without
  one of them was taken on the standard day as far as that one goes: `validate_recording` fills each
  absent column on its own with `channels.STANDARD_DAY` (a rig that measures T2 but not P2 keeps its
  T2), so every stage downstream sees both. The linear physics model assumes the standard day.
- the labels `fault_N1` ... `fault_PH`, one of `short_circuit, open_circuit, bias, spike, drift,
  periodic, stuck, normal` on every row; a missing label column means the sensor is normal throughout.

Plausibility (skipped with `check_plausibility=False`, e.g. for a rig run known to go off-design):
- a sensor reading outside `contract.plausible[sensor]` or its measuring range
  `contract.sensor_range[sensor]` must carry a fault label for that sensor;
- an input (ambient ones included) outside `contract.plausible[input]` is a problem.
Each such problem names the setting that decides it (`contract.plausible.PH`): another engine's
limits come from `aerofdi describe`.

A file needs at least 2 rows. Other columns (the virtual rig's `true_N1` ...) are ignored and kept.
Every problem is reported, each with its file, column and first bad row (0-based, counting data
rows; a time step is reported at the row it arrives at).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from aerofdi.channels import AMBIENT, CLASSES, INPUTS, NORMAL, SENSORS, STANDARD_DAY, UNITS, fault_column
from aerofdi.config import ContractParams
from aerofdi.schema import Interval

REQUIRED: tuple[str, ...] = ("time",) + INPUTS + SENSORS
OPTIONAL: tuple[str, ...] = ("PLA",) + AMBIENT  # numeric where present
NUMERIC: tuple[str, ...] = REQUIRED + OPTIONAL
_LIMIT_WORDS = {"plausible": "plausible", "sensor_range": "the measuring range"}
UNITS_ATTR = "units"  # key of `frame.attrs`: column -> unit as the file states it
# Spellings of the contract's units that DAQ software writes, lower case (compared ignoring case).
UNIT_SPELLINGS: dict[str, frozenset[str]] = {
    "s": frozenset({"s", "sec"}),
    "deg": frozenset({"deg", "°", "degree", "degrees"}),
    "mm": frozenset({"mm"}),
    "rpm": frozenset({"rpm", "1/min", "min-1", "min^-1", "r/min", "rev/min"}),
    "kPa": frozenset({"kpa"}),
    "K": frozenset({"k", "kelvin"}),
}


@dataclass(frozen=True)
class Problem:
    """One breach of the contract, located as precisely as the breach allows."""

    file: str
    reason: str
    column: str | None = None
    row: int | None = None

    def __str__(self) -> str:
        where = ", ".join(
            ([f"column {self.column}"] if self.column is not None else [])
            + ([f"row {self.row}"] if self.row is not None else [])
        )
        return f"{self.file}: {where}: {self.reason}" if where else f"{self.file}: {self.reason}"


class ContractError(Exception):
    """A file (or files) broke the contract; the message is the full report, one problem a line."""

    def __init__(self, problems: list[Problem]) -> None:
        super().__init__(problems)  # picklable: args rebuild the error
        self.problems = list(problems)

    def __str__(self) -> str:
        return "\n".join(str(problem) for problem in self.problems)


def check_recording(
    df: pd.DataFrame, file: str, contract: ContractParams, check_plausibility: bool = True
) -> list[Problem]:
    """Every breach of the contract in `df`, read from `file`; empty if it holds."""
    return _checked(df, file, contract, check_plausibility)[0]


def validate_recording(
    df: pd.DataFrame, file: str, contract: ContractParams, check_plausibility: bool = True
) -> pd.DataFrame:
    """The recording in the form every stage relies on: channels float64, all six labels as str, and
    the ambient inputs, at the standard day where the file lacks them (`standard_day`).

    Raises:
        ContractError: with every problem found, if the contract does not hold.
    """
    problems, numbers = _checked(df, file, contract, check_plausibility)
    if problems:
        raise ContractError(problems)
    # One frame built from the columns' arrays: a copy set column by column cost a streamed 1-s chunk
    # (41 rows) 8 ms of its diagnosis.
    labels = [fault_column(s) for s in SENSORS]
    columns = {
        name: numbers[name]
        if name in numbers
        else (df[name].astype(str) if name in labels else df[name]).array
        for name in df.columns
    }
    columns |= {label: np.full(len(df), NORMAL, dtype=object) for label in labels if label not in columns}
    out = pd.DataFrame(columns | standard_day(df))
    out.attrs = copy.deepcopy(df.attrs)  # as pandas copies them
    return out


def recording_channels(
    df: pd.DataFrame, file: str, contract: ContractParams, after: float | None = None
) -> dict[str, np.ndarray]:
    """A recording to diagnose, checked for structure (columns, types, time base), never for plausibility,
    with its fault labels ignored: each numeric channel as float64, the absent ambient inputs at the
    standard day. With `after` (finite), `df` continues a recording whose last row was at time `after`
    (a streamed part): its first step is checked from there, and one row is enough.

    Raises:
        ContractError: with every problem found, if the structure does not hold.
    """
    problems, numbers = _checked(df, file, contract, check_plausibility=False, labelled=False, after=after)
    if problems:
        raise ContractError(problems)
    return numbers | standard_day(df)


def absent_ambient(frame: pd.DataFrame) -> list[str]:
    """The ambient inputs `frame` lacks: those it was taken at the standard day for."""
    return [name for name in AMBIENT if name not in frame.columns]


def standard_day(frame: pd.DataFrame) -> dict[str, np.ndarray]:
    """Each ambient input `frame` lacks, at its standard-day value on every row (ingest and diagnosis alike)."""
    return {name: np.full(len(frame), STANDARD_DAY[name]) for name in absent_ambient(frame)}


def format_report(problems_by_file: Mapping[str, list[Problem]]) -> str:
    """Every problem of every file, one a line, then how many files failed."""
    lines = [str(problem) for problems in problems_by_file.values() for problem in problems]
    failed = sum(1 for problems in problems_by_file.values() if problems)
    lines.append(f"{failed} of {len(problems_by_file)} files failed the rig-data contract")
    return "\n".join(lines)


def _checked(
    df: pd.DataFrame,
    file: str,
    contract: ContractParams,
    check_plausibility: bool,
    labelled: bool = True,
    after: float | None = None,
) -> tuple[list[Problem], dict[str, np.ndarray]]:
    """The problems of `df`, and its numeric channels as float64 arrays for the caller to keep; without
    `labelled`, its fault labels are not read; `after`: as `recording_channels` has it."""
    problems: list[Problem] = []
    if len(df) < (2 if after is None else 1):
        whole = "a recording needs at least 2" if after is None else "a part of a recording needs at least 1"
        problems.append(Problem(file, f"{len(df)} data rows: {whole}"))
    ignored = set() if labelled else {fault_column(s) for s in SENSORS}  # labels not read: not checked
    duplicated = set(df.columns[df.columns.duplicated()]) - ignored
    problems += [Problem(file, "appears more than once", column=str(name)) for name in duplicated]
    problems += [Problem(file, "missing required column", column=name) for name in REQUIRED if name not in df]
    present = [name for name in df.columns if name not in duplicated]

    numbers: dict[str, np.ndarray] = {}
    for name in NUMERIC:
        if name in present:
            numbers[name], found = _as_numbers(df[name], file, name)
            problems += found
    if "time" in numbers:
        problems += _time_problems(numbers["time"], file, contract, after)
    labels = {s: df[fault_column(s)] for s in SENSORS if labelled and fault_column(s) in present}
    for sensor, label in labels.items():
        problems += _unknown_labels(label, file, fault_column(sensor))
    problems += _unit_problems(df.attrs.get(UNITS_ATTR, {}), file, present)
    if check_plausibility:
        for name in INPUTS + AMBIENT + SENSORS:
            if name in numbers:
                problems += _implausible(numbers[name], labels.get(name), contract, file, name)
    return problems, numbers


def _unit_problems(units: Mapping[str, str], file: str, present: list[str]) -> list[Problem]:
    """Channels whose stated unit is not the contract's: a psi or °C file would pass every limit wrongly."""
    return [
        Problem(file, f"unit {unit}, expected {UNITS[name]}", column=name)
        for name, unit in units.items()
        if name in UNITS and name in present and unit.strip().casefold() not in UNIT_SPELLINGS[UNITS[name]]
    ]


def _as_numbers(column: pd.Series, file: str, name: str) -> tuple[np.ndarray, list[Problem]]:
    """`column` as float64 (NaN where not a number); its non-numeric and non-finite rows."""
    if column.dtype.kind in "iuf":
        values = column.to_numpy(dtype=np.float64, na_value=np.nan)
        not_number = np.zeros(len(values), dtype=bool)
    else:
        raw = column.to_numpy(dtype=object)
        # Text that reads as a number is a number; a column of booleans or dates is not.
        if column.dtype.kind in "OSU":
            values = pd.to_numeric(raw, errors="coerce").astype(np.float64)
        else:
            values = np.full(len(raw), np.nan)
        not_number = np.isnan(values) & ~pd.isna(raw)
    problems = _first_bad(not_number, file, name, lambda row: f"not a number: {column.iloc[row]!r}")
    problems += _first_bad(~np.isfinite(values) & ~not_number, file, name, lambda row: "NaN or inf")
    return values, problems


def _unknown_labels(label: pd.Series, file: str, column: str) -> list[Problem]:
    """Label values outside the fault classes (a blank cell too)."""
    return _first_bad(
        ~label.isin(CLASSES).to_numpy(dtype=bool),
        file,
        column,
        lambda row: f"unknown label {label.iloc[row]!r}: expected one of {', '.join(CLASSES)}",
    )


def _time_problems(
    time: np.ndarray, file: str, contract: ContractParams, after: float | None = None
) -> list[Problem]:
    """Steps that go backwards or off the nominal period, each reported at the row it arrives at; with
    `after`, the time of the row before `time`'s first, that step too."""
    if after is not None:
        found = _time_problems(np.r_[after, time], file, contract)
        return [dataclasses.replace(p, row=p.row - 1) for p in found]
    step = np.diff(time)
    forward = step > 0  # False for NaN steps, which the finiteness check already reports
    backward = np.isfinite(step) & ~forward
    period = 1.0 / contract.sample_rate_hz
    off_rate = forward & (np.abs(step - period) > contract.rate_tolerance * period)
    tolerance = f"{contract.sample_rate_hz:g} Hz ± {100 * contract.rate_tolerance:g}%"
    expected = f"expected {period:g} s ({tolerance}), set by contract.sample_rate_hz, contract.rate_tolerance"
    problems = _first_bad(
        np.r_[False, backward],
        file,
        "time",
        lambda row: f"not strictly increasing: {time[row]:g} s after {time[row - 1]:g} s",
    )
    problems += _first_bad(
        np.r_[False, off_rate],
        file,
        "time",
        lambda row: f"time step {time[row] - time[row - 1]:g} s, {expected}",
    )
    return problems


def _implausible(
    values: np.ndarray, label: pd.Series | None, contract: ContractParams, file: str, name: str
) -> list[Problem]:
    """Readings outside the plausible interval or the measuring range that no fault label explains.

    Inputs have no labels and no measuring range. A faulty reading may leave the range (the virtual
    rig biases a reading after the DAQ clipped it), a healthy one cannot. Ambient inputs are optional,
    and so may be their limits in an older params file: a file that has one needs its setting.
    """
    if name not in contract.plausible:
        return [Problem(file, f"no limits to check it against: set contract.plausible.{name}", name)]
    unexplained = np.isfinite(values)
    if label is not None:
        unexplained &= (label == NORMAL).to_numpy(dtype=bool, na_value=False)
    if name not in SENSORS:
        why = ""
    else:
        why = " on a row labelled normal" if label is not None else " and no fault label"
    problems: list[Problem] = []
    for setting in ("plausible", "sensor_range") if name in SENSORS else ("plausible",):
        limits: Interval = getattr(contract, setting)[name]
        message = (
            f"{UNITS[name]} outside {_LIMIT_WORDS[setting]} [{limits.min:g}, {limits.max:g}]{why}, "
            f"set by contract.{setting}.{name}"
        )
        outside = unexplained & ((values < limits.min) | (values > limits.max))
        problems += _first_bad(outside, file, name, lambda row, message=message: f"{values[row]:g} {message}")
    return problems


def _first_bad(mask: np.ndarray, file: str, column: str, describe: Callable[[int], str]) -> list[Problem]:
    """A problem at the first True row of `mask`, saying how many rows share it; none if no row."""
    count = int(np.count_nonzero(mask))
    if count == 0:
        return []
    row = int(np.argmax(mask))
    more = f" (first of {count} rows)" if count > 1 else ""
    return [Problem(file, describe(row) + more, column=column, row=row)]
