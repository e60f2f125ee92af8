"""Event-level benchmark scores against hand-built truths and interval lists."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from aerofdi.benchmark import report
from aerofdi.benchmark.scoring import (
    MISSED,
    UNKNOWN,
    alarm_right,
    calibration_error,
    cohen_kappa,
    detectable_amplitude,
    false_alarm_table,
    false_alarms,
    headline,
    healthy_hours,
    labelled_truth,
    match_events,
    paired_difference,
    poisson_rate,
    resampled,
    score,
)
from aerofdi.channels import SENSORS

PLACE = {"recording": "r1", "sensor": "N1", "kind": "bias"}
EVENT = PLACE | {"amplitude": 0.03, "onset_s": 100.0, "end_s": 160.0, "drift_visible_s": np.nan}
REPORT = PLACE | {"start_time": 101.0, "end_time": 150.0, "confidence": 0.9, "detected_at": 103.0}


def events(*rows: dict) -> pd.DataFrame:
    """Fault events; each row overrides a bias of 3 % on N1 of r1 from 100 s to 160 s."""
    return pd.DataFrame([EVENT | r for r in rows], columns=list(EVENT))


def reports(*rows: dict) -> pd.DataFrame:
    """Reported intervals; each row overrides a bias on N1 of r1 over 101-150 s known at 103 s."""
    return pd.DataFrame([REPORT | r for r in rows], columns=list(REPORT))


def test_an_interval_over_the_fault_detects_and_isolates_it():
    row = match_events(events({}), reports({})).iloc[0]
    assert row["detected"] and row["isolated"]
    assert row["reported"] == "bias"
    assert row["delay_s"] == pytest.approx(3.0)


def test_a_wrong_type_is_detected_but_not_isolated():
    row = match_events(events({}), reports({"kind": "drift"})).iloc[0]
    assert row["detected"] and not row["isolated"]
    assert row["reported"] == "drift"


def test_isolation_at_the_raise_is_the_type_the_first_alarm_was_raised_as():
    """An alarm raised as a bias and typed a drift on its whole course: isolated, not at the raise."""
    told = reports({"kind": "drift"}, {"start_time": 152.0, "detected_at": 155.0}).assign(
        raised_as=["bias", "drift"]  # the second, after the first, is not what the operator was told first
    )
    row = match_events(events({"kind": "drift"}), told).iloc[0]
    assert row["isolated"] and not row["isolated_at_raise"] and row["raised_as"] == "bias"
    summary = score(events({"kind": "drift"}), told, {"r1": 600.0}, resamples=10).summary
    assert summary["headline"]["isolation_accuracy"]["value"] == 1.0
    assert summary["headline"]["isolation_at_raise"]["value"] == 0.0
    # without the column (a diagnoser that judges whole courses) the raise is told as the whole course
    assert match_events(events({}), reports({})).iloc[0]["isolated_at_raise"]
    assert match_events(events({}), reports({})).iloc[0]["raised_as"] == "bias"


def test_delay_is_measured_from_detected_at_not_the_interval_start():
    row = match_events(events({}), reports({"start_time": 100.5, "detected_at": 131.0})).iloc[0]
    assert row["delay_s"] == pytest.approx(31.0)


def test_the_interval_known_first_is_what_the_operator_is_told():
    told = reports({"kind": "drift", "start_time": 140.0, "detected_at": 142.0}, {"detected_at": 150.0})
    row = match_events(events({}), told).iloc[0]
    assert row["reported"] == "drift" and not row["isolated"]
    assert row["delay_s"] == pytest.approx(42.0)


def test_an_interval_without_a_detection_time_is_known_at_its_end():
    row = match_events(events({}), reports({"detected_at": np.nan})).iloc[0]
    assert row["detected"] and row["delay_s"] == pytest.approx(50.0)


def test_an_interval_open_before_the_onset_detects_with_zero_delay():
    row = match_events(events({}), reports({"start_time": 90.0, "detected_at": 92.0})).iloc[0]
    assert row["detected"] and row["delay_s"] == 0.0


def test_drift_delay_is_reported_from_onset_and_from_visible_deviation():
    truth = events({"kind": "drift", "drift_visible_s": 120.0})
    row = match_events(truth, reports({"kind": "drift", "detected_at": 125.0})).iloc[0]
    assert row["delay_s"] == pytest.approx(25.0)
    assert row["delay_visible_s"] == pytest.approx(5.0)


def test_an_interval_on_a_faulty_sensor_outside_its_fault_is_a_false_alarm():
    told = reports({}, {"start_time": 300.0, "end_time": 320.0, "detected_at": 302.0})
    alarms = false_alarms(events({}), told)
    assert alarms["start_time"].tolist() == [300.0]
    assert match_events(events({}), told).iloc[0]["detected"]


def test_an_interval_in_a_healthy_recording_is_a_false_alarm():
    alarms = false_alarms(events({}), reports({"recording": "healthy"}))
    assert alarms["recording"].tolist() == ["healthy"]


def test_an_interval_on_another_sensor_during_a_fault_is_that_sensor_s_false_alarm():
    told = reports({"sensor": "N2"})
    assert false_alarms(events({}), told)["sensor"].tolist() == ["N2"]
    assert match_events(events({}), told).iloc[0]["reported"] == MISSED


def test_the_false_alarm_list_names_the_faults_elsewhere_that_overlap_each_and_none_in_healthy_running():
    truth = events({}, {"sensor": "N2", "kind": "short_circuit", "onset_s": 140.0, "end_s": 350.0})
    told = reports(
        {"sensor": "P31"},  # during both faults
        {"sensor": "P31", "start_time": 400.0, "end_time": 420.0},  # after them: healthy running
        {"start_time": 300.0, "end_time": 320.0},  # on N1 after its own fault, during N2's
        {"recording": "r2", "sensor": "P31"},  # another recording, at the same times
    )
    table = false_alarm_table(truth, false_alarms(truth, told))
    assert table["fault_elsewhere"].tolist() == ["N1 bias, N2 short_circuit", "", "N2 short_circuit", ""]
    assert table[["recording", "sensor"]].values.tolist() == [
        ["r1", "P31"],
        ["r1", "P31"],
        ["r1", "N1"],
        ["r2", "P31"],
    ]


def test_an_interval_opened_within_the_grace_after_the_end_detects_beyond_it_alarms():
    within = reports({"start_time": 161.0, "end_time": 170.0, "detected_at": 163.0})
    beyond = reports({"start_time": 162.5, "end_time": 170.0, "detected_at": 164.0})
    assert match_events(events({}), within, grace_s=2.0).iloc[0]["detected"]
    assert false_alarms(events({}), within, grace_s=2.0).empty
    assert not match_events(events({}), beyond, grace_s=2.0).iloc[0]["detected"]
    assert len(false_alarms(events({}), beyond, grace_s=2.0)) == 1


def test_healthy_hours_leave_out_each_sensor_s_faults_and_their_grace():
    truth = events(
        {}, {"onset_s": 150.0, "end_s": 200.0}, {"sensor": "P31", "onset_s": 3500.0, "end_s": 4000.0}
    )
    hours = healthy_hours(truth, {"r1": 3600.0, "healthy": 1800.0}, grace_s=2.0).set_index(
        ["recording", "sensor"]
    )
    assert hours.loc[("r1", "N1"), "hours"] == pytest.approx(
        (3600 - 102) / 3600
    )  # union of 100-162 and 150-202
    assert hours.loc[("r1", "P31"), "hours"] == pytest.approx(3500 / 3600)  # clipped at the recording's end
    assert hours.loc[("r1", "N2"), "hours"] == pytest.approx(1.0)
    assert hours.loc[("healthy", "T25"), "hours"] == pytest.approx(0.5)
    assert len(hours) == 2 * len(SENSORS)


def test_a_recording_without_a_duration_is_refused():
    with pytest.raises(ValueError, match="without a duration"):
        healthy_hours(events({}), {"other": 10.0})


def test_intervals_in_a_recording_without_a_duration_are_refused():
    with pytest.raises(ValueError, match="without a duration"):
        score(events({}), reports({"recording": "other"}), {"r1": 600.0}, resamples=10)


def test_a_healthy_campaign_scores_its_false_alarms_and_leaves_event_rates_empty():
    summary = score(events(), reports({"recording": "h"}), {"h": 3600.0}, resamples=20).summary
    assert summary["events"] == 0 and summary["healthy_sensor_hours"] == pytest.approx(6.0)
    assert summary["headline"]["detection_rate"]["value"] is None
    assert summary["per_sensor"]["N1"]["false_alarms_per_hour"]["value"] == pytest.approx(1.0)
    assert summary["headline"]["false_alarms_per_sensor_hour"]["value"] == pytest.approx(1 / 6)


def test_a_missing_column_is_refused():
    with pytest.raises(ValueError, match="detected_at"):
        match_events(events({}), reports({}).drop(columns="detected_at"))


@pytest.mark.parametrize(
    ("count", "hours", "upper", "two_sided"),
    [
        (0, 1.0, 2.9957, (0.0, 3.6889)),
        (1, 1.0, 4.7439, (0.0253, 5.5716)),
        (10, 100.0, 0.16962, (0.047954, 0.18390)),
    ],
)
def test_poisson_bound_matches_the_chi_square_table(count, hours, upper, two_sided):
    rate = poisson_rate(count, hours)
    assert rate["value"] == pytest.approx(count / hours)
    assert rate["upper95"] == pytest.approx(upper, rel=1e-4)
    assert rate["poisson_ci95"] == pytest.approx(list(two_sided), rel=1e-3, abs=1e-4)


def test_no_alarm_in_thirty_hours_bounds_the_rate_near_a_tenth():
    assert poisson_rate(0, 30.0)["upper95"] == pytest.approx(-np.log(0.05) / 30.0)


def test_the_report_says_which_bound_the_fewest_hours_allow_with_no_alarm_at_all():
    """A campaign whose fewest hours during faults elsewhere are 6.3 cannot show a bound under 3.0 / 6.3."""
    per_sensor = {
        s: {
            "false_alarms_per_hour_healthy_running": {"healthy_hours": 40.0 + i},
            "false_alarms_per_hour_faults_elsewhere": {"healthy_hours": 6.3 + i},
        }
        for i, s in enumerate(SENSORS)
    }
    line = report._least_bounds(per_sensor)[0]
    assert f"{-np.log(0.05) / 40.0:.3f} per hour in healthy running (40.0 h)" in line
    assert f"{-np.log(0.05) / 6.3:.3f} per hour during faults elsewhere (6.3 h)" in line
    per_sensor["N1"]["false_alarms_per_hour_faults_elsewhere"]["healthy_hours"] = 0.0  # no such running
    assert "during faults elsewhere" not in report._least_bounds(per_sensor)[0]


def test_kappa_is_one_for_perfect_agreement_and_zero_at_chance():
    kinds = ["bias", "drift", "spike", "stuck"] * 5
    assert cohen_kappa(kinds, kinds) == pytest.approx(1.0)
    assert cohen_kappa(
        ["bias", "bias", "drift", "drift"], ["bias", "drift", "bias", "drift"]
    ) == pytest.approx(0.0)
    # po = 0.6; pe = (5·5 + 5·3) / 100 = 0.4 (truth a, b; reported a 5, b 3, missed 2)
    assert cohen_kappa(
        ["a"] * 5 + ["b"] * 5, ["a"] * 3 + [MISSED] * 2 + ["b"] * 3 + ["a"] * 2
    ) == pytest.approx((0.6 - (5 * 5 + 5 * 3) / 100) / (1 - (5 * 5 + 5 * 3) / 100))


def test_unknown_kind_reported_as_unknown_counts_in_unknown_reported():
    truth = events(
        {"kind": "gain"},
        {"kind": "gain", "recording": "r2"},
        {"kind": "noise_burst", "recording": "r3"},
        {"kind": "gain", "recording": "r4"},
    )
    told = reports(
        {"kind": UNKNOWN}, {"recording": "r2", "kind": UNKNOWN}, {"recording": "r3", "kind": "bias"}
    )
    durations = {r: 600.0 for r in ("r1", "r2", "r3", "r4")}
    scores = score(truth, told, durations, resamples=50)
    assert scores.events["expected"].eq(UNKNOWN).all()
    assert scores.events["isolated"].tolist() == [True, True, False, False]
    top = scores.summary["headline"]
    assert top["unknown_reported"]["value"] == pytest.approx(0.5)
    assert top["unknown_wrong_type"]["value"] == pytest.approx(0.25)
    assert top["detection_rate"]["value"] == pytest.approx(0.75)


def toy_campaign(recordings: int, seed: int = 1) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, float]]:
    """A bias and a drift per recording, each named right with chance 0.6, wrong 0.2, missed 0.2; one
    alarm in every fifth recording."""
    rng = np.random.default_rng(seed)
    truth, told = [], []
    for r in range(recordings):
        for onset, kind, other in ((100.0, "bias", "drift"), (400.0, "drift", "bias")):
            truth.append({"recording": f"r{r}", "kind": kind, "onset_s": onset, "end_s": onset + 60})
            draw = rng.random()
            if draw < 0.8:
                named = kind if draw < 0.6 else other
                told.append(
                    {"recording": f"r{r}", "kind": named, "start_time": onset + 1, "end_time": onset + 50}
                )
        if r % 5 == 0:
            told.append({"recording": f"r{r}", "start_time": 700.0, "end_time": 710.0, "detected_at": 702.0})
    told = reports(*told)
    told["detected_at"] = told["detected_at"].where(told["start_time"] >= 700, told["start_time"] + 2)
    return events(*truth), told, {f"r{r}": 900.0 for r in range(recordings)}


def toy_headline(recordings: int, seed: int = 0) -> dict:
    truth, told, durations = toy_campaign(recordings)
    alarms, hours = false_alarms(truth, told), healthy_hours(truth, durations)
    return headline(resampled(match_events(truth, told), alarms, hours, seed=seed), alarms, hours)


def test_bootstrap_intervals_hold_the_point_value_and_narrow_with_more_recordings():
    small, large = toy_headline(20), toy_headline(200)
    for name in ("detection_rate", "isolation_accuracy", "kappa", "false_alarms_per_sensor_hour"):
        for figures in (small, large):
            lo, hi = figures[name]["ci95"]
            assert lo <= figures[name]["value"] <= hi, name
        assert np.diff(large[name]["ci95"])[0] < np.diff(small[name]["ci95"])[0], name


def test_bootstrap_is_reproducible_with_its_seed():
    assert toy_headline(30, seed=3) == toy_headline(30, seed=3)
    assert toy_headline(30, seed=3) != toy_headline(30, seed=4)


def test_a_paired_difference_is_narrower_than_the_two_intervals_and_zero_for_the_same_diagnoser():
    truth, ours, durations = toy_campaign(40)
    # theirs: the same intervals but every drift missed, and an extra false alarm in every second recording
    theirs = ours[ours["kind"] != "drift"]
    extra = reports(
        *({"recording": f"r{r}", "start_time": 800.0, "end_time": 805.0} for r in range(0, 40, 2))
    )
    theirs = pd.concat([theirs, extra.assign(detected_at=801.0)], ignore_index=True)
    a, b = (score(truth, told, durations, resamples=300).resampled for told in (ours, theirs))
    same = paired_difference(a, a)
    assert same["unknown_reported"]["value"] is None  # the toy has no unknown kinds
    assert all(
        v == {"value": 0.0, "ci95": [0.0, 0.0]} for k, v in same.items() if not k.startswith("unknown")
    )
    diff = paired_difference(a, b)
    iso = diff["isolation_accuracy"]
    assert iso["value"] == pytest.approx(a.point["isolation_accuracy"] - b.point["isolation_accuracy"])
    assert 0.0 < iso["ci95"][0] <= iso["value"] <= iso["ci95"][1]  # ours ahead, beyond the interval
    assert diff["false_alarms_per_sensor_hour"]["ci95"][1] < 0.0  # and with fewer false alarms
    width = np.diff(iso["ci95"])[0]
    assert width < min(np.ptp(np.percentile(r.spread["isolation_accuracy"], [2.5, 97.5])) for r in (a, b))
    with pytest.raises(ValueError, match="same recordings"):
        paired_difference(a, score(*toy_campaign(41), resamples=300).resampled)


def test_false_alarm_rate_counts_healthy_sensor_hours_of_the_whole_campaign():
    truth, told, durations = toy_campaign(10)
    summary = score(truth, told, durations, resamples=20).summary
    hours = 10 * (900 * len(SENSORS) - 2 * 62) / 3600
    assert summary["healthy_sensor_hours"] == pytest.approx(hours)
    rate = summary["headline"]["false_alarms_per_sensor_hour"]
    assert rate["count"] == 2 and rate["value"] == pytest.approx(2 / hours)
    n1 = summary["per_sensor"]["N1"]["false_alarms_per_hour"]
    assert n1["value"] == pytest.approx(2 / (10 * (900 - 124) / 3600))
    assert summary["per_sensor"]["P6"]["false_alarms_per_hour"]["upper95"] == pytest.approx(
        2.9957 / 2.5, rel=1e-4
    )


def test_a_sensor_s_false_alarms_in_healthy_running_and_during_another_sensor_s_fault_have_their_own_hours():
    truth = events({"sensor": "N2", "kind": "short_circuit", "onset_s": 100.0, "end_s": 400.0})
    told = reports(
        {"sensor": "P31", "start_time": 200.0, "end_time": 210.0},  # during N2's fault
        {"sensor": "P31", "start_time": 1000.0, "end_time": 1010.0},  # healthy running
        {"recording": "r2", "sensor": "P31", "start_time": 50.0, "end_time": 60.0},  # a healthy recording
    )
    per_sensor = score(truth, told, {"r1": 3600.0, "r2": 3600.0}, resamples=20).summary["per_sensor"]
    p31 = per_sensor["P31"]
    running, elsewhere = (p31[f"false_alarms_per_hour_{k}"] for k in ("healthy_running", "faults_elsewhere"))
    assert p31["false_alarms_per_hour"]["count"] == 3 and p31["false_alarms_per_hour"]["healthy_hours"] == 2.0
    assert running["count"] == 2 and running["healthy_hours"] == pytest.approx(2.0 - 302 / 3600)
    assert elsewhere["count"] == 1 and elsewhere["healthy_hours"] == pytest.approx(302 / 3600)
    assert elsewhere["value"] == pytest.approx(3600 / 302)
    # N2's own fault is the only one: it is never beside another sensor's
    assert per_sensor["N2"]["false_alarms_per_hour_faults_elsewhere"]["healthy_hours"] == 0.0


def test_amplitude_curve_finds_a_sharp_threshold_between_the_tried_amplitudes():
    amplitude = np.geomspace(0.0025, 0.05, 12)
    found = detectable_amplitude(amplitude, amplitude >= 0.01)
    below, above = amplitude[amplitude < 0.01].max(), amplitude[amplitude >= 0.01].min()
    assert below < found["p50"] <= found["p90"] <= above


def test_amplitude_curve_recovers_a_known_logistic_threshold():
    rng = np.random.default_rng(0)
    amplitude = np.repeat(np.geomspace(0.001, 0.1, 21), 200)
    chance = 1 / (1 + np.exp(-4 * (np.log(amplitude) - np.log(0.01))))  # 50 % at 1 %, 90 % at 1.73 %
    found = detectable_amplitude(amplitude, rng.random(amplitude.size) < chance)
    assert found["p50"] == pytest.approx(0.01, rel=0.15)
    assert found["p90"] == pytest.approx(0.01 * np.exp(np.log(9) / 4), rel=0.15)


def test_amplitude_curve_is_none_where_it_cannot_be_read():
    amplitude = np.geomspace(0.0025, 0.05, 8)
    assert detectable_amplitude(amplitude, np.ones(8, bool)) == {"p50": None, "p90": None}
    assert detectable_amplitude(amplitude, np.zeros(8, bool)) == {"p50": None, "p90": None}
    assert detectable_amplitude(np.zeros(8), np.ones(8, bool)) == {"p50": None, "p90": None}


def test_headline_counts_large_and_unsized_events_and_the_bands_the_rest():
    truth = events(
        {"amplitude": 0.003},
        {"amplitude": 0.03, "onset_s": 300.0, "end_s": 360.0},
        {"kind": "stuck", "amplitude": 0.0, "onset_s": 500.0, "end_s": 560.0},
    )
    told = reports({"start_time": 301.0, "end_time": 350.0, "detected_at": 303.0})
    result = score(truth, told, {"r1": 900.0}, resamples=20)
    assert result.events["headline"].tolist() == [False, True, True]
    assert result.summary["headline"]["detection_rate"]["value"] == pytest.approx(0.5)
    bands = result.summary["per_band"]
    assert bands["[0, 0.005)"]["events"] == 1 and bands["[0, 0.005)"]["detection_rate"] == 0.0
    assert bands["[0.02, 0.05)"]["detection_rate"] == 1.0
    assert sum(b["events"] for b in bands.values()) == 2  # stuck has no amplitude band
    assert result.summary["per_type"]["bias"]["delay_s"] == {"median": 3.0, "p90": 3.0}


def campaign(n_events: int, n_intervals: int, seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """A random campaign: 100 recordings of 1 h, events and intervals anywhere in them."""
    rng = np.random.default_rng(seed)
    recordings = [f"r{i}" for i in range(100)]
    onset = rng.uniform(0, 3500, n_events)
    truth = pd.DataFrame(
        {
            "recording": rng.choice(recordings, n_events),
            "sensor": rng.choice(SENSORS, n_events),
            "kind": rng.choice(["bias", "drift", "stuck", "gain", "short_circuit"], n_events),
            "amplitude": rng.uniform(0.0025, 0.05, n_events),
            "onset_s": onset,
            "end_s": onset + 60,
        }
    )
    start = rng.uniform(0, 3550, n_intervals)
    told = pd.DataFrame(
        {
            "recording": rng.choice(recordings, n_intervals),
            "sensor": rng.choice(SENSORS, n_intervals),
            "kind": rng.choice(["bias", "drift", "stuck", UNKNOWN], n_intervals),
            "start_time": start,
            "end_time": start + 20,
            "confidence": 0.8,
            "detected_at": start + 2,
        }
    )
    return truth, told, dict.fromkeys(recordings, 3600.0)


def test_a_campaign_scores_to_json_and_every_event_is_one_row():
    truth, told, durations = campaign(200, 800)
    result = score(truth, told, durations, resamples=100)
    text = json.dumps(result.summary, allow_nan=False)
    assert json.loads(text)["events"] == 200 and len(result.events) == 200
    assert result.summary["detectable_amplitude"]["N1"]["stuck"] == {"p50": None, "p90": None}
    matched = len(told) - len(result.alarms)
    assert matched >= result.events["detected"].sum()  # every detection rests on a matched interval


def test_the_truth_of_labelled_recordings_is_their_runs_of_fault_labels():
    labels = {f"fault_{s}": ["normal"] * 10 for s in SENSORS}
    labels["fault_N1"] = ["normal"] * 2 + ["bias"] * 3 + ["normal"] + ["drift"] * 4
    frame = pd.DataFrame({"time": np.arange(10) * 0.5} | labels)
    truth, durations = labelled_truth({"a": frame, "b": frame.assign(fault_N1="normal")})
    assert truth[["recording", "sensor", "kind", "onset_s", "end_s"]].values.tolist() == [
        ["a", "N1", "bias", 1.0, 2.5],
        ["a", "N1", "drift", 3.0, 5.0],
    ]
    assert durations.to_dict() == {"a": 5.0, "b": 5.0}


def test_an_alarm_is_right_where_its_type_is_there_and_an_unknown_where_any_fault_is():
    truth = events({}, {"kind": "noise_burst", "sensor": "P6"})
    said = reports(
        {},  # the bias it names
        {"kind": "drift"},  # a fault, but not a drift
        {"kind": UNKNOWN},  # a fault of some kind: what unknown claims
        {"kind": UNKNOWN, "start_time": 300.0, "end_time": 310.0},  # none there
        {"kind": UNKNOWN, "sensor": "P6"},  # an untrained kind: unknown is its right type
        {"kind": "spike", "sensor": "P6"},  # and a trained type is not
        {"sensor": "P31"},  # a fault, but of another sensor
    )
    assert alarm_right(truth, said).tolist() == [True, False, True, False, True, False, False]


def test_the_calibration_error_is_the_alarm_weighted_gap_between_confidence_and_accuracy():
    right = np.r_[np.ones(8, bool), np.zeros(2, bool)]
    calibrated = calibration_error(np.full(10, 0.8), right)
    assert calibrated["ece"] == pytest.approx(0.0)
    assert calibrated["bins"] == [{"lo": 0.8, "hi": 0.9, "alarms": 10, "confidence": 0.8, "accuracy": 0.8}]
    sure = calibration_error(np.r_[np.ones(10), np.full(10, 0.25)], np.r_[right, np.zeros(10, bool)])
    # half the alarms say 1 and are right 80 % of the time, half say 0.25 and never are
    assert sure["ece"] == pytest.approx(0.5 * 0.2 + 0.5 * 0.25)
    assert [b["alarms"] for b in sure["bins"]] == [10, 10] and (sure["alarms"], sure["right"]) == (20, 8)
    assert calibration_error([], [])["ece"] is None
