"""Sensor models of the bench: noise, the T25 thermocouple's lag, and each transducer's measuring range."""

from __future__ import annotations

import numpy as np

from aerofdi.channels import INPUTS, SENSORS

# Noise standard deviation relative to the reading: N1 as in the paper (0.25 %), the others typical of
# rig-grade transducers.
NOISE_STD: dict[str, float] = {
    "N1": 0.0025,
    "N2": 0.0025,
    "P31": 0.003,
    "P6": 0.003,
    "T25": 0.002,
    "PH": 0.003,
}
# Actuator position transducers (LVDTs and angle sensors) are quieter.
INPUT_NOISE_STD = 0.0005
# First-order lags of the sensing elements (s): only the sheathed T25 thermocouple is slow enough to matter.
LAG_S: dict[str, float] = {"T25": 0.6}

NOISE = np.array([NOISE_STD[s] for s in SENSORS])


def lag_factors(dt: float) -> np.ndarray:
    """Per-sensor discrete lag coefficient: 1 means no lag."""
    return np.array([1.0 - np.exp(-dt / LAG_S[s]) if s in LAG_S else 1.0 for s in SENSORS])


def lagged_reading(previous: np.ndarray, true_value: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """The sensing element's noise-free reading after one sample (6, R)."""
    return previous + factors[:, None] * (true_value - previous)


def noisy(clean: np.ndarray, rng: np.random.Generator, relative_std: np.ndarray) -> np.ndarray:
    """Add white measurement noise proportional to the reading; the last axis is time or the batch."""
    shape = (clean.shape[0],) + (1,) * (clean.ndim - 1)
    return clean * (1.0 + relative_std.reshape(shape) * rng.standard_normal(clean.shape))


def input_noise(n_inputs: int = len(INPUTS)) -> np.ndarray:
    return np.full(n_inputs, INPUT_NOISE_STD)
