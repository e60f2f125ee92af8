"""Throttle lever (PLA) profiles of a rig run: holds, ramps and steps at random levels in a range."""

from __future__ import annotations

import numpy as np

from aerofdi.schema import Interval


def pla_profile(n_samples: int, dt: float, pla: Interval, rng: np.random.Generator) -> np.ndarray:
    """A random throttle history: each segment holds, ramps or steps to a new level inside `pla`."""
    profile = np.empty(n_samples)
    level = pla.draw(rng)
    k = 0
    while k < n_samples:
        kind = rng.choice(["hold", "ramp", "step", "transient"], p=[0.3, 0.35, 0.2, 0.15])
        length = int(rng.uniform(3.0, 20.0) / dt)
        seg = np.arange(min(length, n_samples - k))
        if kind == "hold":
            values = np.full(seg.size, level)
        elif kind == "ramp":
            target = pla.draw(rng)
            values = level + (target - level) * seg / max(length - 1, 1)
            level = values[-1] if seg.size else level
        elif kind == "step":
            level = pla.draw(rng)
            values = np.full(seg.size, level)
        else:  # a burst of quick random moves, as an operator jockeying the lever
            knots = np.clip(level + rng.normal(0, 0.25 * (pla.max - pla.min), 4), pla.min, pla.max)
            values = np.interp(seg, np.linspace(0, max(seg.size - 1, 1), knots.size), knots)
            level = values[-1] if seg.size else level
        profile[k : k + seg.size] = values
        k += seg.size
    return profile
