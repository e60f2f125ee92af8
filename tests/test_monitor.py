"""The monitor: persistence, the fast paths on the reading, and calibration on validation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from aerofdi.channels import CLASSES, NORMAL, SENSORS
from aerofdi.diagnoser.live import LiveMonitor
from aerofdi.diagnoser.monitor import (
    Monitor,
    SensorCalibration,
    SensorTrack,
    SpikeRule,
    alarm_spans,
    calibrate,
    departed,
    departure_floor,
    frozen_events,
    looked_at,
    pinned_events,
    recording_events,
    sensor_events,
    signature,
    spike_deviation,
    spike_events,
    spike_samples,
    spike_scale_at,
    spike_wait,
    spread_floors,
    tail_threshold,
    unmasked,
    window_events,
)
from aerofdi.diagnoser.params import MonitorParams, SpikeParams
from aerofdi.schema import Interval

WINDOW, STRIDE = 100, 10
SPAN = Interval(min=0.0, max=1000.0)


def bare(threshold: float = 0.5) -> SensorCalibration:
    """A sensor's rules with this threshold and none of its own floors."""
    return SensorCalibration(
        threshold=threshold, frozen_samples=20, healthy_hours=0.0, false_alarms=0, longest_repeat=0
    )


def monitor(raise_windows: int = 3, clear_windows: int = 2) -> Monitor:
    calibration = bare()
    return Monitor(
        raise_windows=raise_windows,
        clear_windows=clear_windows,
        pinned_samples=3,
        range_margin=0.002,
        sensors=dict.fromkeys(SENSORS, calibration),
    )


def track(
    fault_probability: np.ndarray, reading: np.ndarray | None = None, kind: str = "bias"
) -> SensorTrack:
    """Windows every STRIDE samples; the fault probability all on `kind`."""
    starts = np.arange(len(fault_probability)) * STRIDE
    probabilities = np.zeros((len(starts), len(CLASSES)))
    probabilities[:, CLASSES.index(kind)] = fault_probability
    probabilities[:, CLASSES.index(NORMAL)] = 1.0 - fault_probability
    n = starts[-1] + WINDOW
    noisy = np.random.default_rng(0).normal(500.0, 5.0, n)
    reading = noisy if reading is None else reading
    return SensorTrack(starts, starts + WINDOW, probabilities, reading, (reading - 500.0) / 5.0, np.zeros(n))


def test_an_alarm_is_raised_by_consecutive_windows_and_cleared_by_consecutive_quiet_ones():
    over = np.array([1, 1, 0, 1, 1, 1, 0, 1, 1, 0, 0, 1, 0, 0, 1, 1, 1], bool)
    # two windows do not raise; three do (3..5), a gap of one keeps it (7, 8), two clear it;
    # the lone 11 raises nothing, the last three raise again, open at the end
    assert alarm_spans(over, raise_windows=3, clear_windows=2) == [(3, 5, 8), (14, 16, 16)]
    assert alarm_spans(over, raise_windows=1, clear_windows=3) == [(0, 0, 16)]  # no gap of three
    assert alarm_spans(np.zeros(5, bool), 1, 1) == []


def test_a_window_event_has_its_onset_raise_end_type_and_confidence():
    p = np.zeros(40)
    p[10:20] = 0.9
    events = sensor_events(track(p), SPAN, monitor().sensors["N1"], monitor())
    (event,) = events.itertuples(index=False)
    assert event.kind == "bias" and event.confidence == pytest.approx(0.9)
    assert event.start == 10 * STRIDE + WINDOW - STRIDE  # the new samples of the first window over it
    assert event.known == 12 * STRIDE + WINDOW - 1  # the end of the third window over it
    # a stride past the start of the last window over it (200) is before the alarm was known: then
    assert event.end == event.known + 1
    longer = np.zeros(40)
    longer[10:35] = 0.9
    (event,) = sensor_events(track(longer), SPAN, monitor().sensors["N1"], monitor()).itertuples(index=False)
    assert event.end == 34 * STRIDE + STRIDE  # a stride past the start of the last window over it
    one = p.copy()
    one[11:20] = 0.0  # a single confident window is no alarm
    assert sensor_events(track(one), SPAN, monitor().sensors["N1"], monitor()).empty


def test_the_type_is_decided_over_the_whole_event():
    p = np.zeros(40)
    p[10:20] = 0.9
    t = track(p)
    drift, bias = CLASSES.index("drift"), CLASSES.index("bias")
    t.probabilities[10:13, [drift, bias]] = [0.6, 0.3]  # it looks like a drift at the raise only
    (event,) = sensor_events(t, SPAN, monitor().sensors["N1"], monitor()).itertuples(index=False)
    assert event.kind == "bias"


def test_a_pinned_reading_is_a_circuit_fault_within_the_pinned_samples():
    reading = np.random.default_rng(1).normal(500.0, 5.0, 300)
    reading[100:150] = SPAN.min
    reading[200:201] = SPAN.max  # one sample at the end of the range is not a circuit fault
    reading[250:260] = SPAN.max - 1.0  # within the margin (0.2 % of 1000)
    events = pinned_events(reading, SPAN, monitor())
    assert events[["kind", "start", "end", "known"]].values.tolist() == [
        ["short_circuit", 100, 150, 102],
        ["open_circuit", 250, 260, 252],
    ]


def test_a_frozen_reading_is_stuck_but_a_pinned_one_is_not():
    reading = np.random.default_rng(2).normal(500.0, 5.0, 300)
    reading[100:160] = reading[100]
    reading[200:219] = reading[200]  # 19 equal readings: one short of stuck
    reading[250:300] = SPAN.min
    events = frozen_events(reading, SPAN, 20, monitor())
    assert events[["kind", "start", "end", "known"]].values.tolist() == [["stuck", 100, 160, 119]]


def test_a_fast_path_event_absorbs_the_window_event_it_overlaps():
    p = np.zeros(40)
    p[10:20] = 0.95
    reading = np.random.default_rng(3).normal(500.0, 5.0, 39 * STRIDE + WINDOW)
    reading[150:195] = SPAN.max  # the window event: samples 190 to 220 (known at 219)
    events = sensor_events(track(p, reading, kind="spike"), SPAN, monitor().sensors["N1"], monitor())
    (event,) = events.itertuples(index=False)
    assert event.kind == "open_circuit" and event.known == 152
    assert event.start == 150 and event.end == 220  # the window event's end
    assert event.confidence == 1.0


def validation(rng: np.random.Generator, spikes: int) -> tuple[dict, dict]:
    """One hour of healthy windows (every 1 s), `spikes` bursts of four at 0.95 among them, and a labelled
    fault whose alarm is not a false one."""
    n = 3600
    p = np.full(n, 0.2)
    for at in rng.choice(np.arange(100, n - 600, 20), spikes, replace=False):
        p[at : at + 4] = 0.95
    p[n - 400 : n - 300] = 0.999  # the labelled fault
    starts = np.arange(n) * 40
    probabilities = np.zeros((n, len(CLASSES)))
    probabilities[:, CLASSES.index("bias")] = p
    probabilities[:, CLASSES.index(NORMAL)] = 1 - p
    reading = rng.normal(500.0, 5.0, starts[-1] + 500)
    reading[1000:1006] = reading[1000]  # the longest healthy repeat: 6
    healthy = np.ones(len(reading), bool)
    healthy[(n - 400) * 40 + 500 - 40 : (n - 300) * 40] = False
    t = SensorTrack(
        starts, starts + 500, probabilities, reading, (reading - 500.0) / 5.0, np.zeros(len(reading))
    )
    labels = np.where(healthy, NORMAL, "bias")
    return dict.fromkeys(SENSORS, t), dict.fromkeys(SENSORS, labels)


def test_calibration_takes_the_lowest_threshold_within_the_false_alarm_budget():
    tracks, healthy = validation(np.random.default_rng(4), spikes=5)
    params = MonitorParams(thresholds=[0.5, 0.99, 0.9999], false_alarm_budget=1.0, frozen_margin=2.0)
    ranges = dict.fromkeys(SENSORS, SPAN)
    (two_hours,) = [calibrate([tracks, tracks], [healthy, healthy], ranges, params, 40.0)]
    n1 = two_hours.sensors["N1"]
    # 0.5 counts the 10 bursts in two hours (budget 2); 0.99 none, and still sees the labelled fault
    assert (n1.threshold, n1.false_alarms) == (0.99, 0)
    outside = (healthy["N1"] == NORMAL).sum() - 80  # and the 2-s grace after the fault
    assert n1.healthy_hours == pytest.approx(2 * outside / 40 / 3600)
    assert (n1.longest_repeat, n1.frozen_samples) == (6, 12)
    generous = calibrate(
        [tracks], [healthy], ranges, params.model_copy(update={"false_alarm_budget": 6.0}), 40.0
    )
    assert (generous.sensors["N1"].threshold, generous.sensors["N1"].false_alarms) == (0.5, 5)


def test_calibration_says_so_when_no_threshold_keeps_within_the_budget():
    tracks, healthy = validation(np.random.default_rng(5), spikes=5)
    params = MonitorParams(thresholds=[0.5, 0.9], false_alarm_budget=0.1)
    chosen = calibrate([tracks], [healthy], dict.fromkeys(SENSORS, SPAN), params, 40.0).sensors["P31"]
    assert (chosen.threshold, chosen.false_alarms) == (0.9, 5)


def test_a_monitor_without_every_sensor_is_refused():
    with pytest.raises(ValueError, match="no calibration for"):
        Monitor(
            raise_windows=1,
            clear_windows=1,
            pinned_samples=1,
            range_margin=0.0,
            sensors={"N1": monitor().sensors["N1"]},
        )


def test_an_event_the_windows_agree_on_no_trained_type_for_is_unknown():
    p = np.zeros(40)
    p[10:20] = 0.9
    t = track(p)
    spike, periodic, bias = CLASSES.index("spike"), CLASSES.index("periodic"), CLASSES.index("bias")
    t.probabilities[10:20, [spike, periodic, bias]] = [0.35, 0.3, 0.25]  # torn between three types
    calibration = monitor().sensors["N1"].model_copy(update={"unknown_below": 0.5})
    (event,) = sensor_events(t, SPAN, calibration, monitor()).itertuples(index=False)
    assert event.kind == "unknown" and event.share == pytest.approx(0.35 / 0.9)
    sure = track(p)  # all on bias: share 1
    assert sensor_events(sure, SPAN, calibration, monitor())["kind"].tolist() == ["bias"]


def test_calibration_lets_the_unknown_rate_of_validation_fault_events_be_unknown():
    tracks, healthy = validation(np.random.default_rng(6), spikes=0)
    params = MonitorParams(thresholds=[0.99], unknown_rate=0.05)
    chosen = calibrate([tracks], [healthy], dict.fromkeys(SENSORS, SPAN), params, 40.0).sensors["T25"]
    assert chosen.unknown_below == pytest.approx(1.0)  # the one fault event's share: all on bias
    none = calibrate(
        [tracks],
        [dict.fromkeys(SENSORS, np.full(healthy["T25"].shape, NORMAL))],
        dict.fromkeys(SENSORS, SPAN),
        params,
        40.0,
    )
    assert none.sensors["T25"].unknown_below == 0.0  # no labelled fault: nothing is unknown


def test_while_a_loop_sensor_is_pinned_and_as_it_settles_no_other_sensor_raises_an_alarm():
    p = np.zeros(40)
    p[10:20] = 0.95  # the window event: samples 190 to 200
    other = track(p)
    rules = monitor().model_copy(update={"loop_sensors": ["N2"], "settle_samples": 50})
    quiet = track(np.zeros(40))
    # P31's alarm: samples 190-200, its onset the stride 190-199 (its first window's new samples)
    for pinned_from, raised in ((100, True), (150, False), (199, False), (200, True)):
        reading = quiet.reading.copy()
        reading[pinned_from : pinned_from + 30] = SPAN.max  # N2 open circuit, 30 samples
        tracks = dict.fromkeys(SENSORS, quiet) | {
            "N2": replace(quiet, reading=reading),
            "P31": other,
        }
        events = recording_events(tracks, dict.fromkeys(SENSORS, SPAN), rules)
        assert events["N2"]["kind"].tolist() == ["open_circuit"]
        # masked 100-180 (settled before P31 started at 190), 150-230 (inside), 190-279 (the onset
        # stride holds N2's first pinned sample: P31's first window saw it), 191-280 (P31 started first)
        assert (len(events["P31"]) == 1) == raised
    unmasked = recording_events(
        tracks, dict.fromkeys(SENSORS, SPAN), rules.model_copy(update={"loop_sensors": []})
    )
    assert len(unmasked["P31"]) == 1


def test_a_pinned_reading_is_its_own_fault_whatever_a_loop_sensor_does():
    """N1 and N2 pinned within a stride of each other, P31 pinned while they are: three circuit faults
    (a window event's onset lead must not swallow a reading's exact one)."""
    rules = monitor().model_copy(update={"loop_sensors": ["N1", "N2"], "settle_samples": 50})
    quiet = track(np.zeros(40))

    def pinned(first: int, at=SPAN.max) -> SensorTrack:
        reading = quiet.reading.copy()
        reading[first : first + 30] = at
        return replace(quiet, reading=reading)

    tracks = dict.fromkeys(SENSORS, quiet) | {
        "N1": pinned(100),
        "N2": pinned(100 + STRIDE // 2),
        "P31": pinned(110, SPAN.min),
    }
    events = recording_events(tracks, dict.fromkeys(SENSORS, SPAN), rules)
    told = {s: e[["kind", "start"]].values.tolist() for s, e in events.items() if len(e)}
    assert told == {
        "N1": [["open_circuit", 100]],
        "N2": [["open_circuit", 105]],
        "P31": [["short_circuit", 110]],
    }


def test_windows_alone_never_call_a_sensor_stuck_or_a_circuit_fault():
    p = np.zeros(40)
    p[10:20] = 0.9
    calibration = monitor().sensors["N1"].model_copy(update={"unknown_below": 0.5})
    for kind in ("stuck", "short_circuit"):  # the reading is neither frozen nor pinned
        (event,) = sensor_events(track(p, kind=kind), SPAN, calibration, monitor()).itertuples(index=False)
        assert event.kind == "unknown" and event.share == 0.0


def test_an_alarm_that_outlasts_the_masking_is_told_when_it_ends():
    events = pd.DataFrame(
        {
            "kind": "bias",
            "start": [10, 40, 90],
            "end": [30, 80, 95],
            "confidence": 0.9,
            "known": [12, 45, 92],
            "share": 1.0,
            "signature": 1.0,
        }
    )
    mask = np.zeros(100, bool)
    mask[20:60] = True
    mask[88:97] = True
    told = unmasked(events, mask)
    # the first began before the masking, the second is told at its end, the third ends inside it
    assert told[["start", "end", "known"]].values.tolist() == [[10, 30, 12], [60, 80, 60]]


def overlays(n: int = 2000, size: float = 3.0) -> dict[str, np.ndarray]:
    """What each window type and each untrained kind adds to unit noise, `size` times its rms."""
    rng = np.random.default_rng(7)
    t = np.arange(n) / 40.0
    contact = np.floor(t / 1.5) % 2 == 0  # open 1.5 s of every 3
    return {
        "bias": np.full(n, size),
        "drift": size * np.arange(n) / n,
        "spike": np.where(rng.random(n) < 0.03, 3 * size, 0.0),
        "periodic": size * np.sin(2 * np.pi * 0.7 * t),
        "noise_burst": size * rng.standard_normal(n),
        "intermittent": np.where(contact, size, 0.0),
    }


def test_each_type_leaves_its_own_signature_and_the_untrained_kinds_none_of_the_ones_they_resemble():
    noise = np.random.default_rng(8).standard_normal(2000)
    added = overlays()
    for kind in ("bias", "drift", "spike", "periodic"):
        own = signature(kind, noise + added[kind])
        assert own > signature(kind, noise) + 0.3, kind  # the fault's own pattern is what it scores
        # a noise burst, the commonest untrained kind, scores no more than healthy noise does
        assert signature(kind, noise + added["noise_burst"]) < own / 2, kind
    assert signature("periodic", noise + added["intermittent"]) < signature(
        "periodic", noise + added["periodic"]
    )
    assert np.isnan(signature("stuck", noise)) and np.isnan(signature("bias", noise[:8]))


def test_an_event_whose_residual_lacks_its_types_signature_is_unknown():
    p = np.zeros(40)
    p[10:30] = 0.9  # the event: samples 190 to 300
    rules = monitor().model_copy(update={"signature_floors": {"periodic": 0.3}})
    calibration = rules.sensors["N1"]
    base = track(p, kind="periodic")
    noise = np.random.default_rng(9).standard_normal(base.reading.size)
    event = (np.arange(noise.size) >= 190) & (np.arange(noise.size) < 300)
    tone = 4.0 * np.sin(2 * np.pi * 2.0 * np.arange(noise.size) / 40.0)
    for added, told in ((tone, "periodic"), (4.0 * noise[::-1], "unknown")):
        residual = noise + np.where(event, added, 0.0)
        told_as = replace(base, residual=residual)
        assert sensor_events(told_as, SPAN, calibration, rules)["kind"].tolist() == [told]
    # a type without a floor is never unknown by its signature
    assert sensor_events(track(p, kind="bias"), SPAN, calibration, rules)["kind"].tolist() == ["bias"]


def labelled_bias():
    """One validation recording (`validation`) with its N1 bias labelled, the fault mask and noise of a
    residual to give it, and `calibrated(residual, labels, **param changes)`: the monitor calibrated on
    that residual and its window events."""
    tracks, labels = validation(np.random.default_rng(10), spikes=0)
    fault = labels["N1"] != NORMAL
    noise = np.random.default_rng(11).standard_normal(fault.size)
    t, ranges = tracks["N1"], dict.fromkeys(SENSORS, SPAN)

    def calibrated(residual: np.ndarray, labelled: dict = labels, **changes) -> tuple[Monitor, pd.DataFrame]:
        typed = replace(t, residual=residual)
        rules = MonitorParams(thresholds=[0.99], unknown_rate=0.05, signature_events=6)
        monitor = calibrate(
            [dict.fromkeys(SENSORS, typed)], [labelled], ranges, rules.model_copy(update=changes), 40.0
        )
        return monitor, window_events(typed, bare(0.99), monitor.model_copy(update={"causal": False}))

    return labels, fault, noise, calibrated


def test_a_types_signature_floor_is_the_weaker_of_its_own_events_and_of_healthy_running():
    labels, fault, noise, calibrated = labelled_bias()

    def floors(healthy_level: float, fault_level: float, **changes) -> tuple[dict, float]:
        monitor, events = calibrated(noise + np.where(fault, fault_level, healthy_level), **changes)
        (event,) = events.itertuples(index=False)
        return monitor.signature_floors, event.signature

    # a clean level where the bias is labelled, none elsewhere: healthy running is what bounds it
    clear, strong = floors(0.0, 3.0)
    assert 0.0 < clear["bias"] < 0.05 < strong
    # healthy running sits off by more than the bias events do (an aged engine): their own level bounds it
    offset, weak = floors(3.0, 1.0)
    assert offset == {"bias": pytest.approx(weak)}  # the lowest of six events, all alike
    assert floors(0.0, 3.0, signature_events=7)[0] == {}  # six correctly typed events are too few
    drift = {s: np.where(labels[s] == NORMAL, NORMAL, "drift") for s in SENSORS}  # called bias: not typed
    assert calibrated(noise + np.where(fault, 3.0, 0.0), drift)[0].signature_floors == {}


def one_wandering_sensor():
    """Validation tracks whose labelled bias is a step of 6 on white noise, P31's healthy residual also
    wandering (a random walk), and `calibrated(white=False, **param changes)` on them (white: P31 too)."""
    labels, fault, noise, _ = labelled_bias()
    tracks, _ = validation(np.random.default_rng(10), spikes=0)
    walk = np.cumsum(np.random.default_rng(12).standard_normal(fault.size)) * 0.2
    bias = np.where(fault, 6.0, 0.0)
    rules = MonitorParams(thresholds=[0.99], unknown_rate=0.05, signature_events=5)  # P31's is a drift

    def calibrated(white: bool = False, **changes) -> Monitor:
        residuals = {s: noise + bias + (walk if s == "P31" and not white else 0.0) for s in SENSORS}
        typed = {s: replace(tracks["N1"], residual=residuals[s]) for s in SENSORS}
        ranges = dict.fromkeys(SENSORS, SPAN)
        return calibrate([typed], [labels], ranges, rules.model_copy(update=changes), 40.0)

    return replace(tracks["N1"], residual=noise + bias), calibrated


def test_a_sensor_whose_healthy_running_departs_further_than_the_pool_gets_higher_departure_floors():
    """A sensor whose healthy residual wanders (a random walk beside the noise) departs by more in healthy
    running than one whose residual is white: its floor is above the pooled one, the quiet one's at it."""
    quiet_track, calibrated = one_wandering_sensor()
    pooled, own = calibrated(departure_per_sensor=False), calibrated()
    white = calibrated(white=True)
    assert all(not c.departure_floors for c in pooled.sensors.values())
    assert own.departure_floors == pytest.approx(pooled.departure_floors)
    quiet, wandering = own.sensors["N2"].departure_floors["bias"], own.sensors["P31"].departure_floors["bias"]
    assert quiet == pooled.departure_floors["bias"] < wandering
    # white noise alone departs by less than the pool (a sixth of it wanders): N2's own floor is lower
    assert white.sensors["N2"].departure_floors["bias"] < quiet
    # an event between the two floors is dropped where the sensor's own floor is higher, kept where lower
    whole = own.model_copy(update={"causal": False})  # every window event, judged by `departed` below
    (event,) = window_events(quiet_track, bare(0.99), whole).itertuples(index=False)
    between = pd.DataFrame([event._asdict() | {"departure": (quiet + wandering) / 2}])
    assert departed(between, own.sensors["N2"], own).tolist() == [True]
    assert departed(between, own.sensors["P31"], own).tolist() == [False]
    assert departed(between, pooled.sensors["P31"], pooled).tolist() == [
        (quiet + wandering) / 2 >= pooled.departure_floors["bias"]
    ]


def test_a_causal_monitors_floors_hold_healthy_running_at_every_look_it_takes():
    """A causal monitor judges an event at many lengths from its onset: healthy running judged at each
    departs and moves further at its worst than at one, so its floors, for events as long, are higher."""
    tracks, _ = validation(np.random.default_rng(10), spikes=0)  # the residual white noise
    noisy = [tracks]
    clean = [dict.fromkeys(SENSORS, np.ones(tracks["N1"].reading.size, bool))]
    typed = pd.DataFrame({"start": [0], "end": [800], "departure": [5.0]})  # events 20 s long
    causal, whole = MonitorParams(), MonitorParams(causal=False)
    for kind in ("bias", "drift"):
        assert (
            departure_floor(kind, typed, noisy, clean, causal)[0]
            > departure_floor(kind, typed, noisy, clean, whole)[0]
        )
    assert min(spread_floors(noisy, clean, 800, causal).values()) > max(
        spread_floors(noisy, clean, 800, whole).values()
    )
    rules = MonitorParams(raise_windows=3)
    assert looked_at(1000, 40, rules) == list(range(120, 1001, 40))  # from the raise, every stride
    long = looked_at(120 + 300 * 40, 40, rules)
    assert long[63:] == [120 + j * 40 for j in (63, 64, 128, 256)]  # then at doubling gaps
    assert looked_at(1000, 40, rules.model_copy(update={"causal": False})) == [1000]


def test_each_sensors_unknown_spread_is_healthy_runnings_raised_where_the_sensor_moves_more():
    _, calibrated = one_wandering_sensor()
    spreads = {s: c.unknown_spread for s, c in calibrated().sensors.items()}
    assert 1.0 < spreads["N2"] == spreads["N1"] < spreads["P31"]  # white noise's own is below the pool's
    assert calibrated(white=True).sensors["N2"].unknown_spread < spreads["N2"]
    assert {c.unknown_spread for c in calibrated(unknown_spread=False).sensors.values()} == {0.0}


def test_an_unknown_whose_residual_moves_no_more_than_healthy_running_raises_no_alarm():
    p = np.zeros(40)
    p[10:30] = 0.9  # the event: samples 190 to 300, its windows on periodic
    rules = monitor().model_copy(update={"signature_floors": {"periodic": 0.3}})
    calibration = rules.sensors["N1"].model_copy(update={"unknown_spread": 2.0})
    base = track(p, kind="periodic")
    noise = np.random.default_rng(9).standard_normal(base.reading.size)
    event = (np.arange(noise.size) >= 190) & (np.arange(noise.size) < 300)
    tone = 4.0 * np.sin(2 * np.pi * 2.0 * np.arange(noise.size) / 40.0)
    burst, quiet, periodic = (
        replace(base, residual=noise + np.where(event, a, 0.0)) for a in (4.0 * noise[::-1], 0.0, tone)
    )
    assert sensor_events(burst, SPAN, calibration, rules)["kind"].tolist() == ["unknown"]
    assert sensor_events(quiet, SPAN, calibration, rules).empty  # no tone, and no more than noise
    assert sensor_events(quiet, SPAN, rules.sensors["N1"], rules)["kind"].tolist() == ["unknown"]  # no rule
    # a typed event is its type's rules' to judge, not this one's, however little it moves
    strict = calibration.model_copy(update={"unknown_spread": 100.0})
    assert sensor_events(periodic, SPAN, strict, rules)["kind"].tolist() == ["periodic"]


def torn_then_sure(torn: slice, sure: slice, windows: int) -> SensorTrack:
    """Windows over the threshold (0.9) in `torn` and `sure`: in `torn` spread evenly over the seven fault
    classes, in `sure` all on periodic; the residual unit noise, which moves no more than healthy running."""
    p = np.zeros(windows)
    p[torn], p[sure] = 0.9, 0.9
    t = track(p, kind="periodic")
    t.probabilities[torn, : len(CLASSES) - 1] = 0.9 / (len(CLASSES) - 1)
    return t


def test_a_causal_monitor_raises_an_alarm_once_its_course_so_far_passes_the_rules_and_looks_at_doubling_gaps():
    """Torn windows first (share 1/7: unknown, and the residual does not move), then sure ones: the course
    so far is periodic once 143 sure windows are in (window 352). The monitor looks at every window for
    EVERY_LOOK (64) after the raise (window 12), then at doubling gaps: it is told at window 12 + 512."""
    t = torn_then_sure(slice(10, 210), slice(210, 610), 620)
    rules = monitor().model_copy(update={"causal": True})
    calibration = rules.sensors["N1"].model_copy(update={"unknown_below": 0.5, "unknown_spread": 3.0})
    (event,) = sensor_events(t, SPAN, calibration, rules).itertuples(index=False)
    assert event.kind == "periodic" and event.start == t.ends[10] - STRIDE
    assert event.known == t.ends[12 + 512] - 1 > t.ends[352] - 1
    hindsight = rules.model_copy(update={"causal": False})  # the whole course judged, dated at the raise
    (event,) = sensor_events(t, SPAN, calibration, hindsight).itertuples(index=False)
    assert event.kind == "periodic" and event.known == t.ends[12] - 1


def test_an_alarm_a_causal_monitor_raised_stands_though_its_whole_course_would_have_raised_none():
    """Sure windows first (periodic, share 1), then torn ones: the whole course is unknown (share 0.31)
    and does not move the residual, so judged whole it raises nothing; an operator saw it raised at
    the third window, and it is reported, as the whole course types it."""
    t = torn_then_sure(slice(20, 60), slice(10, 20), 70)
    rules = monitor().model_copy(update={"causal": True})
    calibration = rules.sensors["N1"].model_copy(update={"unknown_below": 0.5, "unknown_spread": 3.0})
    (event,) = sensor_events(t, SPAN, calibration, rules).itertuples(index=False)
    assert (event.kind, event.known) == ("unknown", t.ends[12] - 1)
    assert sensor_events(t, SPAN, calibration, rules.model_copy(update={"causal": False})).empty


def test_what_a_causal_monitor_knows_at_any_sample_is_what_the_recording_up_to_it_says():
    """At every cut, the alarms the recording up to it raises are the whole recording's alarms known by
    then, their onsets and raises the same, and no event ends before it is known: the batch run dates
    no alarm before a live monitor has it. Cases: a type told late (the unknown rule), an alarm the whole
    course would drop, a drift that departs from its floor some windows after the raise, spikes (one
    whose neighbours have not all come is none yet), a spike while a window alarm stands (past the
    event's end as the cut knows it, inside it as the whole course has it: part of the alarm either
    way), an event a loop sensor's fault masks (known once it is seen to run on past the masking), a
    spike told before the windows' alarm it falls in (the alarm is the spike's, at its onset), and a
    spike just before the reading freezes (the freeze is not yet known when the spike is), two spikes
    395 samples apart (the second, known after the first's alarm cleared, is an alarm of its own). Each alarm
    clears where the whole recording has it clear, once the cut has come that far (until then it
    stands to the cut), and a spike known only after the alarm it fell in has cleared is an alarm of its
    own."""
    causal = monitor().model_copy(update={"causal": True})
    torn = causal.sensors["N1"].model_copy(update={"unknown_below": 0.5, "unknown_spread": 3.0})
    p, noise = level_alarm(5)
    ramp = noise + np.clip(np.arange(noise.size) - LEVEL_ONSET, 0, None) * 0.05
    spiky = np.random.default_rng(21).normal(500.0, 5.0, 3000)
    spiky[[1000, 1250, 2500]] += 75.0
    spikes, spiked, spike_rules = spiking(spiky)
    spike_rules = spike_rules.model_copy(update={"causal": True})

    def spiked_alarm(after_onset: int) -> tuple[SensorTrack, SensorCalibration, Monitor, None]:
        """The windows' level alarm (raised at 419, clearing at 559) with a spike `after_onset` samples
        after its onset: the cut test's case."""
        reading = 500.0 + 5.0 * noise
        reading[LEVEL_ONSET + after_onset] += 75.0
        t, calibration, _ = spiking(reading)
        return replace(t, probabilities=track(p).probabilities), calibration, spike_rules, None

    freezing = np.random.default_rng(22).normal(500.0, 5.0, 3000)
    freezing[1000] += 75.0  # known at 1013; the reading freezes from 1007, stuck once known at 1026
    freezing[1007:1100] = freezing[1007]
    freezing, freezing_spike, _ = spiking(freezing)
    long, _ = level_alarm(6, windows=25)
    late = np.random.default_rng(23).normal(500.0, 5.0, 3000)
    late[[1000, 1395]] += 75.0  # the second known (1408) after the first's alarm clears (1400)
    late, late_spike, _ = spiking(late)
    masking = np.zeros(len(noise), bool)
    masking[LEVEL_ONSET - 40 : LEVEL_ONSET + 90] = True  # the onset (390) inside, its end (480) too
    cases = {
        "late": (torn_then_sure(slice(10, 210), slice(210, 610), 620), torn, causal, None),
        "withdrawn": (torn_then_sure(slice(20, 60), slice(10, 20), 70), torn, causal, None),
        "departs": (
            replace(track(p, kind="drift"), residual=ramp),
            causal.sensors["N1"],
            causal.model_copy(update={"departure_floors": {"drift": 4.0}, "gain_prior": 0.5}),
            None,
        ),
        "spikes": (spikes, spiked, spike_rules, None),
        "standing": spiked_alarm(35),  # the spike at 425, known at 438, while the alarm stands
        "masked": (track(long), causal.sensors["N1"], causal, masking),
        "spike first": spiked_alarm(10),  # a spike known (413) before the windows raise their alarm
        "then frozen": (freezing, freezing_spike, spike_rules, None),
        "late in the gap": (late, late_spike, spike_rules, None),
        "after the clear": spiked_alarm(164),  # 5 samples before the alarm clears (559), known at 567
    }

    def told(t: SensorTrack, calibration: SensorCalibration, rules: Monitor, mask: np.ndarray | None) -> list:
        events = sensor_events(t, SPAN, calibration, rules, None if mask is None else mask[: len(t.reading)])
        assert (events["end"] > events["known"]).all()
        assert (events["clears"] > events["known"]).all() and (events["clears"] <= len(t.reading)).all()
        return [(e.start, e.known, e.clears) for e in events.itertuples()]

    def live_as_batch(t: SensorTrack, calibration: SensorCalibration, rules: Monitor, mask=None) -> bool:
        whole = told(t, calibration, rules, mask)
        # evenly over the recording, and about each alarm's raise and clear (at its sample, the cut has it)
        near = np.array([e[i] + d for e in whole for i in (1, 2) for d in (0, 1, 2)], int)
        cuts = np.r_[np.linspace(t.ends[0], len(t.reading), 30).astype(int), near[near <= len(t.reading)]]
        return all(
            told(t.upto(at), calibration, rules, mask)
            == [(start, known, min(clears, at)) for start, known, clears in whole if known < at]
            for at in cuts
        )

    def raised(*case) -> list:
        return [(start, known) for start, known, _ in told(*case)]

    for name, (t, calibration, rules, mask) in cases.items():
        assert told(t, calibration, rules, mask), name  # each case raises an alarm
        assert live_as_batch(t, calibration, rules, mask), name
    (drift,) = sensor_events(*cases["departs"][:1], SPAN, *cases["departs"][1:3]).itertuples()
    assert drift.kind == "drift" and drift.known > LEVEL_ONSET + 3 * STRIDE  # told after its raise
    assert raised(*cases["standing"]) == [(LEVEL_ONSET, LEVEL_ONSET + 29)]  # one alarm: the spike is in it
    # the spike told first is the alarm, its onset the spike's; the spike before the freeze stands
    assert raised(*cases["spike first"]) == [(LEVEL_ONSET + 10, LEVEL_ONSET + 23)]
    assert raised(*cases["then frozen"]) == [(1000, 1013), (1007, 1026)]
    # masked to 480: seen past it with the window that starts at 480, known at its end
    assert raised(*cases["masked"]) == [(480, 480 + WINDOW - 1)]
    assert raised(*cases["late in the gap"]) == [(1000, 1013), (1395, 1408)]  # two alarms
    # the windows' alarm clears at the end of the clear_windows-th quiet window after its last (the
    # 45th): the spike in it, told after that, is an alarm of its own
    (_, _, clears), spike = told(*cases["after the clear"])
    assert clears == (44 + causal.clear_windows) * STRIDE + WINDOW - 1 == LEVEL_ONSET + 169
    assert spike[:2] == (LEVEL_ONSET + 164, LEVEL_ONSET + 177)
    hindsight = causal.model_copy(update={"causal": False})
    assert not live_as_batch(cases["withdrawn"][0], torn, hindsight)  # judged whole, it drops what was raised
    assert not live_as_batch(cases["masked"][0], causal.sensors["N1"], hindsight, masking)  # dated at 480


def test_a_monitor_is_causal_when_calibrated_from_the_params_and_one_saved_before_it_is_not():
    tracks, healthy = validation(np.random.default_rng(4), spikes=0)
    calibrated = calibrate([tracks], [healthy], dict.fromkeys(SENSORS, SPAN), MonitorParams(), 40.0)
    assert calibrated.causal
    saved_before = calibrated.model_dump(exclude={"causal"})
    assert not Monitor.model_validate(saved_before).causal


LEVEL_ONSET = 30 * STRIDE + WINDOW - STRIDE  # the onset of an alarm whose first window is the 30th


def level_alarm(seed: int, windows: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """Fault probabilities over the threshold from the 30th window on, for `windows` windows (onset
    LEVEL_ONSET), and unit noise for a residual as long as their track."""
    p = np.zeros(60)
    p[30 : 30 + windows] = 0.9
    return p, np.random.default_rng(seed).standard_normal(track(p).reading.size)


def test_an_offset_that_was_there_before_the_onset_raises_no_alarm_but_a_step_at_it_does():
    p, noise = level_alarm(3)
    base = track(p)
    onset = LEVEL_ONSET

    def events(residual: np.ndarray, rules: Monitor, kind: str = "bias") -> pd.DataFrame:
        windows = track(p, kind=kind)
        t = replace(windows, reading=base.reading, residual=residual)
        return sensor_events(t, SPAN, rules.sensors["N1"], rules)

    rules = monitor().model_copy(update={"departure_floors": {"bias": 1.0, "drift": 1.0}})
    aged = noise + 3.0  # off by three spreads all along: an engine older than the predictor knows
    stepped = noise + np.where(np.arange(noise.size) >= onset, 3.0, 0.0)  # a bias from its onset
    assert events(aged, rules).empty and events(aged, rules, kind="drift").empty
    (kept,) = events(stepped, rules).itertuples(index=False)
    assert kept.kind == "bias" and kept.departure > 2.0
    assert len(events(aged, monitor())) == 1  # without a floor the offset is an alarm
    assert len(events(aged, rules, kind="spike")) == 1  # a spike adds no level: never held to one
    with pytest.raises(ValueError, match="no change of level"):
        Monitor.model_validate(monitor().model_dump() | {"departure_floors": {"spike": 1.0}})


def test_a_residual_that_follows_the_operating_point_raises_no_alarm_but_a_bias_does_where_it_moves():
    p, noise = level_alarm(4)
    windows, onset, at = track(p), LEVEL_ONSET, np.arange(noise.size)

    def events(residual: np.ndarray, prediction: np.ndarray, gain_prior: float = 0.5) -> pd.DataFrame:
        rules = monitor().model_copy(update={"departure_floors": {"bias": 1.0}, "gain_prior": gain_prior})
        t = replace(windows, residual=residual, prediction=prediction)
        return sensor_events(t, SPAN, rules.sensors["N1"], rules)

    throttle = np.where(at >= onset - 30, 6.0, 0.0)  # the operating point moves inside the window before
    engine = noise + 0.5 * throttle  # an engine whose gain is half as large again as the model's
    assert events(engine, throttle).empty
    assert len(events(engine, throttle, gain_prior=0.0)) == 1  # the level held: the move is an alarm
    # a bias at its onset, the operating point moving after it, or not at all: both told
    bias = noise + np.where(at >= onset, 3.0, 0.0)
    for prediction in (np.where(at >= onset + 10, 6.0, 0.0), np.zeros(noise.size)):
        (kept,) = events(bias, prediction).itertuples(index=False)
        assert kept.kind == "bias" and kept.departure > 2.0


def test_a_drift_told_late_departs_by_its_ramp_though_it_hardly_steps_at_its_onset():
    p, noise = level_alarm(6)
    at = np.arange(noise.size)
    ramp = noise + np.clip(at - (LEVEL_ONSET - 60), 0, None) * 0.05  # ramping 60 samples before the onset
    rules = monitor().model_copy(update={"departure_floors": {"bias": 3.0, "drift": 3.0}, "gain_prior": 0.5})

    def events(residual: np.ndarray, kind: str) -> pd.DataFrame:
        return sensor_events(
            replace(track(p, kind=kind), residual=residual), SPAN, rules.sensors["N1"], rules
        )

    (kept,) = events(ramp, "drift").itertuples(index=False)
    assert kept.kind == "drift" and kept.departure > 3.0
    assert events(noise, "drift").empty  # no ramp, no drift
    # as a step at the onset the same ramp departs by less than the floor: the window before ramped too
    assert events(ramp, "bias").empty


def test_a_residual_that_follows_a_throttle_ramp_is_no_drift_once_the_operating_point_is_fitted_first():
    p, noise = level_alarm(8)
    at = np.arange(noise.size)
    throttle = np.clip(at - (LEVEL_ONSET - WINDOW), 0, None) * 0.05  # a ramp over the window before and on
    engine = noise + 0.4 * throttle  # a gain 0.4 off the model's, within the prior
    drift = noise + np.clip(at - (LEVEL_ONSET - 60), 0, None) * 0.05  # a drift at a steady operating point

    def events(residual: np.ndarray, prediction: np.ndarray, first: bool) -> pd.DataFrame:
        rules = monitor().model_copy(
            update={"departure_floors": {"drift": 2.0}, "gain_prior": 0.5, "operating_point_first": first}
        )
        t = replace(track(p, kind="drift"), residual=residual, prediction=prediction)
        return sensor_events(t, SPAN, rules.sensors["N1"], rules)

    assert len(events(engine, throttle, first=False)) == 1  # fitted together, the ramp reads as a drift
    assert events(engine, throttle, first=True).empty
    (kept,) = events(drift, np.zeros(noise.size), first=True).itertuples(index=False)
    assert kept.kind == "drift" and kept.departure > 3.0


def test_the_onset_tells_a_bias_from_a_drift_whichever_the_windows_voted_for():
    p, noise = level_alarm(7)
    at = np.arange(noise.size)
    step = noise + np.where(at >= LEVEL_ONSET, 3.0, 0.0)
    ramp = noise + np.clip(at - (LEVEL_ONSET - 60), 0, None) * 0.05
    rules = monitor().model_copy(update={"gain_prior": 0.5, "level_by_shape": True})
    for voted in ("bias", "drift"):
        t = track(p, kind=voted)
        for residual, told in ((step, "bias"), (ramp, "drift")):
            (event,) = window_events(replace(t, residual=residual), bare(0.5), rules).itertuples(index=False)
            assert event.kind == told and event.confidence == pytest.approx(0.9) and event.share == 1.0
        # by the windows' vote where the monitor does not look at the shape
        assert window_events(replace(t, residual=ramp), bare(0.5), monitor()).iloc[0]["kind"] == voted


def test_a_short_alarm_lasts_until_it_was_raised_and_its_departure_is_taken_over_that():
    p, noise = level_alarm(5, windows=3)  # raised at the third window, then cleared
    windows, onset = track(p), LEVEL_ONSET
    (event,) = window_events(replace(windows, residual=noise), bare(0.5), monitor()).itertuples(index=False)
    assert event.start == onset and event.known == onset + 3 * STRIDE - 1 and event.end == event.known + 1
    seen = noise[onset : event.known + 1]
    before = noise[onset - WINDOW : onset]
    assert event.departure == pytest.approx(abs(seen.mean() - before.mean()) / before.std())


def test_a_level_types_departure_floor_is_set_by_healthy_running_however_weak_its_events():
    _, fault, noise, calibrated = labelled_bias()

    def floors(fault_level: float, offset: float = 0.0, **changes) -> tuple[dict, float]:
        monitor, events = calibrated(noise + offset + np.where(fault, fault_level, 0.0), **changes)
        (event,) = events.itertuples(index=False)
        return monitor.departure_floors, event.departure

    strong, step = floors(3.0)
    assert 0.0 < strong["bias"] < step  # healthy running bounds it, far under the step
    # a step no larger than noise (which no shape tells from a ramp, so typed by the windows' vote here):
    # the floor stays where healthy running puts it, above the step, which then raises no alarm
    weak, small = floors(0.05, level_by_shape=False)
    assert small < weak["bias"] and weak == pytest.approx(strong)
    assert floors(3.0, offset=5.0)[0] == pytest.approx(strong)  # an offset everywhere changes nothing
    assert floors(3.0, signature_events=7)[0] == {}  # six correctly typed events are too few


RULE = SpikeRule(median_samples=7, guard_samples=10, guard=2.0, lone=0.4, gap_samples=400)


def spiking(reading: np.ndarray) -> tuple[SensorTrack, SensorCalibration, Monitor]:
    """A track of `reading` with its windows all quiet, and a spike path scaled on its healthy noise."""
    quiet = track(np.zeros((len(reading) - WINDOW) // STRIDE + 1))
    t = replace(quiet, reading=reading, residual=(reading - 500.0) / 5.0, prediction=np.zeros(len(reading)))
    noise = np.random.default_rng(20).standard_normal(20_000)
    scale = float(np.median(spike_deviation(noise, RULE)))
    calibration = monitor().sensors["N1"].model_copy(update={"spike_scale": scale, "spike_threshold": 12.0})
    return t, calibration, monitor().model_copy(update={"spike": RULE})


def test_the_spike_deviation_of_several_residuals_at_once_is_each_ones_alone_bit_for_bit():
    residuals = np.random.default_rng(19).standard_normal((400, 3))
    residuals[[0, 200, 399], 1] = 9.0  # spikes at both ends and inside: the padding and the window alike
    together = spike_deviation(residuals, RULE)
    for j in range(3):
        np.testing.assert_array_equal(together[:, j], spike_deviation(residuals[:, j], RULE))


def test_a_lone_large_sample_is_a_spike_known_once_the_neighbours_after_it_are_in():
    reading = np.random.default_rng(21).normal(500.0, 5.0, 3000)
    for at in (1000, 1250, 1390, 2500):  # 2500: more than 400 samples after the last, a new event
        reading[at] += 5.0 * 15  # 15 noise sds: far beyond the threshold of 12 median deviations (~5 sds)
    t, calibration, rules = spiking(reading)
    events = spike_events(t, calibration, rules)
    assert events[["kind", "start", "end", "known"]].values.tolist() == [
        ["spike", 1000, 1391, 1010],
        ["spike", 2500, 2511, 2510],  # a lone spike's event lasts until it was known
    ]
    causal = spike_events(t, calibration, rules.model_copy(update={"causal": True}))
    assert causal["known"].tolist() == [1013, 2513]  # and the running median of the last neighbour's
    assert spike_events(t, calibration, monitor()).empty  # a monitor without the spike path: none
    assert spike_events(t, calibration.model_copy(update={"spike_scale": 0.0}), rules).empty


def test_a_tone_a_noise_burst_a_step_and_a_dropout_are_no_spikes():
    rng = np.random.default_rng(22)
    residual = rng.standard_normal(8000)
    time = np.arange(8000) / 40.0
    residual[1000:2000] += 20.0 * np.sin(2 * np.pi * 10.0 * time[1000:2000])  # 10 Hz: 4 samples a cycle
    residual[3000:4000] += 10.0 * rng.standard_normal(1000)
    residual[5000:] += 30.0  # a step
    residual[6000:6008] -= 30.0  # a dropout of 8 samples (0.2 s)
    residual[6500:7000] += 40.0 * np.sin(2 * np.pi * 3.25 * time[6500:7000])  # smooth: the median follows it
    t, calibration, rules = spiking(500.0 + 5.0 * residual)
    assert spike_events(t, calibration, rules).empty
    # but where it peaks the median cuts the corner: the samples beside the peak deviate almost as much
    anywhere = rules.model_copy(update={"spike": RULE.model_copy(update={"lone": 1.0})})
    assert (spike_events(t, calibration, anywhere)["start"] >= 6500).all()
    assert len(spike_events(t, calibration, anywhere)) == 1
    residual[7500] += 20.0  # but a spike among them is one
    t, _, _ = spiking(500.0 + 5.0 * residual)
    assert spike_events(t, calibration, rules)["start"].tolist() == [7500]


def test_the_deviation_a_reading_leaves_where_it_jumps_to_a_range_end_is_the_circuit_fault_not_a_spike():
    reading = np.random.default_rng(23).normal(500.0, 5.0, 3000)
    reading[1003] += 100.0  # a lone deviation just before the reading is pinned
    reading[1005:1100] = SPAN.min
    t, calibration, rules = spiking(reading)
    assert spike_events(t, calibration, rules)["start"].tolist() == [1003]
    events = sensor_events(t, SPAN, calibration, rules)
    assert events[["kind", "start", "known"]].values.tolist() == [["short_circuit", 1005, 1007]]


def test_a_window_event_between_two_bursts_of_spikes_joins_them_into_one_alarm_told_at_the_first():
    p = np.zeros(60)
    p[20:50] = 0.95  # the window event: samples 290 to 500, known at 319
    reading = np.random.default_rng(24).normal(500.0, 5.0, 59 * STRIDE + WINDOW)
    reading[[300, 480, 650]] += 100.0
    t, calibration, rules = spiking(reading)
    t = replace(t, probabilities=track(p, kind="bias").probabilities)
    rules = rules.model_copy(update={"spike": RULE.model_copy(update={"gap_samples": 100})})
    assert len(spike_events(t, calibration, rules)) == 3  # 180 and 170 samples apart: three bursts
    events = sensor_events(t, SPAN, calibration, rules)
    assert events[["kind", "start", "end", "known"]].values.tolist() == [
        ["spike", 290, 500, 310],  # the windows' event joins the first two, told at the first spike
        ["spike", 650, 661, 660],  # beyond it, on its own
    ]
    reading[300] -= 100.0  # the first spike after the windows' alarm (319): they typed it first
    t = replace(t, reading=reading, residual=(reading - 500.0) / 5.0)
    events = sensor_events(t, SPAN, calibration, rules)
    assert events[["kind", "start", "end", "known"]].values.tolist()[0] == ["bias", 290, 500, 319]


def test_a_sensor_in_alarm_raises_no_second_one_until_it_clears_but_a_pinned_reading_is_its_own():
    """Windows over the threshold 10-19 (the event 190-200; two quiet windows clear it at 309): a spike
    at 250, past the event's end but while its alarm stands, is part of it; one at 330, after it
    cleared, is an alarm of its own, as is a reading pinned at 270-299 while it stands (certain)."""
    p = np.zeros(40)
    p[10:20] = 0.95
    reading = np.random.default_rng(25).normal(500.0, 5.0, 39 * STRIDE + WINDOW)
    reading[[250, 330]] += 100.0
    t, calibration, rules = spiking(reading)
    spikes = RULE.model_copy(update={"gap_samples": 50})
    rules = rules.model_copy(update={"spike": spikes, "causal": True})
    t = replace(t, probabilities=track(p).probabilities)

    def told(rules: Monitor) -> list:
        return sensor_events(t, SPAN, calibration, rules)[["kind", "start", "known"]].values.tolist()

    assert told(rules) == [["bias", 190, 219], ["spike", 330, 343]]
    # judged whole (monitors before it): the event reached to its end, and the spike at 250 was an alarm
    assert len(told(rules.model_copy(update={"causal": False}))) == 3
    reading[270:300] = SPAN.min
    t = replace(t, reading=reading, residual=(reading - 500.0) / 5.0)
    assert told(rules) == [["bias", 190, 219], ["short_circuit", 270, 272], ["spike", 330, 343]]


def test_the_spike_threshold_extrapolates_the_exponential_tail_beyond_the_data():
    values = np.random.default_rng(25).exponential(1.0, 200_000)
    threshold = tail_threshold(values, tail=0.01, rate=1e-9)
    assert threshold == pytest.approx(-np.log(1e-9), rel=0.03)  # where an exponential is passed 1e-9
    assert threshold > values.max()  # beyond what 200,000 samples reach
    assert tail_threshold(values, tail=0.01, rate=0.5) == pytest.approx(np.quantile(values, 0.99))


def test_calibration_scales_each_sensors_spike_path_on_its_healthy_running():
    tracks, healthy = validation(np.random.default_rng(26), spikes=0)
    params = MonitorParams(thresholds=[0.99])
    ranges = dict.fromkeys(SENSORS, SPAN)
    louder = tracks["N1"]
    tracks = tracks | {"P6": replace(louder, residual=3.0 * louder.residual)}
    chosen = calibrate([tracks], [healthy], ranges, params, 40.0)
    n1, p6 = chosen.sensors["N1"], chosen.sensors["P6"]
    assert p6.spike_scale == pytest.approx(3.0 * n1.spike_scale)  # in the sensor's own noise
    assert n1.spike_threshold == pytest.approx(p6.spike_threshold)
    deviation = spike_deviation(louder.residual, chosen.spike) / n1.spike_scale
    assert n1.spike_threshold > deviation.max()  # an hour of healthy noise: no spike
    assert chosen.spike.gap_samples == 400
    off = calibrate(
        [tracks], [healthy], ranges, params.model_copy(update={"spike": SpikeParams(budget=0.0)}), 40.0
    )
    assert off.spike is None and off.sensors["N1"].spike_scale == 0.0


def test_the_spike_scale_follows_the_operating_point_where_the_noise_grows_with_the_reading():
    tracks, healthy = validation(np.random.default_rng(28), spikes=0)
    level = np.linspace(-1.0, 1.0, len(tracks["N1"].residual))  # the throttle swept over the hour
    noise = np.random.default_rng(29).standard_normal(len(level)) * (2.0 + 1.5 * level)  # sd 0.5 to 3.5
    tracks = tracks | {"P31": replace(tracks["N1"], residual=noise, prediction=level)}
    params, ranges = MonitorParams(thresholds=[0.99]), dict.fromkeys(SENSORS, SPAN)
    chosen = calibrate([tracks], [healthy], ranges, params, 40.0)
    p31 = chosen.sensors["P31"]
    assert len(p31.spike_levels) == 8 and chosen.sensors["N1"].spike_levels == []  # N1's prediction is flat
    low, high = spike_scale_at(p31, np.array([-0.8, 0.8]))
    assert high / low == pytest.approx((2.0 + 1.2) / (2.0 - 1.2), rel=0.1)
    one = calibrate(
        [tracks], [healthy], ranges, params.model_copy(update={"spike": SpikeParams(levels=1)}), 40.0
    )
    assert one.sensors["P31"].spike_levels == [] and one.sensors["P31"].spike_scale == p31.spike_scale
    # at the bottom of the throttle a spike of 12 noise sds: seen in the scale there, not in one for all
    bottom = np.random.default_rng(30).standard_normal(4000) * 0.5
    bottom[2000] += 6.0
    t = replace(tracks["P31"], residual=bottom, prediction=np.full(4000, -0.9), reading=bottom)
    assert spike_samples(t, p31, chosen).tolist() == [2000]
    assert spike_samples(t, one.sensors["P31"], one).size == 0
    louder = np.random.default_rng(31).standard_normal(4000) * 3.5
    louder[2000] += 6.0  # the same sample at the top of the throttle, in its noise there
    assert spike_samples(replace(t, residual=louder, prediction=np.full(4000, 0.9)), p31, chosen).size == 0


def test_a_live_monitor_reads_a_spike_in_the_scale_at_its_operating_point_as_the_batch_run_does():
    n, level = 6000, np.linspace(-1.0, 1.0, 6000)
    residual = np.random.default_rng(32).standard_normal(n) * (2.0 + 1.5 * level)
    residual[[900, 5100]] += 8.0  # 14 noise sds at the bottom; 2.3 at the top, no spike there
    scale = float(np.median(spike_deviation(residual, RULE)))
    curve = {"spike_levels": [-1.0, 1.0], "spike_scales": [0.25 * scale, 1.75 * scale]}
    p31 = bare().model_copy(update={"spike_scale": scale, "spike_threshold": 12.0} | curve)
    rules = monitor().model_copy(
        update={"spike": RULE, "causal": True, "sensors": monitor().sensors | {"P31": p31}}
    )
    empty = (np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, len(CLASSES))))
    reading = np.full(n, 500.0) + np.arange(n) % 7  # away from the range's ends, never frozen
    tracks = {s: SensorTrack(*empty, reading, np.zeros(n), np.zeros(n)) for s in SENSORS}
    tracks["P31"] = SensorTrack(*empty, reading, residual, level)
    ranges = dict.fromkeys(SENSORS, SPAN)
    batch = recording_events(tracks, ranges, rules)["P31"]
    assert batch[["kind", "start"]].values.tolist() == [["spike", 900]]
    live, raised = LiveMonitor(rules, ranges, WINDOW, STRIDE), []
    columns = {
        c: np.column_stack([getattr(tracks[s], c) for s in SENSORS])
        for c in ("reading", "residual", "prediction")
    }
    for a in range(0, n, 40):
        rows = slice(a, a + 40)
        alarms, _ = live.feed(
            np.arange(n)[rows] / 40.0,
            columns["reading"][rows],
            columns["residual"][rows],
            columns["prediction"][rows],
            pd.DataFrame(),
        )
        raised += [] if alarms is None else alarms[["sensor", "kind", "start"]].values.tolist()
    assert raised == [["P31", "spike", 900]]
    assert batch["known"].iat[0] == 900 + spike_wait(rules)


def test_the_spike_signature_floor_is_set_from_validation_spikes_the_fast_path_sees_too():
    tracks, labels = validation(np.random.default_rng(27), spikes=0)
    fault = labels["N1"] != NORMAL
    rng = np.random.default_rng(28)
    spikes = np.where(fault & (rng.random(fault.size) < 0.03), 30.0, 0.0)
    windows = tracks["N1"].probabilities.copy()
    spike, bias = CLASSES.index("spike"), CLASSES.index("bias")
    windows[:, [spike, bias]] = windows[:, [bias, spike]]  # the windows call it a spike
    typed = replace(tracks["N1"], residual=rng.standard_normal(fault.size) + spikes, probabilities=windows)
    labelled = {s: np.where(labels[s] == NORMAL, NORMAL, "spike") for s in SENSORS}
    params = MonitorParams(thresholds=[0.99], signature_events=6)
    monitor = calibrate(
        [dict.fromkeys(SENSORS, typed)], [labelled], dict.fromkeys(SENSORS, SPAN), params, 40.0
    )
    assert len(spike_events(typed, monitor.sensors["N1"], monitor)) == 1  # the fast path sees the fault
    # and the windows' six spike events still set the floor a noise burst the windows call a spike meets
    assert monitor.signature_floors["spike"] > 0.0
