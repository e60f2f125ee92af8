"""Another engine's rig files in one step: what each channel holds, and contract limits it passes.

`describe_recordings` summarises every channel over a set of rig files: the units the files state,
samples, the range of its healthy rows (for a sensor the rows labelled normal, all rows where it has
no label column; for an input every row) and the labels seen. The ambient inputs T2 and P2 are
summarised where the files have them. `propose_limits` turns that into a
proposal for the user to check against the rig's data sheets:
- `plausible`: the healthy range widened on each side by MARGIN (10 %) of its span, then rounded
  outward to a tenth of the span's order of magnitude (600-760 kPa gives [580, 780]);
- `sensor_range`: the readings that short and open circuits pin (they read the measuring range's
  ends) where the files hold such faults; otherwise the plausible limits widened by RANGE_MARGIN
  (100 %) of the span, not below 0 for speeds, pressures and temperatures. A transducer's range is
  usually much wider than the engine's envelope: take it from the data sheet where there is one.
  It always contains the plausible limits.
`write_limits` puts a proposal into a params file, replacing the lines of `contract.sensor_range` and
`contract.plausible` only: every other byte (comments outside those blocks too) stays. An ambient
input the proposal has no limits for (files without T2, P2) keeps the limits the file had.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from aerofdi.atomic import atomic_write
from aerofdi.channels import AMBIENT, INPUTS, NORMAL, SENSORS, UNITS, fault_column
from aerofdi.config import load_params
from aerofdi.data.contract import UNITS_ATTR, ContractError, Problem
from aerofdi.data.recordings import read_recording

MARGIN = 0.1  # share of the healthy span each plausible limit lies beyond the data
RANGE_MARGIN = 1.0  # share of the healthy span the measuring range lies beyond the plausible limits
ABSOLUTE_UNITS = ("rpm", "kPa", "K")  # quantities that cannot go below 0
LIMITS = ("sensor_range", "plausible")  # the contract settings describe proposes
CHANNELS = SENSORS + INPUTS + AMBIENT  # the channels described, in the order params.yaml lists them


@dataclass
class ChannelSummary:
    """One channel over all files: what the proposal is made of."""

    units: set[str] = field(default_factory=set)
    samples: int = 0
    healthy_min: float = math.inf
    healthy_max: float = -math.inf
    short_circuit: float = math.inf  # lowest reading on a short_circuit row
    open_circuit: float = -math.inf  # highest reading on an open_circuit row
    labels: Counter[str] = field(default_factory=Counter)


@dataclass
class Description:
    """Rig files summarised: rows and rate per file, channels over all, and the files that could not be read."""

    rows: dict[str, int] = field(default_factory=dict)
    rate_hz: dict[str, float] = field(default_factory=dict)
    channels: dict[str, ChannelSummary] = field(default_factory=dict)
    unreadable: list[Problem] = field(default_factory=list)


def describe_recordings(paths: Iterable[Path]) -> Description:
    """Summarise every channel of the contract over `paths`; a file that cannot be read is listed, not fatal."""
    description = Description()
    for path in paths:
        try:
            frame = read_recording(path)
        except ContractError as error:
            description.unreadable += error.problems
            continue
        description.rows[str(path)] = len(frame)
        if "time" in frame:
            step = np.diff(pd.to_numeric(frame["time"], errors="coerce").to_numpy(dtype=float))
            step = step[np.isfinite(step) & (step > 0)]
            if step.size:
                description.rate_hz[str(path)] = 1.0 / float(np.median(step))
        for name in CHANNELS:
            if name in frame:
                summary = description.channels.setdefault(name, ChannelSummary())
                _add(summary, frame, name)
    return description


def _add(summary: ChannelSummary, frame: pd.DataFrame, name: str) -> None:
    """Fold one file's column `name` into its summary."""
    values = pd.to_numeric(frame[name], errors="coerce").to_numpy(dtype=float)
    finite = np.isfinite(values)
    label_column = fault_column(name)
    labels = frame[label_column].astype(str).to_numpy() if label_column in frame else None
    healthy = finite & (labels == NORMAL) if labels is not None else finite
    summary.samples += len(values)
    if unit := frame.attrs.get(UNITS_ATTR, {}).get(name):
        summary.units.add(unit)
    if healthy.any():
        summary.healthy_min = min(summary.healthy_min, float(values[healthy].min()))
        summary.healthy_max = max(summary.healthy_max, float(values[healthy].max()))
    if labels is not None:
        summary.labels.update(labels)
        short, open_ = finite & (labels == "short_circuit"), finite & (labels == "open_circuit")
        if short.any():
            summary.short_circuit = min(summary.short_circuit, float(values[short].min()))
        if open_.any():
            summary.open_circuit = max(summary.open_circuit, float(values[open_].max()))


def propose_limits(description: Description) -> dict[str, dict[str, dict[str, float]]]:
    """`sensor_range` and `plausible` per channel with healthy readings, in the layout of params.yaml."""
    limits: dict[str, dict[str, dict[str, float]]] = {key: {} for key in LIMITS}
    for name in CHANNELS:
        summary = description.channels.get(name)
        if summary is None or summary.healthy_min > summary.healthy_max:
            continue
        low, high = summary.healthy_min, summary.healthy_max
        span = high - low or abs(high) or 1.0  # a constant channel still gets room
        step = 10.0 ** (math.floor(math.log10(span)) - 1)
        plausible = _widened(low, high, MARGIN * span, step)
        limits["plausible"][name] = _interval(*plausible)
        if name in SENSORS:
            wide = _widened(*plausible, RANGE_MARGIN * span, step)
            if UNITS[name] in ABSOLUTE_UNITS:
                wide = (max(wide[0], 0.0), wide[1])
            pinned_low = summary.short_circuit if math.isfinite(summary.short_circuit) else wide[0]
            pinned_high = summary.open_circuit if math.isfinite(summary.open_circuit) else wide[1]
            limits["sensor_range"][name] = _interval(
                min(pinned_low, plausible[0]), max(pinned_high, plausible[1])
            )
    return limits


def _widened(low: float, high: float, margin: float, step: float) -> tuple[float, float]:
    """[low, high] widened by `margin` on each side, rounded outward to a multiple of `step`."""
    digits = max(0, -math.floor(math.log10(step)))  # so that 0.1 steps print as 6.3, not 6.300000000000001
    return (
        round(math.floor((low - margin) / step) * step, digits),
        round(math.ceil((high + margin) / step) * step, digits),
    )


def _interval(low: float, high: float) -> dict[str, float]:
    """An interval as params.yaml writes it: whole numbers without a decimal point."""
    return {
        key: int(value) if float(value).is_integer() else float(value)
        for key, value in (("min", low), ("max", high))
    }


def contract_yaml(limits: dict[str, dict[str, dict[str, float]]]) -> str:
    """The proposal as a `contract:` block to paste into params.yaml."""
    return yaml.safe_dump({"contract": limits}, sort_keys=False, default_flow_style=None)


def format_description(description: Description) -> str:
    """What the files hold, one line per channel, for the user to check the proposal against."""
    lines = [f"{problem}" for problem in description.unreadable]
    rates = Counter(f"{rate:.6g} Hz" for rate in description.rate_hz.values())
    rows = description.rows.values()
    if rows:
        lines.append(
            f"{len(description.rows)} rig files, {min(rows)} to {max(rows)} rows, "
            + ", ".join(f"{rate} ({count} files)" for rate, count in rates.items())
        )
    lines.append(
        f"{'channel':8} {'unit':6} {'samples':>9} {'healthy min':>12} {'healthy max':>12}  labels seen"
    )
    for name, summary in description.channels.items():
        units = ", ".join(sorted(summary.units)) or "-"
        seen = ", ".join(f"{label} {count}" for label, count in summary.labels.most_common()) or "-"
        lines.append(
            f"{name:8} {units:6} {summary.samples:>9} {summary.healthy_min:>12.6g} {summary.healthy_max:>12.6g}  {seen}"
        )
    return "\n".join(lines)


def write_limits(params_path: Path, limits: dict[str, dict[str, dict[str, float]]]) -> None:
    """Replace `contract.sensor_range` and `contract.plausible` in a params file, every other byte kept.

    Done on the text, as a YAML round trip would drop the file's comments; the result must load with
    `load_params`, or the file is left as it was.
    """
    text = params_path.read_bytes().decode("utf-8")
    limits = _with_kept_ambient(limits, yaml.safe_load(text))
    for key, mapping in limits.items():
        text = _replace_block(text, key, mapping, params_path)
    with atomic_write(params_path) as temp:
        temp.write_bytes(text.encode("utf-8"))
        try:
            load_params(temp)
        except yaml.YAMLError as error:
            raise ValueError(f"{params_path}: the rewritten file would not parse: {error}") from error


def _with_kept_ambient(limits: dict, current: dict) -> dict:
    """`limits` with the current plausible limits of each ambient input they lack."""
    if "plausible" not in limits:
        return limits
    kept = ((current or {}).get("contract") or {}).get("plausible") or {}
    lacking = {name: kept[name] for name in AMBIENT if name in kept and name not in limits["plausible"]}
    return limits | {"plausible": limits["plausible"] | lacking}


def _replace_block(text: str, key: str, mapping: dict, path: Path) -> str:
    """`text` with the entries under `contract.<key>` replaced by `mapping`, in block style."""
    lines = text.splitlines(keepends=True)
    contract = _find_key(lines, 0, len(lines), 0, "contract")
    if contract is None:
        raise ValueError(f"{path}: no top-level contract: block")
    end = _block_end(lines, contract, 0)
    inner = [_indent(line) for line in lines[contract + 1 : end] if _is_entry(line)]
    line_no = _find_key(lines, contract + 1, end, inner[0] if inner else 2, key)
    if line_no is None:
        raise ValueError(f"{path}: no contract.{key} block to replace: paste the printed one")
    indent = _indent(lines[line_no])
    newline = "\r\n" if lines[line_no].endswith("\r\n") else "\n"
    head = lines[line_no]
    if (rest := head.split(":", 1)[1].strip()) and not rest.startswith(
        "#"
    ):  # a flow mapping on the key's line
        head = f"{' ' * indent}{key}:{newline}"
    stop = _block_end(lines, line_no, indent)
    while stop > line_no + 1 and not lines[stop - 1].strip():  # blank lines after the block stay
        stop -= 1
    children = [line for line in lines[line_no + 1 : stop] if _is_entry(line)]
    child = _indent(children[0]) if children else indent + 2
    body = yaml.safe_dump(mapping, sort_keys=False, default_flow_style=None).splitlines()
    return "".join(lines[:line_no] + [head] + [f"{' ' * child}{row}{newline}" for row in body] + lines[stop:])


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip(" "))


def _is_entry(line: str) -> bool:
    """A line that holds YAML, not only a comment or blanks."""
    return bool(line.strip()) and not line.lstrip().startswith("#")


def _find_key(lines: list[str], start: int, stop: int, indent: int, key: str) -> int | None:
    """The index of the line `key:` at exactly `indent` spaces between `start` and `stop`."""
    pattern = re.compile(rf" {{{indent}}}{re.escape(key)}:(\s|$)")
    return next((i for i in range(start, stop) if pattern.match(lines[i])), None)


def _block_end(lines: list[str], start: int, indent: int) -> int:
    """The first line after `start` outside the block at `indent` (a comment at or left of it ends it too)."""
    for i in range(start + 1, len(lines)):
        if lines[i].strip() and _indent(lines[i]) <= indent:
            return i
    return len(lines)
