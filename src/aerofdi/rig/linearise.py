"""The virtual rig's own linear model: the engine linearised at closed-loop operating points."""

from __future__ import annotations

import control
import numpy as np

from aerofdi.rig import controller, engine

SETTLE_S = 60.0


def operating_point(pla: float, dt: float = 0.025) -> tuple[np.ndarray, np.ndarray]:
    """Engine state and actuator positions (x0, u0) where the noise-free closed loop settles at `pla`."""
    from aerofdi.rig.simulate import _settled_start

    x, ctl = _settled_start(np.array([pla]), dt)
    for _ in range(int(SETTLE_S / dt)):
        y = engine.outputs(x, ctl.actuators)
        u = controller.control_step(ctl, np.array([pla]), y[0], y[1], dt)
        x = engine.rk4_step(x, u, dt)
    u0 = ctl.actuators[:, 0]
    result = control.find_operating_point(engine.engine_system(), x[:, 0], u0)
    return np.asarray(result.states, dtype=float), u0


def jacobians(x0: np.ndarray, u0: np.ndarray, rel_step: float = 1e-5):
    """A, B, C, D by central differences with steps scaled to each variable (rpm and kPa differ by 10^4)."""

    def partials(f, z0, other, wrt_state):
        cols = []
        for i in range(z0.size):
            h = rel_step * max(abs(z0[i]), 1.0)
            zp, zm = z0.copy(), z0.copy()
            zp[i] += h
            zm[i] -= h
            fp = f(zp, other) if wrt_state else f(other, zp)
            fm = f(zm, other) if wrt_state else f(other, zm)
            cols.append((fp - fm) / (2 * h))
        return np.stack(cols, axis=1)

    a = partials(engine.derivatives, x0, u0, True)
    b = partials(engine.derivatives, u0, x0, False)
    c = partials(engine.outputs, x0, u0, True)
    d = partials(engine.outputs, u0, x0, False)
    return a, b, c, d
