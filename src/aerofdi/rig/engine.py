"""A reduced-order nonlinear two-spool mixed-flow turbofan, written as a python-control `nlsys`.

States: the spool speeds N1, N2 (rpm) from power balances with inertia, and the pressures P31, P6 (kPa)
of the HPC-outlet plenum and the jet pipe, which fill and empty with short time constants.
Inputs: the actuator positions LM (fuel valve, mm), D8 (nozzle throat diameter, mm), A1 (fan IGV, deg),
A2 (HPC VSV, deg). Outputs: the true N1, N2, P31, P6, T25 (K) and PH (bypass duct pressure, kPa).

Steady-state behaviour follows the thermodynamics of a mixed-flow turbofan: more fuel raises both spools,
P6 and T25; opening the nozzle at fixed fuel lowers P6, lets the LP turbine expand further so N1 rises,
and T25 (a function of the fan pressure ratio) rises with it. Every function broadcasts over a trailing
batch axis, so one code path serves python-control (one engine) and the rig's batch simulator.

The maps are written in corrected quantities (speed N/sqrt(theta), fuel Wf/(delta sqrt(theta)), pressures
over delta, temperatures over theta, with theta = T2/288.15 and delta = P2/101.325), so a hot or a
low-pressure day moves the engine as thermodynamics says: at the same fuel a hotter day gives a lower
corrected speed. A production unit differs from the nominal engine by `Health` multipliers on its
component maps (efficiency and flow capacity of fan, HPC, HPT and LPT) and its dynamics; the defaults,
the nominal engine on the standard day, are what the physics model linearises.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from aerofdi.channels import INPUTS, SENSORS, STANDARD_DAY

if TYPE_CHECKING:
    import control

N1_DESIGN = 10500.0  # rpm at the design point (maximum dry thrust)
N2_DESIGN = 14000.0
D8_DESIGN = 440.0  # mm
LM_MAX = 20.0  # mm, fully open fuel valve
T2 = STANDARD_DAY["T2"]  # K, fan inlet on the ISA standard day (sea-level static)
P2 = STANDARD_DAY["P2"]  # kPa
P31_DESIGN_RATIO = 16.5  # overall pressure ratio at design
P6_DESIGN = 290.0  # kPa
TAU_P31 = 0.04  # s, HPC-outlet plenum filling
TAU_P6 = 0.08  # s, jet-pipe filling
INERTIA_LP = 3.0  # normalised: LP time constant ~ 1/n1 s
INERTIA_HP = 1.25  # normalised: HP time constant ~ 0.5/n2 s

STATES = ("N1", "N2", "P31", "P6")


@dataclass(frozen=True)
class Health:
    """Multipliers on the nominal engine (1: nominal); floats, or arrays over the batch of recordings."""

    fan_eff: float | np.ndarray = 1.0
    fan_flow: float | np.ndarray = 1.0
    hpc_eff: float | np.ndarray = 1.0
    hpc_flow: float | np.ndarray = 1.0
    hpt_eff: float | np.ndarray = 1.0
    hpt_flow: float | np.ndarray = 1.0
    lpt_eff: float | np.ndarray = 1.0
    lpt_flow: float | np.ndarray = 1.0
    inertia_lp: float | np.ndarray = 1.0
    inertia_hp: float | np.ndarray = 1.0
    tau_p31: float | np.ndarray = 1.0
    tau_p6: float | np.ndarray = 1.0


NOMINAL = Health()


def fuel_flow(lm):
    """Normalised fuel flow of the main valve (1 at design), slightly progressive in displacement."""
    return (np.clip(lm, 0.0, LM_MAX) / LM_MAX) ** 1.1


def fan_pressure_ratio(n1, a1, efficiency=1.0):
    """Fan pressure ratio: quadratic in corrected speed, reduced as the inlet guide vanes close (A1 < 0)
    and, at the same speed, by a less efficient fan."""
    return 1.0 + 2.0 * n1**2 * (1.0 + 0.004 * a1) * efficiency


def hpc_inlet_temperature(prf, t2=T2, efficiency=1.0):
    """T25 from the fan's compression at 85 % isentropic efficiency (times a unit's `efficiency`)."""
    return t2 * (1.0 + (prf ** (0.4 / 1.4) - 1.0) / (0.85 * efficiency))


def _gas_path(x, u, health: Health, t2, p2):
    """Corrected spool speeds and fuel, and the steady pressures the gas path is driving towards."""
    root_theta, delta = np.sqrt(t2 / T2), p2 / P2
    n1, n2 = x[0] / (N1_DESIGN * root_theta), x[1] / (N2_DESIGN * root_theta)
    wf = fuel_flow(u[0]) / (delta * root_theta)
    a8 = (u[1] / D8_DESIGN) ** 2
    a1, a2 = u[2], u[3]
    prf = fan_pressure_ratio(n1, a1, health.fan_eff)
    prc = 5.5 * np.maximum(n2, 0.05) ** 3.5 * (1.0 + 0.003 * a2) * health.hpc_flow * health.hpc_eff
    # Combustor back-pressure: a fuel step raises P31 before the spool accelerates; a turbine that
    # swallows less (lower HPT flow capacity) holds the pressure ahead of it higher.
    burn = (wf / np.maximum(n2, 0.05) ** 2.5) ** 0.1
    p31_ss = p2 * prf * prc * burn * (P31_DESIGN_RATIO / 16.5) / health.hpt_flow
    core = np.maximum(n1, 0.05) ** 1.2 * prf / 3.0 * health.fan_flow  # corrected core flow, 1 at design
    far = wf / core  # fuel-air ratio, 1 at design
    # Choked nozzle: the gauge pressure ahead of it scales with W sqrt(T) / A8.
    p6_ss = p2 + (P6_DESIGN - P2) * delta * core * np.sqrt(0.45 + 0.55 * far) / a8
    return n1, n2, wf, a8, a1, a2, prf, p31_ss, p6_ss


def derivatives(x, u, health: Health = NOMINAL, t2=T2, p2=P2):
    """dx/dt of the engine for states x = (N1, N2, P31, P6), inputs u = (LM, D8, A1, A2), a unit's
    health and the fan-inlet conditions T2 (K) and P2 (kPa)."""
    n1, n2, wf, a8, a1, a2, _, p31_ss, p6_ss = _gas_path(x, u, health, t2, p2)
    n1s, n2s = np.maximum(n1, 0.05), np.maximum(n2, 0.05)
    # Corrected powers of the turbines and compressors: a turbine gives less, and a compressor takes
    # more, the less efficient it is; a compressor that passes more flow takes more.
    p_hpt = wf * np.sqrt(n2s) * a8**0.05 * health.hpt_eff
    p_hpc = n2s**3 * (1.0 + 0.004 * a2) * health.hpc_flow / health.hpc_eff
    p_lpt = wf**0.6 * n2s**1.5 * a8**0.35 * health.lpt_eff * health.lpt_flow**0.3
    p_fan = n1s**3 * (1.0 + 0.006 * a1) * health.fan_flow / health.fan_eff
    # I N dN/dt = power: physical power is delta sqrt(theta) times corrected, N is sqrt(theta) times.
    delta = p2 / P2
    dn1 = (p_lpt - p_fan) * delta / (INERTIA_LP * health.inertia_lp * n1s)
    dn2 = (p_hpt - p_hpc) * delta / (INERTIA_HP * health.inertia_hp * n2s)
    return np.stack(
        [
            dn1 * N1_DESIGN,
            dn2 * N2_DESIGN,
            (p31_ss - x[2]) / (TAU_P31 * health.tau_p31),
            (p6_ss - x[3]) / (TAU_P6 * health.tau_p6),
        ]
    )


def outputs(x, u, health: Health = NOMINAL, t2=T2, p2=P2):
    """True sensor quantities (N1, N2, P31, P6, T25, PH) for states x, inputs u, health and ambient."""
    _n1, _, _, _, _a1, _, prf, _, _ = _gas_path(x, u, health, t2, p2)
    t25 = hpc_inlet_temperature(prf, t2, health.fan_eff)
    p_bypass = 0.95 * p2 * prf  # fan outlet less duct loss
    ph = 0.6 * p_bypass + 0.4 * x[3]  # the mixer balances bypass and core pressures
    return np.stack([x[0], x[1], x[2], x[3], t25, ph])


def rk4_step(x, u, h, health: Health = NOMINAL, t2=T2, p2=P2):
    """One classical Runge-Kutta step with the inputs and ambient held (zero-order hold)."""
    k1 = derivatives(x, u, health, t2, p2)
    k2 = derivatives(x + 0.5 * h * k1, u, health, t2, p2)
    k3 = derivatives(x + 0.5 * h * k2, u, health, t2, p2)
    k4 = derivatives(x + h * k3, u, health, t2, p2)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def engine_system(health: Health = NOMINAL, t2: float = T2, p2: float = P2) -> control.NonlinearIOSystem:
    """The engine as a python-control `nlsys`, for `find_operating_point` and `linearize`; the defaults,
    the nominal engine on the standard day, are the physics model's plant. python-control is imported
    here: simulating the rig does not need it (2 s of each simulating process's start)."""
    import control

    return control.nlsys(
        lambda t, x, u, params: derivatives(np.asarray(x), np.asarray(u), health, t2, p2),
        lambda t, x, u, params: outputs(np.asarray(x), np.asarray(u), health, t2, p2),
        inputs=list(INPUTS),
        outputs=list(SENSORS),
        states=list(STATES),
        name="two_spool_turbofan",
    )
