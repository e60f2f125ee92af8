"""The bench controller: PLA speed schedule, PI fuel control with limits, and actuator schedules.

It reads the *measured* sensors, as a real electronic controller does, so a faulty N1 or N2 sensor moves
the engine: the fuel loop governs measured N2, the nozzle and fan guide vanes are scheduled on measured N1,
and the HPC stators on measured N2. All arrays carry a batch axis of recordings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aerofdi.rig.engine import D8_DESIGN, LM_MAX, N1_DESIGN, N2_DESIGN

# Speed schedule: idle at PLA 20, the paper's working range 45-60 spans most of the HP speed range.
PLA_SCHEDULE = (20.0, 45.0, 60.0, 75.0)
N2_SCHEDULE = (8500.0, 10500.0, 13800.0, 14200.0)
KP = 40.0  # mm of valve per unit of normalised N2 error
KI = 60.0  # mm/s per unit of normalised N2 error
LM_RATE = 6.0  # mm/s, fuel valve slew limit
LM_LIMITS = (7.0, 19.8)  # mm: the minimum-fuel stop holds the engine near idle
TAU_ACTUATOR = 0.05  # s, valve and vane actuator lag


def n2_demand(pla):
    """HP spool speed demanded by the throttle (rpm), piecewise linear from idle to maximum dry."""
    return np.interp(pla, PLA_SCHEDULE, N2_SCHEDULE)


def fuel_feedforward(n2_dem):
    """Valve position that holds a demanded N2 at steady state, from the engine's approximate fuel map."""
    return LM_MAX * ((n2_dem / N2_DESIGN) ** 2.5) ** (1 / 1.1)


def actuator_schedules(n1_measured, n2_measured):
    """Nozzle (D8), fan IGV (A1) and HPC VSV (A2) demands from the measured spool speeds."""
    n1 = n1_measured / N1_DESIGN
    n2 = n2_measured / N2_DESIGN
    d8 = np.clip(D8_DESIGN + 30.0 - 40.0 * (n1 - 0.7) / 0.3, 400.0, 480.0)
    a1 = np.clip(-25.0 + 25.0 * (n1 - 0.65) / 0.35, -30.0, 5.0)
    a2 = np.clip(-35.0 + 35.0 * (n2 - 0.7) / 0.3, -40.0, 5.0)
    return d8, a1, a2


@dataclass
class ControllerState:
    """Integrator and actuator positions, one entry per recording of the batch."""

    integral: np.ndarray
    actuators: np.ndarray  # (4, R): LM, D8, A1, A2


def initial_state(actuators: np.ndarray) -> ControllerState:
    """A controller at rest with its actuators where they are."""
    return ControllerState(integral=np.zeros(actuators.shape[1]), actuators=actuators.copy())


def control_step(state: ControllerState, pla, n1_measured, n2_measured, dt: float) -> np.ndarray:
    """Advance the controller one sample; returns the actuator positions (4, R) held over the next sample."""
    n2_dem = n2_demand(pla)
    error = (n2_dem - n2_measured) / N2_DESIGN
    lm_cmd = fuel_feedforward(n2_dem) + KP * error + KI * state.integral
    saturated = ((lm_cmd >= LM_LIMITS[1]) & (error > 0)) | ((lm_cmd <= LM_LIMITS[0]) & (error < 0))
    state.integral = state.integral + np.where(saturated, 0.0, error * dt)  # anti-windup
    lm_cmd = np.clip(lm_cmd, *LM_LIMITS)
    d8, a1, a2 = actuator_schedules(n1_measured, n2_measured)
    demand = np.stack([lm_cmd, d8, a1, a2])
    lagged = state.actuators + (demand - state.actuators) * (1.0 - np.exp(-dt / TAU_ACTUATOR))
    step = np.clip(lagged[0] - state.actuators[0], -LM_RATE * dt, LM_RATE * dt)
    lagged[0] = state.actuators[0] + step
    state.actuators = lagged
    return lagged
