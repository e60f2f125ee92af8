"""Sensor models of the bench: white and coloured noise, the T25 thermocouple's lag, the measuring range
and the ADC's quantisation, all set by `rig.transducers`."""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from aerofdi.channels import INPUTS, SENSORS
from aerofdi.rig.params import TransducerParams


def lag_factors(transducers: TransducerParams, dt: float) -> np.ndarray:
    """Per-sensor discrete lag coefficient: 1 means no lag."""
    lags = transducers.lag_s
    return np.array([1.0 - np.exp(-dt / lags[s]) if lags.get(s, 0.0) > 0 else 1.0 for s in SENSORS])


def lagged_reading(previous: np.ndarray, true_value: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """The sensing element's noise-free reading after one sample (6, R)."""
    return previous + factors[:, None] * (true_value - previous)


def gauss_markov(rng: np.random.Generator, n_samples: int, width: int, dt: float, tau_s: float) -> np.ndarray:
    """Unit-variance first-order (Gauss-Markov) noise, (n_samples, width), started in its stationary state."""
    pole = np.exp(-dt / tau_s)
    innovations = rng.standard_normal((n_samples, width))
    innovations[0] /= np.sqrt(1.0 - pole**2)  # the first sample carries the stationary spread
    return lfilter([np.sqrt(1.0 - pole**2)], [1.0, -pole], innovations, axis=0)


def relative_noise(transducers: TransducerParams, n_samples: int, dt: float, rng: np.random.Generator):
    """One recording's noise, relative to the reading: sensors (T, 6), white plus a first-order
    low-frequency component started in its stationary state, and the actuator transducers' (T, 4)."""
    white = np.array([transducers.white[s] for s in SENSORS])
    coloured = np.array([transducers.coloured[s] for s in SENSORS])
    low = gauss_markov(rng, n_samples, len(SENSORS), dt, transducers.coloured_tau_s)
    sensors = white * rng.standard_normal((n_samples, len(SENSORS))) + coloured * low
    inputs = transducers.inputs_white * rng.standard_normal((n_samples, len(INPUTS)))
    return sensors, inputs


def digitise(reading: np.ndarray, lo: np.ndarray, hi: np.ndarray, bits: int) -> np.ndarray:
    """The acquired value (6, R): clipped to the measuring range and rounded to the ADC's step."""
    lo, hi = lo[:, None], hi[:, None]
    step = (hi - lo) / 2.0**bits
    return lo + np.round((np.clip(reading, lo, hi) - lo) / step) * step
