"""A user's linear engine model: its YAML contract, zero-order-hold discretisation and fast simulation.

The file (``format: aerofdi-linear-model/1``) holds one linearisation about an operating point::

    format: aerofdi-linear-model/1
    dt: 0.0          # 0 for continuous time, else the sample time in s
    inputs: [LM, D8, A1, A2]
    outputs: [N1, N2, P31, P6, T25, PH]
    states: [...]    # names, optional
    u0: {LM: ..., D8: ..., A1: ..., A2: ...}   # the operating point
    y0: {N1: ..., N2: ..., P31: ..., P6: ..., T25: ..., PH: ...}
    x0: [...]
    A: [[...]]       # n x n
    B: [[...]]       # n x len(inputs), columns in the order of `inputs`
    C: [[...]]       # len(outputs) x n, rows in the order of `outputs`
    D: [[...]]       # len(outputs) x len(inputs)

meaning dx/dt = A(x - x0) + B(u - u0) and y = y0 + C(x - x0) + D(u - u0); for dt > 0 the difference
equation x[k+1] - x0 = A(x[k] - x0) + B(u[k] - u0) with the same output equation.

Several linearisations along the operating line go in one file as a list, blended piecewise-linearly::

    format: aerofdi-linear-model/1
    dt: 0.0
    inputs: [...]
    outputs: [...]
    states: [...]
    schedule: LM     # one of the inputs or one of the model's state names; never a measured sensor
    points:
      - {u0: {...}, y0: {...}, x0: [...], A: [[...]], B: [[...]], C: [[...]], D: [[...]]}
      - ...

A point's schedule value is u0[schedule] (an input) or x0[i] (the state named `schedule`); points must be
strictly increasing in it. Between two points every one of u0, y0, x0, A, B, C and D is blended with the same
weights; outside the span the nearest end point is used.

`inputs` and `outputs` may come in any order and may name more channels than `channels.INPUTS` and
`channels.SENSORS`: the model is mapped to channel order, and an extra input is held at its u0. A missing
channel, an unknown key, a wrong shape or a non-finite number is a `LinearModelError` that names the file
and the key. Inputs are held over each sample period (zero-order hold), the convention of the whole rig.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import yaml

from aerofdi.atomic import atomic_write_text
from aerofdi.channels import INPUTS, SENSORS
from aerofdi.physics.linear_model import (
    FORMAT,
    POINT_KEYS,
    LinearEngineModel,
    LinearModelError,
    OperatingPoint,
)

_TOP_KEYS = ("format", "dt", "inputs", "outputs", "states", "schedule", "points")


def _fail(where: str, key: str, why: str) -> LinearModelError:
    return LinearModelError(f"{where}: {key}: {why}")


def _number(value: object, where: str, key: str) -> float:
    # PyYAML reads 1e-5 (no dot) as a string, so a numeric string is taken too.
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise _fail(where, key, f"expected a number, got {value!r}")
    try:
        number = float(value)
    except ValueError:
        raise _fail(where, key, f"expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise _fail(where, key, f"non-finite number {value!r}")
    return number


def _names(raw: dict, key: str, required: tuple[str, ...], where: str) -> list[str]:
    names = raw.get(key)
    listed = isinstance(names, list) and all(isinstance(s, str) for s in names)
    if not listed or len(set(names)) < len(names):
        raise _fail(where, key, f"expected a list of distinct names, got {names!r}")
    missing = [c for c in required if c not in names]
    if missing:
        raise _fail(where, key, f"missing {missing}")
    return names


def _array(raw: dict, key: str, shape: tuple[int | None, ...], where: str) -> np.ndarray:
    if key not in raw:
        raise _fail(where, key, "missing")
    rows = raw[key] if len(shape) == 2 else [raw[key]]
    if not isinstance(rows, list) or not all(isinstance(row, list) for row in rows):
        raise _fail(where, key, f"expected {'a list of rows' if len(shape) == 2 else 'a list'} of numbers")
    if len(shape) == 2:
        lengths = sorted({len(row) for row in rows})
        ok, got = len(rows) == shape[0] and lengths == [shape[1]], f"{len(rows)} rows of lengths {lengths}"
    else:
        ok, got = len(rows[0]) >= 1 and shape[0] in (None, len(rows[0])), f"length {len(rows[0])}"
    if not ok:
        want = "a non-empty list" if shape == (None,) else f"shape {shape}"
        raise _fail(where, key, f"{got}, expected {want}")
    values = np.array([[_number(v, where, key) for v in row] for row in rows])
    return values if len(shape) == 2 else values[0]


def _named_vector(raw: dict, key: str, file_names: list[str], channels: tuple[str, ...], where: str):
    if key not in raw:
        raise _fail(where, key, "missing")
    values = raw[key]
    if not isinstance(values, dict):
        raise _fail(where, key, f"expected a mapping name: value, got {values!r}")
    unknown = [k for k in values if k not in file_names]
    missing = [c for c in channels if c not in values]
    if unknown or missing:
        raise _fail(where, key, f"unknown {unknown}, missing {missing}")
    return np.array([_number(values[c], where, f"{key}.{c}") for c in channels])


def _point_from_dict(raw: object, where: str, inputs: list[str], outputs: list[str]) -> OperatingPoint:
    if not isinstance(raw, dict):
        raise _fail(where, "point", "expected a mapping")
    unknown = [k for k in raw if k not in POINT_KEYS]
    if unknown:
        raise _fail(where, str(unknown[0]), f"unknown key (a point has {list(POINT_KEYS)})")
    cols = [inputs.index(c) for c in INPUTS]
    rows = [outputs.index(s) for s in SENSORS]
    x0 = _array(raw, "x0", (None,), where)
    n, m, p = x0.size, len(inputs), len(outputs)
    return OperatingPoint(
        u0=_named_vector(raw, "u0", inputs, INPUTS, where),
        y0=_named_vector(raw, "y0", outputs, SENSORS, where),
        x0=x0,
        A=_array(raw, "A", (n, n), where),
        B=_array(raw, "B", (n, m), where)[:, cols],
        C=_array(raw, "C", (p, n), where)[rows, :],
        D=_array(raw, "D", (p, m), where)[np.ix_(rows, cols)],
    )


def load_linear_model(path: str | os.PathLike) -> LinearEngineModel:
    """Read and check a linear engine model file (see the module docstring for the contract)."""
    where = str(path)
    try:
        raw = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as err:
        raise LinearModelError(f"{where}: not valid YAML: {err}") from err
    if not isinstance(raw, dict):
        raise LinearModelError(f"{where}: expected a mapping at the top level")
    if raw.get("format") != FORMAT:
        raise _fail(where, "format", f"expected {FORMAT!r}, got {raw.get('format')!r}")
    allowed = _TOP_KEYS if "points" in raw else _TOP_KEYS[:-1] + POINT_KEYS
    unknown = [k for k in raw if k not in allowed]
    if unknown:
        raise _fail(where, str(unknown[0]), "unknown key")
    inputs = _names(raw, "inputs", INPUTS, where)
    outputs = _names(raw, "outputs", SENSORS, where)
    states = raw.get("states", [])
    if not isinstance(states, list) or not all(isinstance(s, str) for s in states):
        raise _fail(where, "states", f"expected a list of names, got {states!r}")
    schedule = raw.get("schedule")
    if schedule is not None and not isinstance(schedule, str):
        raise _fail(where, "schedule", f"expected a name, got {schedule!r}")
    if "points" in raw:
        if not isinstance(raw["points"], list) or not raw["points"]:
            raise _fail(where, "points", "expected a non-empty list of operating points")
        labelled = [(f"{where}: points[{i}]", p) for i, p in enumerate(raw["points"])]
    else:
        labelled = [(where, {k: raw[k] for k in POINT_KEYS if k in raw})]
    if "dt" not in raw:
        raise _fail(where, "dt", "missing")
    dt = _number(raw["dt"], where, "dt")
    points = [_labelled(label, _point_from_dict, point, label, inputs, outputs) for label, point in labelled]
    return _labelled(where, LinearEngineModel, tuple(points), dt, tuple(states), schedule)


def _labelled(where: str, make, *args):
    """Call `make`, prefixing `where` to a LinearModelError that does not name it yet."""
    try:
        return make(*args)
    except LinearModelError as err:
        if str(err).startswith(where):
            raise
        raise LinearModelError(f"{where}: {err}") from err


def _point_to_dict(point: OperatingPoint) -> dict:
    return {
        "u0": dict(zip(INPUTS, point.u0.tolist())),
        "y0": dict(zip(SENSORS, point.y0.tolist())),
        **{key: getattr(point, key).tolist() for key in POINT_KEYS[2:]},
    }


def save_linear_model(model: LinearEngineModel, path: str | os.PathLike) -> None:
    """Write `model` atomically, in channel order, floats at repr precision so that loading it is exact."""
    doc: dict = {"format": FORMAT, "dt": model.dt, "inputs": list(INPUTS), "outputs": list(SENSORS)}
    if model.states:
        doc["states"] = list(model.states)
    if len(model.points) == 1 and model.schedule is None:
        doc.update(_point_to_dict(model.points[0]))
    else:
        doc["schedule"] = model.schedule
        doc["points"] = [_point_to_dict(p) for p in model.points]
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=1 << 16)
    atomic_write_text(Path(path), text)
