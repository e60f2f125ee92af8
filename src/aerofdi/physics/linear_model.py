"""The linear engine model: operating points, zero-order-hold discretisation and steady-state gains.

The file format is in `aerofdi.physics.model_file`; simulation in `aerofdi.physics.simulation`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from aerofdi.channels import INPUTS, SENSORS

if TYPE_CHECKING:
    import control

FORMAT = "aerofdi-linear-model/1"
POINT_KEYS: tuple[str, ...] = ("u0", "y0", "x0", "A", "B", "C", "D")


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


def schedule_source(model: LinearEngineModel) -> tuple[str, int]:
    """Where the scheduling variable lives: ("input", column of u) or ("state", index of x)."""
    name = model.schedule
    if name in SENSORS:
        raise LinearModelError(f"schedule: {name!r} is a measured sensor; use an input or a model state")
    if name in INPUTS and name in model.states:
        raise LinearModelError(f"schedule: {name!r} names both an input and a state")
    if name in INPUTS:
        return "input", INPUTS.index(name)
    if name in model.states:
        return "state", model.states.index(name)
    raise LinearModelError(f"schedule: {name!r} is neither an input nor a state {list(model.states)}")


def schedule_values(model: LinearEngineModel) -> np.ndarray:
    """Each point's value of the scheduling variable."""
    kind, i = schedule_source(model)
    return np.array([(p.u0 if kind == "input" else p.x0)[i] for p in model.points])


def check_dt(dt: float) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise LinearModelError(f"dt: {dt} must be a finite sample time > 0")
    return dt


def discretise(model: LinearEngineModel, dt: float) -> LinearEngineModel:
    """Zero-order-hold discretisation of every point; a discrete model must already have sample time `dt`."""
    dt = check_dt(dt)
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


def solve_steady(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if np.any(np.linalg.cond(a) > 1e12):
        raise LinearModelError("no steady state: A has an eigenvalue at 0 (continuous) or 1 (discrete)")
    return np.linalg.solve(a, b)


def steady_state_gain(point: OperatingPoint, dt: float) -> np.ndarray:
    """dy/du at steady state (6 x 4): D - C A^-1 B for dt == 0, D + C (I - A)^-1 B for dt > 0."""
    if dt == 0:
        return point.D - point.C @ solve_steady(point.A, point.B)
    return point.D + point.C @ solve_steady(np.eye(point.n_states) - point.A, point.B)


def to_control(point: OperatingPoint, dt: float) -> control.StateSpace:
    """The point as a python-control system in deviation variables: u - u0 in, y - y0 out.

    python-control loads here, not with the module: a diagnosis simulates without it, and starts sooner.
    """
    import control

    return control.ss(point.A, point.B, point.C, point.D, dt, inputs=list(INPUTS), outputs=list(SENSORS))
