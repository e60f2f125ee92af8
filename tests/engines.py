"""Another engine, as a user brings one: the virtual rig's recordings and linear model seen through other
measuring ranges (more speed, PH and A2 higher), so that the virtual rig's limits reject its files."""

from __future__ import annotations

from dataclasses import replace

import pandas as pd

from aerofdi.channels import INPUTS, SENSORS, true_column
from aerofdi.physics.linear_model import LinearEngineModel

SCALE = 1.4  # every sensor reads 1.4 x the virtual rig's
PH_OFFSET = 350.0  # kPa: about 650 to 760, over the virtual rig's plausible 580
A2_OFFSET = 40.0  # deg: up to about 39, over its plausible 20


def another_engine(frame: pd.DataFrame) -> pd.DataFrame:
    """A recording of the virtual rig as the other engine's DAQ reads it (its truth columns alike)."""
    out = frame.copy()
    for s in SENSORS:
        for column in (s, true_column(s)):
            if column in out.columns:
                out[column] = out[column] * SCALE + (PH_OFFSET if s == "PH" else 0.0)
    out["A2"] += A2_OFFSET
    return out


def another_engine_model(model: LinearEngineModel) -> LinearEngineModel:
    """The linear model of the virtual rig's engine in the other engine's ranges: the same dynamics."""
    ph, a2 = SENSORS.index("PH"), INPUTS.index("A2")
    points = []
    for p in model.points:
        y0, u0 = p.y0 * SCALE, p.u0.copy()
        y0[ph] += PH_OFFSET
        u0[a2] += A2_OFFSET
        points.append(replace(p, y0=y0, u0=u0, C=p.C * SCALE, D=p.D * SCALE))
    return replace(model, points=tuple(points))
