"""Closed-loop simulation of the rig: engine, controller, sensors and faults, for a batch of recordings.

The loop runs at the 40 Hz sample rate with the actuators held over each sample (zero-order hold, the
convention the linear physics model uses too) and two RK4 sub-steps per sample for the engine. The
controller acts on the previous sample's measurement (one sample of computation delay) so that a fault
injected into a reading reaches the engine through the control law, as on a real bench.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
import pandas as pd

from aerofdi.channels import INPUTS, SENSORS, fault_column, true_column
from aerofdi.rig import controller, engine, sensors
from aerofdi.rig.faults import Overlay, apply_overlay

SUBSTEPS = 2
SETTLE_S = 15.0  # a run starts from rest at its first throttle setting


def _settled_start(pla0: np.ndarray, dt: float) -> tuple[np.ndarray, controller.ControllerState]:
    """Engine and controller states after holding each recording's first PLA until steady."""
    n2 = controller.n2_demand(pla0)
    n1 = engine.N1_DESIGN * (n2 / engine.N2_DESIGN) ** 1.1
    x = np.stack([n1, n2, np.full_like(n1, 900.0), np.full_like(n1, 220.0)])
    lm = controller.fuel_feedforward(n2)
    d8, a1, a2 = controller.actuator_schedules(n1, n2)
    ctl = controller.initial_state(np.stack([lm, d8, a1, a2]))
    for _ in range(int(SETTLE_S / dt)):
        y = engine.outputs(x, ctl.actuators)
        u = controller.control_step(ctl, pla0, y[0], y[1], dt)
        for _ in range(SUBSTEPS):
            x = engine.rk4_step(x, u, dt / SUBSTEPS)
    return x, ctl


def simulate_batch(
    pla: np.ndarray,
    overlays: Sequence[Overlay],
    dt: float,
    sensor_range_min: np.ndarray,
    sensor_range_max: np.ndarray,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """Simulate R recordings of T samples (pla: (R, T)); returns arrays of shape (R, T) per column."""
    n_rec, n_t = pla.shape
    rel = np.stack([o.relative for o in overlays], axis=-1)  # (T, 6, R)
    pin = np.stack([o.pinned for o in overlays], axis=-1)
    x, ctl = _settled_start(pla[:, 0], dt)
    lag = sensors.lag_factors(dt)
    element = engine.outputs(x, ctl.actuators)  # noise-free sensing element state
    measured = element.copy()
    out_u = np.empty((n_t, len(INPUTS), n_rec))
    out_true = np.empty((n_t, len(SENSORS), n_rec))
    out_meas = np.empty((n_t, len(SENSORS), n_rec))
    input_noise = sensors.input_noise()[:, None]
    for k in range(n_t):
        u = controller.control_step(ctl, pla[:, k], measured[0], measured[1], dt)
        element = sensors.lagged_reading(element, engine.outputs(x, u), lag)
        reading = sensors.noisy(element, rng, sensors.NOISE)
        reading = np.clip(reading, sensor_range_min[:, None], sensor_range_max[:, None])
        measured = apply_overlay(reading, rel[k], pin[k])
        out_u[k] = u * (1.0 + input_noise * rng.standard_normal(u.shape))
        out_true[k] = element
        out_meas[k] = measured
        for _ in range(SUBSTEPS):
            x = engine.rk4_step(x, u, dt / SUBSTEPS)
    columns = {name: out_u[:, i].T for i, name in enumerate(INPUTS)}
    columns |= {name: out_meas[:, j].T for j, name in enumerate(SENSORS)}
    columns |= {true_column(name): out_true[:, j].T for j, name in enumerate(SENSORS)}
    return columns


def recordings_frames(
    pla: np.ndarray, overlays: Sequence[Overlay], dt: float, columns: dict[str, np.ndarray]
) -> Iterator[pd.DataFrame]:
    """One contract-shaped frame per simulated recording."""
    time = np.arange(pla.shape[1]) * dt
    for r, overlay in enumerate(overlays):
        frame = {"time": time, "PLA": pla[r]}
        frame |= {name: columns[name][r] for name in INPUTS + SENSORS}
        frame |= {fault_column(s): overlay.labels[:, j].astype(str) for j, s in enumerate(SENSORS)}
        frame |= {true_column(s): columns[true_column(s)][r] for s in SENSORS}
        yield pd.DataFrame(frame)
