"""The stuck fault: a reading frozen at its onset value, injected, validated and told from a healthy one."""

from __future__ import annotations

import numpy as np
import pandas as pd
import torch
from typer.testing import CliRunner

from aerofdi.channels import NORMAL, SENSORS, fault_column, true_column
from aerofdi.classifier.augment import augment_signs
from aerofdi.classifier.features import FEATURES, features_of, healthy_scales, window_features
from aerofdi.classifier.injection import inject_faults
from aerofdi.classifier.windows import CLASS_INDEX
from aerofdi.cli import app
from aerofdi.data.recordings import write_recording
from aerofdi.rig.faults import FaultEvent, draw_fault, fault_overlay, hold_reading, hold_series, inject
from conftest import ROOT

DT = 0.025
NOMINAL = {"N1": 8000.0, "N2": 12500.0, "P31": 1400.0, "P6": 210.0, "T25": 370.0, "PH": 200.0}
INPUTS = {"LM": 10.0, "D8": 440.0, "A1": -10.0, "A2": -15.0}


def noisy_readings(n: int = 4000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Time and (n, 6) readings: each sensor at its nominal value with 0.1 % white noise."""
    rng = np.random.default_rng(seed)
    level = np.array([NOMINAL[s] for s in SENSORS])
    return np.arange(n) * DT, level * (1 + 0.001 * rng.standard_normal((n, len(SENSORS))))


# --- the injector --------------------------------------------------------------------------------


def test_open_loop_stuck_freezes_the_reading_at_its_onset_value_without_noise(params):
    time, clean = noisy_readings()
    event = FaultEvent("P6", "stuck", onset_s=20.0, duration_s=40.0)
    faulty, labels = inject(clean, time, [event], params.contract, params.faults.spike_rate)
    j = SENSORS.index("P6")
    inside = labels[:, j] == "stuck"
    first = int(np.argmax(inside))
    assert first == 800 and inside.sum() == 1600 and np.all(inside[first : first + 1600])
    assert np.all(faulty[inside, j] == clean[first, j]) and np.ptp(faulty[inside, j]) == 0.0  # no noise
    assert clean[inside, j].std() > 0  # the noise it removed
    assert np.array_equal(faulty[~inside, j], clean[~inside, j])
    assert np.array_equal(np.delete(faulty, j, axis=1), np.delete(clean, j, axis=1))
    assert np.all(labels[~inside, j] == NORMAL) and np.all(np.delete(labels, j, axis=1) == NORMAL)


def test_a_stuck_overlay_holds_and_neither_pins_nor_deviates(params):
    time, _ = noisy_readings(400)
    overlay = fault_overlay([FaultEvent("N2", "stuck", 2.0, 3.0)], time, params.contract, 0.03)
    j = SENSORS.index("N2")
    assert np.array_equal(overlay.held[:, j], overlay.labels[:, j] == "stuck") and overlay.held.sum() == 120
    assert np.all(np.isnan(overlay.pinned)) and np.all(overlay.relative == 0)


def test_a_stuck_fault_is_drawn_without_amplitude(params):
    event = draw_fault("T25", "stuck", 10.0, 30.0, -1, params.faults, np.random.default_rng(0))
    assert event.amplitude == 0.0 and event.frequency_hz == 0.0


def test_hold_reading_captures_at_the_start_holds_while_held_and_releases_after():
    rng = np.random.default_rng(1)
    n, batch = 12, (len(SENSORS), 3)  # the closed loop's (sensors, recordings) at one sample
    readings = rng.standard_normal((n, *batch))
    held = np.zeros((n, *batch), bool)
    held[3:7, 0, 0] = True  # held from sample 3 to 6
    held[0:4, 2, 1] = True  # held from the first sample
    held[2:5, 5, 2] = held[8:10, 5, 2] = True  # two holds: each captures its own onset
    measured = np.empty_like(readings)
    frozen, before = np.full(batch, np.nan), np.zeros(batch, bool)
    for k in range(n):
        measured[k], frozen = hold_reading(readings[k], held[k], before, frozen)
        before = held[k]
    assert np.all(measured[3:7, 0, 0] == readings[3, 0, 0])
    assert np.all(measured[0:4, 2, 1] == readings[0, 2, 1])
    assert np.all(measured[2:5, 5, 2] == readings[2, 5, 2]) and np.all(
        measured[8:10, 5, 2] == readings[8, 5, 2]
    )
    assert np.array_equal(measured[~held], readings[~held])  # released, and never held elsewhere
    assert measured[7, 0, 0] == readings[7, 0, 0] != readings[3, 0, 0]
    assert np.array_equal(hold_series(readings, held), measured)  # open loop and closed loop agree


def test_injected_stuck_faults_freeze_the_recording_and_keep_the_truth(params):
    time, readings = noisy_readings(2400)
    frame = pd.DataFrame(readings, columns=list(SENSORS)).assign(recording="rig-0000", time=time)
    out, events = inject_faults(
        frame, SENSORS, params.faults, params.contract, np.random.default_rng(2), kinds=["stuck"]
    )
    for e in events.itertuples():
        inside = (out["time"] >= e.onset_s) & (out["time"] < e.onset_s + e.duration_s)
        assert (out.loc[inside, fault_column(e.sensor)] == "stuck").all()
        assert out.loc[inside, e.sensor].nunique() == 1
        assert out.loc[inside, e.sensor].iloc[0] == out.loc[inside, true_column(e.sensor)].iloc[0]


def test_stuck_windows_are_not_mirrored():
    X = np.ones((2, 1, 4))
    y = np.array([CLASS_INDEX["stuck"], CLASS_INDEX["bias"]])
    _, ya = augment_signs(X, y)
    assert list(ya) == [CLASS_INDEX["stuck"], CLASS_INDEX["bias"], CLASS_INDEX["bias"]]


# --- the contract --------------------------------------------------------------------------------


def test_validate_accepts_a_rig_file_with_stuck_labels(params, tmp_path):
    time, readings = noisy_readings(800)
    frozen, labels = inject(readings, time, [FaultEvent("T25", "stuck", 5.0, 10.0)], params.contract, 0.03)
    frame = pd.DataFrame(frozen, columns=list(SENSORS)).assign(time=time, PLA=52.5, **INPUTS)
    frame[[fault_column(s) for s in SENSORS]] = labels.astype(str)
    assert (frame[fault_column("T25")] == "stuck").sum() == 400
    write_recording(frame, tmp_path / "rig-0001.csv")
    result = CliRunner().invoke(app, ["validate", str(tmp_path), "--params", str(ROOT / "params.yaml")])
    assert result.exit_code == 0, result.output
    assert "0 of 1 files failed the rig-data contract" in result.output


# --- the window features -------------------------------------------------------------------------

L = 500


def residual_windows(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Healthy and stuck residual windows (n, L) alike in level and spread: only the noise tells them apart.

    Healthy: sensor noise (0.05) on a slow predictor error. Stuck: a frozen reading minus a prediction
    that moves smoothly (a drifting operating point) and steps once (a throttle step).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(L) / 40.0
    healthy, stuck = [], []
    for _ in range(n):
        slow = 0.1 * np.sin(2 * np.pi * rng.uniform(0.02, 0.1) * t + rng.uniform(0, 2 * np.pi))
        healthy.append(slow + 0.05 * rng.standard_normal(L))
        level, ramp, step = rng.uniform(-0.15, 0.15), rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1)
        stuck.append(level + slow + ramp * t / t[-1] + step * (t > rng.uniform(2, 10)))
    return np.asarray(healthy), np.asarray(stuck)


def test_a_stuck_window_is_told_from_a_healthy_one_by_its_missing_noise():
    healthy, stuck = residual_windows(50, seed=0)
    spread, noise = healthy_scales(healthy)
    fh, fs = window_features(healthy, spread, noise), window_features(stuck, spread, noise)
    rough = FEATURES.index("roughness")
    assert fh[:, rough].min() > 0.7 and fs[:, rough].max() < 0.05
    level = FEATURES.index("mean"), FEATURES.index("std")  # what a detector of deviations sees: alike
    for i in level:
        assert fs[:, i].min() < np.median(fh[:, i]) < fs[:, i].max()


def test_the_cnn_head_computes_the_same_roughness_in_float32():
    healthy, stuck = residual_windows(5, seed=1)
    X = np.concatenate([healthy, stuck])
    spread, noise = healthy_scales(healthy)
    head = features_of(torch.as_tensor(X, dtype=torch.float32), spread, noise)
    np.testing.assert_allclose(head.numpy(), window_features(X, spread, noise), rtol=1e-3, atol=1e-4)
