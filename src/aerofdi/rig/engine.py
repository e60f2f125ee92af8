"""A reduced-order nonlinear two-spool mixed-flow turbofan, written as a python-control `nlsys`.

States: the spool speeds N1, N2 (rpm) from power balances with inertia, and the pressures P31, P6 (kPa)
of the HPC-outlet plenum and the jet pipe, which fill and empty with short time constants.
Inputs: the actuator positions LM (fuel valve, mm), D8 (nozzle throat diameter, mm), A1 (fan IGV, deg),
A2 (HPC VSV, deg). Outputs: the true N1, N2, P31, P6, T25 (K) and PH (bypass duct pressure, kPa).

Steady-state behaviour follows the thermodynamics of a mixed-flow turbofan: more fuel raises both spools,
P6 and T25; opening the nozzle at fixed fuel lowers P6, lets the LP turbine expand further so N1 rises,
and T25 (a function of the fan pressure ratio) rises with it. Every function broadcasts over a trailing
batch axis, so one code path serves python-control (one engine) and the rig's batch simulator.
"""

from __future__ import annotations

import control
import numpy as np

N1_DESIGN = 10500.0  # rpm at the design point (maximum dry thrust)
N2_DESIGN = 14000.0
D8_DESIGN = 440.0  # mm
LM_MAX = 20.0  # mm, fully open fuel valve
T2 = 288.15  # K, bench inlet (sea-level static)
P2 = 101.325  # kPa
P31_DESIGN_RATIO = 16.5  # overall pressure ratio at design
P6_DESIGN = 290.0  # kPa
TAU_P31 = 0.04  # s, HPC-outlet plenum filling
TAU_P6 = 0.08  # s, jet-pipe filling
INERTIA_LP = 3.0  # normalised: LP time constant ~ 1/n1 s
INERTIA_HP = 1.25  # normalised: HP time constant ~ 0.5/n2 s

STATES = ("N1", "N2", "P31", "P6")


def fuel_flow(lm):
    """Normalised fuel flow of the main valve (1 at design), slightly progressive in displacement."""
    return (np.clip(lm, 0.0, LM_MAX) / LM_MAX) ** 1.1


def fan_pressure_ratio(n1, a1):
    """Fan pressure ratio: quadratic in speed, reduced as the inlet guide vanes close (A1 < 0)."""
    return 1.0 + 2.0 * n1**2 * (1.0 + 0.004 * a1)


def hpc_inlet_temperature(prf):
    """T25 from the fan's isentropic compression at 85 % efficiency."""
    return T2 * (1.0 + (prf ** (0.4 / 1.4) - 1.0) / 0.85)


def _gas_path(x, u):
    """Normalised spool speeds and the steady pressures the gas path is driving towards."""
    n1, n2 = x[0] / N1_DESIGN, x[1] / N2_DESIGN
    wf = fuel_flow(u[0])
    a8 = (u[1] / D8_DESIGN) ** 2
    a1, a2 = u[2], u[3]
    prf = fan_pressure_ratio(n1, a1)
    prc = 5.5 * np.maximum(n2, 0.05) ** 3.5 * (1.0 + 0.003 * a2)
    # Combustor back-pressure: a fuel step raises P31 before the spool accelerates.
    burn = (wf / np.maximum(n2, 0.05) ** 2.5) ** 0.1
    p31_ss = P2 * prf * prc * burn * (P31_DESIGN_RATIO / 16.5)
    core = np.maximum(n1, 0.05) ** 1.2 * prf / 3.0  # core mass flow, 1 at design
    far = wf / core  # fuel-air ratio, 1 at design
    # Choked nozzle: the gauge pressure ahead of it scales with W sqrt(T) / A8.
    p6_ss = P2 + (P6_DESIGN - P2) * core * np.sqrt(0.45 + 0.55 * far) / a8
    return n1, n2, wf, a8, a1, a2, prf, p31_ss, p6_ss


def derivatives(x, u):
    """dx/dt of the engine for states x = (N1, N2, P31, P6) and inputs u = (LM, D8, A1, A2)."""
    n1, n2, wf, a8, a1, a2, _, p31_ss, p6_ss = _gas_path(x, u)
    n1s, n2s = np.maximum(n1, 0.05), np.maximum(n2, 0.05)
    p_hpt = wf * np.sqrt(n2s) * a8**0.05
    p_hpc = n2s**3 * (1.0 + 0.004 * a2)
    p_lpt = wf**0.6 * n2s**1.5 * a8**0.35
    p_fan = n1s**3 * (1.0 + 0.006 * a1)
    dn1 = (p_lpt - p_fan) / (INERTIA_LP * n1s)
    dn2 = (p_hpt - p_hpc) / (INERTIA_HP * n2s)
    return np.stack([dn1 * N1_DESIGN, dn2 * N2_DESIGN, (p31_ss - x[2]) / TAU_P31, (p6_ss - x[3]) / TAU_P6])


def outputs(x, u):
    """True sensor quantities (N1, N2, P31, P6, T25, PH) for states x and inputs u."""
    _n1, _, _, _, _a1, _, prf, _, _ = _gas_path(x, u)
    t25 = hpc_inlet_temperature(prf)
    p_bypass = 0.95 * P2 * prf  # fan outlet less duct loss
    ph = 0.6 * p_bypass + 0.4 * x[3]  # the mixer balances bypass and core pressures
    return np.stack([x[0], x[1], x[2], x[3], t25, ph])


def rk4_step(x, u, h):
    """One classical Runge-Kutta step with the inputs held (zero-order hold)."""
    k1 = derivatives(x, u)
    k2 = derivatives(x + 0.5 * h * k1, u)
    k3 = derivatives(x + 0.5 * h * k2, u)
    k4 = derivatives(x + h * k3, u)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def engine_system() -> control.NonlinearIOSystem:
    """The engine as a python-control `nlsys`, for `find_operating_point` and `linearize`."""
    from aerofdi.channels import INPUTS, SENSORS

    return control.nlsys(
        lambda t, x, u, params: derivatives(np.asarray(x), np.asarray(u)),
        lambda t, x, u, params: outputs(np.asarray(x), np.asarray(u)),
        inputs=list(INPUTS),
        outputs=list(SENSORS),
        states=list(STATES),
        name="two_spool_turbofan",
    )
