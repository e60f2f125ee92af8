"""The virtual rig's linear model, in the same form as a user's YAML model."""

from __future__ import annotations

import numpy as np

from aerofdi.physics.linear_model import LinearEngineModel, OperatingPoint
from aerofdi.rig import engine
from aerofdi.rig.linearise import jacobians, operating_point

STATE_NAMES = ("n1_spool", "n2_spool", "p31_plenum", "p6_jetpipe")
SCHEDULE = "LM"  # multi-point models are blended by the fuel valve position: an input, never a sensor


def linearise_rig(pla: float) -> OperatingPoint:
    """The engine linearised (continuous time) where the closed loop settles at `pla`."""
    x0, u0 = operating_point(pla)
    a, b, c, d = jacobians(x0, u0)
    y0 = engine.outputs(x0, u0)
    return OperatingPoint(u0=u0, y0=np.asarray(y0), x0=x0, A=a, B=b, C=c, D=d)


def virtual_linear_model(operating_pla: list[float]) -> LinearEngineModel:
    """One linearisation per PLA; several are blended piecewise-linearly by LM."""
    points = sorted((linearise_rig(p) for p in operating_pla), key=lambda p: p.u0[0])
    return LinearEngineModel(
        points=tuple(points),
        dt=0.0,
        states=STATE_NAMES,
        schedule=SCHEDULE if len(points) > 1 else None,
    )
