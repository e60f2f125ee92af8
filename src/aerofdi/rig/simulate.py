"""Closed-loop simulation of the rig: engine, controller, sensors and faults, for a batch of recordings.

The loop runs at the 40 Hz sample rate with the actuators held over each sample (zero-order hold, the
convention the linear physics model uses too) and two RK4 sub-steps per sample for the engine. The
controller acts on the previous sample's measurement (one sample of computation delay) so that a fault
injected into a reading reaches the engine through the control law, as on a real bench.

Everything random about a recording (its noise, its ambient) comes in as arrays drawn from that
recording's own seed, so a recording is the same whichever batch it is simulated in.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from aerofdi.channels import AMBIENT, INPUTS, SENSORS, fault_column, true_column
from aerofdi.rig import controller, engine, sensors
from aerofdi.rig.engine import NOMINAL, Health
from aerofdi.rig.faults import Overlay, apply_overlay, hold_reading
from aerofdi.rig.params import TransducerParams

SUBSTEPS = 2
SETTLE_S = 15.0  # a run starts from rest at its first throttle setting


@dataclass(frozen=True)
class Conditions:
    """What a batch of R recordings of T samples runs under besides the throttle."""

    ambient: np.ndarray  # (R, T, 2): T2 (K), P2 (kPa)
    noise: np.ndarray  # (R, T, 6): sensor noise relative to the reading
    input_noise: np.ndarray  # (R, T, 4): actuator transducers' noise relative to the position
    health: Health = NOMINAL  # the unit's multipliers, floats or (R,) arrays


def _settled_start(
    pla0: np.ndarray, dt: float, health: Health = NOMINAL, t2=engine.T2, p2=engine.P2
) -> tuple[np.ndarray, controller.ControllerState]:
    """Engine and controller states after holding each recording's first PLA until steady."""
    n2 = controller.n2_demand(pla0)
    n1 = engine.N1_DESIGN * (n2 / engine.N2_DESIGN) ** 1.1
    x = np.stack([n1, n2, np.full_like(n1, 900.0), np.full_like(n1, 220.0)])
    lm = controller.fuel_feedforward(n2)
    d8, a1, a2 = controller.actuator_schedules(n1, n2)
    ctl = controller.initial_state(np.stack([lm, d8, a1, a2]))
    for _ in range(int(SETTLE_S / dt)):
        y = engine.outputs(x, ctl.actuators, health, t2, p2)
        u = controller.control_step(ctl, pla0, y[0], y[1], dt)
        for _ in range(SUBSTEPS):
            x = engine.rk4_step(x, u, dt / SUBSTEPS, health, t2, p2)
    return x, ctl


def simulate_batch(
    pla: np.ndarray,
    overlays: Sequence[Overlay],
    conditions: Conditions,
    transducers: TransducerParams,
    sensor_range_min: np.ndarray,
    sensor_range_max: np.ndarray,
    dt: float,
) -> dict[str, np.ndarray]:
    """Simulate R recordings of T samples (pla: (R, T)); returns arrays of shape (R, T) per column."""
    n_rec, n_t = pla.shape
    rel = np.stack([o.relative for o in overlays], axis=-1)  # (T, 6, R)
    pin = np.stack([o.pinned for o in overlays], axis=-1)
    held = np.stack([o.held for o in overlays], axis=-1)
    noise = np.moveaxis(conditions.noise, 0, -1)  # (T, 6, R)
    input_noise = np.moveaxis(conditions.input_noise, 0, -1)
    ambient = np.moveaxis(conditions.ambient, 0, -1)  # (T, 2, R)
    health = conditions.health
    x, ctl = _settled_start(pla[:, 0], dt, health, ambient[0, 0], ambient[0, 1])
    lag = sensors.lag_factors(transducers, dt)
    element = engine.outputs(x, ctl.actuators, health, ambient[0, 0], ambient[0, 1])  # noise-free
    measured = element.copy()
    frozen = measured.copy()
    out_u = np.empty((n_t, len(INPUTS), n_rec))
    out_true = np.empty((n_t, len(SENSORS), n_rec))
    out_meas = np.empty((n_t, len(SENSORS), n_rec))
    for k in range(n_t):
        t2, p2 = ambient[k]
        u = controller.control_step(ctl, pla[:, k], measured[0], measured[1], dt)
        element = sensors.lagged_reading(element, engine.outputs(x, u, health, t2, p2), lag)
        faulty = apply_overlay(element * (1.0 + noise[k]), rel[k], pin[k])
        acquired = sensors.digitise(faulty, sensor_range_min, sensor_range_max, transducers.adc_bits)
        reading = np.where(np.isnan(pin[k]), acquired, pin[k])
        measured, frozen = hold_reading(
            reading, held[k], held[k - 1] if k else np.zeros_like(held[0]), frozen
        )
        out_u[k] = u * (1.0 + input_noise[k])
        out_true[k] = element
        out_meas[k] = measured
        for _ in range(SUBSTEPS):
            x = engine.rk4_step(x, u, dt / SUBSTEPS, health, t2, p2)
    columns = {name: out_u[:, i].T for i, name in enumerate(INPUTS)}
    columns |= {name: conditions.ambient[:, :, i] for i, name in enumerate(AMBIENT)}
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
        frame |= {name: columns[name][r] for name in INPUTS + AMBIENT + SENSORS}
        frame |= {fault_column(s): overlay.labels[:, j].astype(str) for j, s in enumerate(SENSORS)}
        frame |= {true_column(s): columns[true_column(s)][r] for s in SENSORS}
        yield pd.DataFrame(frame)
