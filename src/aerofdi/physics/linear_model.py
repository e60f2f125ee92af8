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

import dataclasses
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal
import yaml

from aerofdi.channels import INPUTS, SENSORS

FORMAT = "aerofdi-linear-model/1"
POINT_KEYS: tuple[str, ...] = ("u0", "y0", "x0", "A", "B", "C", "D")
_TOP_KEYS = ("format", "dt", "inputs", "outputs", "states", "schedule", "points")
# Beyond this condition number of the eigenvector matrix the modal form loses digits: recurse instead.
_MAX_MODAL_COND = 1e8


class LinearModelError(ValueError):
    """A linear engine model, file or call that breaks the contract above."""


@dataclass(frozen=True, eq=False)
class OperatingPoint:
    """One linearisation in channel order (u0: INPUTS, y0: SENSORS), continuous or discrete per its model."""

    u0: np.ndarray
    y0: np.ndarray
    x0: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self) -> None:
        n = np.shape(self.x0)[0] if np.ndim(self.x0) == 1 else -1
        m, p = len(INPUTS), len(SENSORS)
        shapes = {"u0": (m,), "y0": (p,), "x0": (n,), "A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m)}
        for key, shape in shapes.items():
            value = np.array(getattr(self, key), dtype=float)
            if value.shape != shape or n < 1:
                raise LinearModelError(f"{key}: shape {value.shape}, expected {shape} (x0 sets n >= 1)")
            if not np.all(np.isfinite(value)):
                raise LinearModelError(f"{key}: non-finite numbers")
            value.flags.writeable = False
            object.__setattr__(self, key, value)

    @property
    def n_states(self) -> int:
        return self.x0.size

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, OperatingPoint):
            return NotImplemented
        return all(np.array_equal(getattr(self, k), getattr(other, k)) for k in POINT_KEYS)


@dataclass(frozen=True)
class LinearEngineModel:
    """One or more operating points with a common sample time (0: continuous) and state names."""

    points: tuple[OperatingPoint, ...]
    dt: float
    states: tuple[str, ...] = ()
    schedule: str | None = None  # None for a single point

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", tuple(self.points))
        object.__setattr__(self, "states", tuple(self.states))
        object.__setattr__(self, "dt", float(self.dt))
        if not self.points:
            raise LinearModelError("points: at least one operating point is needed")
        if any(p.n_states != self.points[0].n_states for p in self.points):
            raise LinearModelError("points: every point must have the same number of states")
        if not (math.isfinite(self.dt) and self.dt >= 0):
            raise LinearModelError(f"dt: {self.dt} is not a finite number >= 0")
        if self.states and (len(self.states) != self.n_states or len(set(self.states)) != len(self.states)):
            raise LinearModelError(f"states: need {self.n_states} distinct names, got {list(self.states)}")
        if self.schedule is None and len(self.points) > 1:
            raise LinearModelError("schedule: a model with several points needs a scheduling variable")
        if self.schedule is not None:
            values = schedule_values(self)
            if not np.all(np.diff(values) > 0):
                raise LinearModelError(
                    f"points: not strictly increasing in schedule {self.schedule!r}: {values.tolist()}"
                )

    @property
    def n_states(self) -> int:
        return self.points[0].n_states


def _schedule_source(model: LinearEngineModel) -> tuple[str, int]:
    """Where the scheduling variable lives: ("input", column of u) or ("state", index of x)."""
    name = model.schedule
    if name in SENSORS:
        raise LinearModelError(f"schedule: {name!r} is a measured sensor; schedule by an input or a model state")
    if name in INPUTS and name in model.states:
        raise LinearModelError(f"schedule: {name!r} names both an input and a state")
    if name in INPUTS:
        return "input", INPUTS.index(name)
    if name in model.states:
        return "state", model.states.index(name)
    raise LinearModelError(f"schedule: {name!r} is neither one of {list(INPUTS)} nor a state {list(model.states)}")


def schedule_values(model: LinearEngineModel) -> np.ndarray:
    """Each point's value of the scheduling variable."""
    kind, i = _schedule_source(model)
    return np.array([(p.u0 if kind == "input" else p.x0)[i] for p in model.points])


# ---------------------------------------------------------------- the file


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
    if not isinstance(names, list) or not all(isinstance(s, str) for s in names) or len(set(names)) != len(names):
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


def _named_vector(raw: dict, key: str, file_names: list[str], channels: tuple[str, ...], where: str) -> np.ndarray:
    values = raw.get(key)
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
    """Write `model` atomically in channel order; floats are written with repr precision, so loading is exact."""
    doc: dict = {"format": FORMAT, "dt": model.dt, "inputs": list(INPUTS), "outputs": list(SENSORS)}
    if model.states:
        doc["states"] = list(model.states)
    if len(model.points) == 1 and model.schedule is None:
        doc.update(_point_to_dict(model.points[0]))
    else:
        doc["schedule"] = model.schedule
        doc["points"] = [_point_to_dict(p) for p in model.points]
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=1 << 16)
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# ---------------------------------------------------------------- the system


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise LinearModelError(f"dt: {dt} must be a finite sample time > 0")
    return dt


def discretise(model: LinearEngineModel, dt: float) -> LinearEngineModel:
    """Zero-order-hold discretisation of every point; a discrete model must already have sample time `dt`."""
    dt = _check_dt(dt)
    if model.dt > 0:
        if not math.isclose(model.dt, dt, rel_tol=1e-9):
            raise LinearModelError(f"dt: the model is discrete with dt={model.dt}, asked for dt={dt}")
        return model
    points = []
    for p in model.points:
        n, m = p.B.shape
        # exp([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]
        aug = np.zeros((n + m, n + m))
        aug[:n, :n], aug[:n, n:] = p.A, p.B
        e = scipy.linalg.expm(aug * dt)
        points.append(dataclasses.replace(p, A=e[:n, :n], B=e[:n, n:]))
    return dataclasses.replace(model, points=tuple(points), dt=dt)


def _solve_steady(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if np.linalg.cond(a) > 1e12:
        raise LinearModelError("no steady state: A has an eigenvalue at 0 (continuous) or 1 (discrete)")
    return np.linalg.solve(a, b)


def steady_state_gain(point: OperatingPoint, dt: float) -> np.ndarray:
    """dy/du at steady state (6 x 4): D - C A^-1 B for dt == 0, D + C (I - A)^-1 B for dt > 0."""
    if dt == 0:
        return point.D - point.C @ _solve_steady(point.A, point.B)
    return point.D + point.C @ _solve_steady(np.eye(point.n_states) - point.A, point.B)


def to_control(point: OperatingPoint, dt: float) -> control.StateSpace:
    """The point as a python-control system in deviation variables (u - u0 in, y - y0 out); dt 0: continuous."""
    return control.ss(point.A, point.B, point.C, point.D, dt, inputs=list(INPUTS), outputs=list(SENSORS))


# ---------------------------------------------------------------- simulation


def simulate(model: LinearEngineModel, u: np.ndarray, dt: float, x_init: np.ndarray | None = None) -> np.ndarray:
    """The model's outputs (T, 6) for measured inputs u (T, 4), physical units, inputs held over each sample.

    y[k] depends on u[k] through D and on u[:k] through the state. The state starts at `x_init` (absolute,
    like x0) or, by default, at the model's equilibrium for u[0], so a recording that starts steady starts
    without a transient. A continuous model is discretised with zero-order hold first.
    """
    u = np.asarray(u, dtype=float)
    if u.ndim != 2:
        raise LinearModelError(f"u: shape {u.shape}, expected (T, {len(INPUTS)})")
    x = None if x_init is None else np.asarray(x_init, dtype=float)[None]
    return simulate_batch(model, u[None], dt, x)[0]


def simulate_batch(
    model: LinearEngineModel, u: np.ndarray, dt: float, x_init: np.ndarray | None = None
) -> np.ndarray:
    """`simulate` for R equal-length recordings at once: u (R, T, 4), x_init (R, n) or (n,) -> (R, T, 6)."""
    u = np.asarray(u, dtype=float)
    if u.ndim != 3 or u.shape[2] != len(INPUTS):
        raise LinearModelError(f"u: shape {u.shape}, expected (R, T, {len(INPUTS)}) in order {list(INPUTS)}")
    if not np.all(np.isfinite(u)):
        raise LinearModelError("u: non-finite inputs")
    if x_init is not None:
        x_init = np.broadcast_to(np.asarray(x_init, dtype=float), (u.shape[0], model.n_states))
    if u.shape[1] == 0:
        return np.empty((u.shape[0], 0, len(SENSORS)))
    model = discretise(model, dt)
    if len(model.points) == 1:
        return _simulate_point(model.points[0], u, x_init)
    return _simulate_scheduled(model, u, x_init)


def _simulate_point(p: OperatingPoint, u: np.ndarray, x_init: np.ndarray | None) -> np.ndarray:
    """Modal form: A = V diag(lam) V^-1, so each mode is a first-order IIR filter run by lfilter, in C.

    A complex pair runs as one complex filter (its twin is the conjugate), so the work is one filter per
    real mode or pair. About 3e7 samples/s on one core for 4 states.
    """
    lam, vec = np.linalg.eig(p.A)
    if np.linalg.cond(vec) > _MAX_MODAL_COND:
        return _simulate_recursion(p, u, x_init)
    # LAPACK returns exact conjugate pairs with conjugate eigenvectors: keep the one with imag > 0.
    keep = lam.imag >= 0
    w_rows = np.linalg.inv(vec)[keep]
    lam, vec = lam[keep], vec[:, keep]
    real = lam.imag == 0
    g_in = w_rows @ p.B  # mode inputs per unit du, (k, 4)
    cv = p.C @ vec
    n_real, n_pair = int(real.sum()), int((~real).sum())
    k = n_real + 2 * n_pair
    # rows: [real modes, Re pairs, Im pairs, du (4), 1] over time, so y = y0 + C x + D du is one matmul.
    s = np.empty((u.shape[0], k + len(INPUTS) + 1, u.shape[1]))
    du_t = s[:, k:-1]
    np.subtract(u.transpose(0, 2, 1), p.u0[:, None], out=du_t)
    s[:, -1] = 1.0
    for j, i in enumerate(np.flatnonzero(real)):
        s[:, j] = _run_mode(lam[i].real, g_in[i].real @ du_t, x_init, w_rows[i].real, p.x0)
    for j, i in enumerate(np.flatnonzero(~real)):
        z = _run_mode(lam[i], g_in[i].real @ du_t + 1j * (g_in[i].imag @ du_t), x_init, w_rows[i], p.x0)
        s[:, n_real + j], s[:, n_real + n_pair + j] = z.real, z.imag
    out = np.hstack([cv[:, real].real, 2 * cv[:, ~real].real, -2 * cv[:, ~real].imag, p.D, p.y0[:, None]])
    return s.transpose(0, 2, 1) @ out.T


def _run_mode(lam, w: np.ndarray, x_init, w_row, x0) -> np.ndarray:
    """z[k+1] = lam z[k] + w[k] along the last axis, from the mode's equilibrium for w[:, 0] or from x_init."""
    if x_init is None:
        if abs(1 - lam) < 1e-12:
            raise LinearModelError("no equilibrium for u[0] (an integrating mode): pass x_init")
        z0 = w[:, :1] / (1 - lam)
    else:
        z0 = ((x_init - x0) @ w_row)[:, None]
    return scipy.signal.lfilter([0.0, 1.0], [1.0, -lam], w, axis=-1, zi=z0)[0]


def _simulate_recursion(p: OperatingPoint, u: np.ndarray, x_init: np.ndarray | None) -> np.ndarray:
    """The plain state recursion, for an A that is not diagonalisable. About 1e6 samples/s."""
    du = u - p.u0
    if x_init is None:
        e = _solve_steady(np.eye(p.n_states) - p.A, p.B @ du[:, 0].T).T
    else:
        e = x_init - p.x0
    b_du = du @ p.B.T
    states = np.empty(b_du.shape)
    a_t = p.A.T
    for k in range(u.shape[1]):
        states[:, k] = e
        e = e @ a_t + b_du[:, k]
    return p.y0 + states @ p.C.T + du @ p.D.T


def _simulate_scheduled(model: LinearEngineModel, u: np.ndarray, x_init: np.ndarray | None) -> np.ndarray:
    """Linear-parameter-varying recursion over discrete points blended by the scheduling variable.

    x[k+1] = x0(s) + A(s)(x[k] - x0(s)) + B(s)(u[k] - u0(s)), y[k] = y0(s) + C(s)(x[k] - x0(s)) + D(s)(u[k] - u0(s))
    with s = u[k, j] or x[k, i]. A Python loop over samples, vectorised across the R recordings: about
    5e4 samples/s for one recording, nearly R times that for a batch.
    """
    kind, col = _schedule_source(model)
    sv = schedule_values(model)
    n, m, p = model.n_states, len(INPUTS), len(SENSORS)
    # One packed row per point, [x0, y0, u0, [[A, B], [C, D]]], so a blend is one multiply-add.
    packed = np.stack([
        np.concatenate([q.x0, q.y0, q.u0, np.block([[q.A, q.B], [q.C, q.D]]).ravel()]) for q in model.points
    ])
    step = np.diff(packed, axis=0)

    def blend(s: np.ndarray):
        i = np.clip(np.searchsorted(sv, s, side="right") - 1, 0, len(sv) - 2)
        a = np.clip((s - sv[i]) / (sv[i + 1] - sv[i]), 0.0, 1.0)
        q = packed[i] + a[:, None] * step[i]
        return q[:, :n], q[:, n:n + p], q[:, n + p:n + p + m], q[:, n + p + m:].reshape(-1, n + p, n + m)

    x = x_init.copy() if x_init is not None else _scheduled_equilibrium(model, u[:, 0], blend, kind, col)
    y = np.empty(u.shape[:2] + (p,))
    v = np.empty((u.shape[0], n + m, 1))
    for k in range(u.shape[1]):
        x0, y0, u0, mat = blend(u[:, k, col] if kind == "input" else x[:, col])
        v[:, :n, 0] = x - x0
        v[:, n:, 0] = u[:, k] - u0
        out = (mat @ v)[..., 0]
        y[:, k] = y0 + out[:, n:]
        x = x0 + out[:, :n]
    return y


def _scheduled_equilibrium(model: LinearEngineModel, u_first: np.ndarray, blend, kind: str, col: int) -> np.ndarray:
    """The blended model's equilibrium for each recording's first input (R, 4) -> (R, n)."""
    n = model.n_states

    def at(s: np.ndarray, u_r: np.ndarray) -> np.ndarray:
        x0, _, u0, mat = blend(s)
        lhs = np.eye(n) - mat[:, :n, :n]
        return x0 + np.linalg.solve(lhs, (mat[:, :n, n:] @ (u_r - u0)[..., None]))[..., 0]

    if kind == "input":
        return at(u_first[:, col], u_first)
    # Scheduled by a state: find s with x_eq(s)[col] == s; a clamped end holds if x_eq there lies beyond it.
    sv = schedule_values(model)
    result = []
    for u_r in u_first:
        gap = lambda s: at(np.array([s]), u_r[None])[0, col] - s  # noqa: E731
        if gap(sv[0]) <= 0:
            s = sv[0]
        elif gap(sv[-1]) >= 0:
            s = sv[-1]
        else:
            s = scipy.optimize.brentq(gap, sv[0], sv[-1], xtol=1e-300, rtol=1e-15)
        result.append(at(np.array([s]), u_r[None])[0])
    return np.array(result)
