"""Calibrated confidence: the isotonic maps fitted on validation alarms, on a toy problem with a known answer."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from aerofdi.benchmark.scoring import calibration_error
from aerofdi.channels import SENSORS, UNKNOWN
from aerofdi.diagnoser.calibration import MIN_CONFIDENCE_ALARMS, fit_confidence, isotonic_map
from aerofdi.diagnoser.monitor import ConfidenceMap, Monitor, SensorCalibration, with_confidence


def overconfident(rng: np.random.Generator, n: int, kind: str = "bias") -> tuple[pd.DataFrame, np.ndarray]:
    """Alarms whose raw confidence c is right with probability c**3: confident, and wrong far too often."""
    raw = rng.uniform(0.5, 1.0, n)
    return pd.DataFrame({"kind": kind, "confidence": raw}), rng.random(n) < raw**3


def test_the_isotonic_map_makes_an_overconfident_classifier_calibrated_on_new_alarms():
    rng = np.random.default_rng(0)
    fitted, right = overconfident(rng, 4000)
    mapping = isotonic_map(fitted["confidence"], right)
    assert np.all(np.diff(mapping.raw) > 0) and np.all(np.diff(mapping.probability) >= 0)
    assert len(mapping.raw) < 200  # flat steps keep only their ends
    fresh, outcome = overconfident(rng, 4000)
    before = calibration_error(fresh["confidence"], outcome)["ece"]
    after = calibration_error(mapping(fresh["confidence"]), outcome)["ece"]
    assert before > 0.15 and after < 0.03
    assert mapping(np.array([0.9]))[0] == pytest.approx(0.9**3, abs=0.06)


def test_a_map_of_alarms_that_were_all_right_states_the_rule_of_succession_not_certainty():
    mapping = isotonic_map(np.array([0.6, 0.8, 1.0, 1.0]), np.ones(4, bool))
    assert mapping.probability == [pytest.approx(5 / 6)] * len(mapping.probability)
    # a small confident step that shrinks below a large one beneath it is pooled with it
    raw = np.r_[np.full(98, 0.5), 0.9, 0.9]
    right = np.r_[np.ones(90, bool), np.zeros(8, bool), True, True]
    mapping = isotonic_map(raw, right)
    assert np.all(np.diff(mapping.probability) >= 0)
    pooled = ((90 + 1) / (98 + 2) * 98 + (2 + 1) / (2 + 2) * 2) / 100  # 0.91 and 0.75, by their alarms
    assert mapping.probability == [pytest.approx(pooled)] * len(mapping.probability)


def test_each_group_with_enough_alarms_gets_its_own_map_and_the_rest_the_map_over_all():
    rng = np.random.default_rng(1)
    window, right = overconfident(rng, 200)
    circuit = pd.DataFrame({"kind": "short_circuit", "confidence": np.ones(MIN_CONFIDENCE_ALARMS - 1)})
    alarms = pd.concat([window, circuit], ignore_index=True)
    maps = fit_confidence(alarms, np.r_[right, np.ones(len(circuit), bool)])
    assert set(maps) == {"all", "window"} and maps["all"].alarms == len(alarms)
    enough = pd.concat([alarms, circuit.iloc[:1]], ignore_index=True)
    assert "reading" in fit_confidence(enough, np.r_[right, np.ones(len(circuit) + 1, bool)])
    assert fit_confidence(alarms.iloc[:0], np.zeros(0, bool)) == {}


def test_a_monitor_maps_each_event_by_its_group_and_leaves_it_raw_without_maps():
    calibration = SensorCalibration(
        threshold=0.5, frozen_samples=20, healthy_hours=1.0, false_alarms=0, longest_repeat=0
    )
    monitor = Monitor(
        raise_windows=1,
        clear_windows=1,
        pinned_samples=3,
        range_margin=0.0,
        sensors=dict.fromkeys(SENSORS, calibration),
    )
    events = pd.DataFrame({"kind": ["bias", UNKNOWN, "stuck"], "confidence": [0.9, 0.9, 1.0]})
    assert with_confidence(events, monitor)["confidence"].tolist() == [0.9, 0.9, 1.0]
    halve = ConfidenceMap(raw=[0.0, 1.0], probability=[0.0, 0.5], alarms=10)
    flat = ConfidenceMap(raw=[1.0], probability=[0.2], alarms=10)
    mapped = monitor.model_copy(update={"confidence": {"window": halve, "all": flat}})
    assert with_confidence(events, mapped)["confidence"].tolist() == pytest.approx([0.45, 0.2, 0.2])
    with pytest.raises(ValueError, match="non-decreasing"):
        ConfidenceMap(raw=[0.0, 1.0], probability=[0.5, 0.4], alarms=3)


def test_with_a_spike_path_spike_alarms_get_their_own_map():
    rng = np.random.default_rng(3)
    window, right = overconfident(rng, 200)
    # the path's spikes, raised at a raw confidence of 1 and right six times in ten
    spikes = pd.DataFrame({"kind": "spike", "confidence": np.ones(50)})
    alarms = pd.concat([window, spikes], ignore_index=True)
    outcome = np.r_[right, np.arange(50) % 10 < 6]
    own = fit_confidence(alarms, outcome, spike_path=True)
    assert own["spike"](np.array([1.0]))[0] == pytest.approx((30 + 1) / (50 + 2))  # 30 of 50 right
    # without the path a spike is a window type, pooled with the windows' surest alarms, right nearly always
    shared = fit_confidence(alarms, outcome)
    assert "spike" not in shared and shared["window"](np.array([1.0]))[0] > 0.7
