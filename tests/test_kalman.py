"""The Kalman filter bank: normalised model, noise estimate, innovations, thresholds, isolation and metrics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from aerofdi.channels import INPUTS, NORMAL, SENSORS, fault_column
from aerofdi.classifier.kalman import (
    FittedBank,
    NormalisedModel,
    bank_statistics,
    build_bank,
    calibrate,
    fit_bank,
    normalised_model,
    pre_fault_windows,
    run_bank,
    score_windows,
    window_means,
)
from aerofdi.classifier.params import KalmanParams
from aerofdi.classifier.windows import residual_column
from aerofdi.data.normalise import Scaler
from aerofdi.physics.linear_model import LinearEngineModel, OperatingPoint, solve_steady
from aerofdi.physics.simulation import simulate

DT = 0.025
Q = 1e-3
NOISE_STD = np.array([0.03, 0.03, 0.01, 0.02, 0.06, 0.03])  # like the rig's, in normalised units
UNIT = Scaler(mean={c: 0.0 for c in (*INPUTS, *SENSORS)}, std={c: 1.0 for c in (*INPUTS, *SENSORS)})


def engine_like(shift: float = 0.0) -> OperatingPoint:
    """Two spools and two volumes, every sensor but T25 and PH a state: the shape of the rig's model."""
    return OperatingPoint(
        u0=np.array([1.0, 0.5, -0.3, 0.2]) + shift,
        y0=np.linspace(-0.5, 0.5, 6),
        x0=np.zeros(4) + shift,
        A=np.array([[-0.8, 0.3, 0, 0], [0, -1.6, 0, 0], [2.6, 5.3, -25, 0], [0.3, 0, 0, -12.5]]),
        B=np.array([[0.8, 0.1, -0.2, 0], [1.0, 0.05, 0, -0.3], [4.0, 0, 1.2, 1.5], [3.0, -1.0, 0.3, 0]]),
        C=np.vstack([np.eye(4), [0.9, 0, 0, 0], [0.5, 0, 0, 0.5]]),
        D=np.zeros((6, 4)) + np.eye(6, 4)[::-1] * 0.1,
    )


MODEL = LinearEngineModel((engine_like(),), dt=0.0)


def smooth_inputs(rng: np.random.Generator, n: int) -> np.ndarray:
    """Slowly wandering inputs: a low-passed random walk about 0."""
    steps = rng.normal(0, 0.02, (n, len(INPUTS)))
    walk = np.cumsum(steps, axis=0)
    return walk - np.linspace(0, 1, n)[:, None] * walk[-1]


def simulate_noisy(m: NormalisedModel, v: np.ndarray, rng: np.random.Generator, q: float = Q) -> np.ndarray:
    """Readings of the model itself with process noise q I (its scaled states) and sensor noise NOISE_STD."""
    dv = v - m.v0
    x = solve_steady(np.eye(4) - m.A, m.B @ dv[0])
    z = np.empty((len(v), len(SENSORS)))
    for k in range(len(v)):
        z[k] = m.C @ x + m.D @ dv[k] + m.z0
        x = m.A @ x + m.B @ dv[k] + np.sqrt(q) * rng.standard_normal(4)
    return z + NOISE_STD * rng.standard_normal(z.shape)


def recording(v: np.ndarray, z: np.ndarray, name: str, faults: dict[str, tuple[int, int, str]] | None = None):
    """A normalised frame of one recording; the residual columns hold the readings (finite, for the windows)."""
    frame = pd.DataFrame(
        {"recording": name, "time": np.arange(len(v)) * DT} | dict(zip(INPUTS, v.T)) | dict(zip(SENSORS, z.T))
    )
    for s in SENSORS:
        labels = np.full(len(v), NORMAL, dtype=object)
        if s in (faults or {}):
            a, b, kind = faults[s]
            labels[a:b] = kind
        frame[fault_column(s)] = labels
        frame[residual_column(s)] = frame[s]
    return frame


@pytest.fixture(scope="module")
def healthy() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    v = smooth_inputs(rng, 20_000)
    return v, simulate_noisy(normalised_model(MODEL, UNIT), v, rng)


def test_normalised_model_reproduces_the_physical_model_in_z_scores():
    scaler = Scaler(
        mean=dict(zip((*INPUTS, *SENSORS), np.linspace(-2, 3, 10))),
        std=dict(zip((*INPUTS, *SENSORS), np.linspace(0.5, 4, 10))),
    )
    u = 1.0 + smooth_inputs(np.random.default_rng(0), 400)
    y = simulate(MODEL, u, DT)
    m = normalised_model(MODEL, scaler)
    v = (u - [scaler.mean[c] for c in INPUTS]) / [scaler.std[c] for c in INPUTS]
    dv = v - m.v0
    x = solve_steady(np.eye(4) - m.A, m.B @ dv[0])
    z = np.empty_like(y)
    for k in range(len(v)):
        z[k] = m.C @ x + m.D @ dv[k] + m.z0
        x = m.A @ x + m.B @ dv[k]
    expected = (y - [scaler.mean[s] for s in SENSORS]) / [scaler.std[s] for s in SENSORS]
    np.testing.assert_allclose(z, expected, atol=1e-9)


def test_scheduled_model_uses_its_middle_operating_point():
    points = tuple(engine_like(shift) for shift in (0.0, 1.0, 2.0))
    scheduled = LinearEngineModel(points, dt=0.0, states=("a", "b", "c", "d"), schedule="LM")
    middle = normalised_model(LinearEngineModel((points[1],), dt=0.0), UNIT)
    for key, value in dataclasses.asdict(normalised_model(scheduled, UNIT)).items():
        np.testing.assert_array_equal(value, getattr(middle, key))


def test_healthy_innovations_are_standard_normal(healthy):
    v, z = healthy
    bank = build_bank(normalised_model(MODEL, UNIT), NOISE_STD**2, Q)
    stats = run_bank(bank, v[None], z[None])[0, 200:]
    # Squared normalised innovations (left out) and NIS per degree of freedom: mean 1 when consistent.
    assert np.all((stats.mean(axis=0) > 0.7) & (stats.mean(axis=0) < 1.4)), stats.mean(axis=0)


def test_noise_estimate_recovers_the_sensor_noise_under_slow_model_error():
    rng = np.random.default_rng(4)
    v = smooth_inputs(rng, 20_000)
    z = simulate_noisy(normalised_model(MODEL, UNIT), v, rng, q=1e-5)
    fitted = fit_bank(recording(v, z, "sim-1"), MODEL, UNIT, 200, 100, KalmanParams(q_scale=Q))
    np.testing.assert_allclose(np.sqrt(fitted.bank.r), NOISE_STD, rtol=0.15)


@pytest.mark.parametrize("sensor", SENSORS)
def test_bias_on_one_sensor_passes_its_threshold_and_isolates_it(healthy, sensor):
    v, z = healthy
    half, j = len(v) // 2, SENSORS.index(sensor)
    bank = build_bank(normalised_model(MODEL, UNIT), NOISE_STD**2, Q)
    frame = recording(v, z, "sim-1", {sensor: (half, len(v), "bias")})
    frame[sensor] += np.where(np.arange(len(v)) >= half, 6 * bank.left_out_std[j], 0.0)
    stats = bank_statistics(bank, frame)
    fitted = FittedBank(bank, calibrate(stats, frame, 200, 100, 0.995))
    table = pd.DataFrame({"recording": "sim-1", "start": np.arange(half + 200, len(v) - 200, 500)})
    flagged, score, isolated = score_windows(fitted, stats, frame, table, sensor, 200)
    assert flagged.all() and (isolated == sensor).all(), (score, isolated)
    for other in set(SENSORS) - {sensor}:  # the fault is not blamed on a healthy sensor
        assert not score_windows(fitted, stats, frame, table, other, 200)[0].any()


def test_thresholds_ignore_windows_after_a_fault_even_when_labelled_normal():
    rng = np.random.default_rng(1)
    n, window = 2000, 100
    frame = pd.concat(
        [
            recording(np.zeros((n, 4)), np.zeros((n, 6)), "after-fault", {"N2": (600, 700, "short_circuit")}),
            recording(np.zeros((n, 4)), np.zeros((n, 6)), "healthy"),
        ],
        ignore_index=True,
    )
    stats = rng.chisquare(1, (2 * n, 13))
    wound_up = stats.copy()
    wound_up[700:n] += 100.0  # the engine left the envelope after the fault: normal labels, huge statistics
    table = pre_fault_windows(frame, window, 50)
    assert (table.loc[table["recording"] == "after-fault", "start"] + window <= 600).all()
    np.testing.assert_array_equal(
        calibrate(stats, frame, window, 50, 0.995), calibrate(wound_up, frame, window, 50, 0.995)
    )
    assert calibrate(wound_up, frame, window, 50, 0.995).max() < 10


def test_window_means_average_each_windows_rows_of_its_recording():
    frame = pd.concat(
        [recording(np.zeros((50, 4)), np.zeros((50, 6)), name) for name in ("a", "b")], ignore_index=True
    )
    stats = np.arange(100.0)[:, None] * [1.0, -1.0]
    table = pd.DataFrame({"recording": ["a", "b", "b"], "start": [0, 0, 40]})
    np.testing.assert_allclose(
        window_means(stats, frame, table, 10), [[4.5, -4.5], [54.5, -54.5], [94.5, -94.5]]
    )
