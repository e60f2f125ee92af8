"""The diagnoser: batch and streaming diagnosis, its folder, the pyfunc model and its registry, `aerofdi diagnose`."""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from dataclasses import replace
from pathlib import Path

import mlflow
import numpy as np
import pandas as pd
import pytest
import torch
import yaml
from typer.testing import CliRunner

from aerofdi.benchmark.run import raised_as
from aerofdi.channels import (
    AMBIENT,
    CLASSES,
    NORMAL,
    SENSORS,
    STANDARD_DAY,
    fault_column,
    prediction_column,
)
from aerofdi.classifier.cnn import CNNBank, LeNet1d, predict_cnn
from aerofdi.classifier.params import BaselineParams, CNNParams
from aerofdi.classifier.windows import CLASS_INDEX, input_series, residual_column
from aerofdi.cli import app
from aerofdi.config import TrackingParams
from aerofdi.data.contract import ContractError, validate_recording
from aerofdi.diagnoser.core import PROBABILITIES, WINDOW_COLUMNS, Diagnoser, DiagnoserSettings, Diagnosis
from aerofdi.diagnoser.files import DiagnoserFileError, load_diagnoser, save_diagnoser
from aerofdi.diagnoser.monitor import Monitor, SensorCalibration, SpikeRule, spike_deviation
from aerofdi.diagnoser.params import DiagnoserParams
from aerofdi.diagnoser.pyfunc import log_diagnoser
from aerofdi.diagnoser.report import envelope, format_intervals
from aerofdi.diagnoser.streaming import StreamingDiagnoser
from aerofdi.predictor.model import Predictor
from aerofdi.predictor.params import PredictorParams, PredictParams
from aerofdi.stages import register
from conftest import ROOT
from test_predictor import hand_model, one_thread, recording, scaler_of  # noqa: F401 (one_thread: autouse)

WINDOW, STRIDE = 80, 20  # 2 s windows every 0.5 s: small, and the streamed chunks of 1 s are not a multiple
SAMPLES = 1013  # the last window is off the stride grid and the last predictor chunk is partial
RESIDUALS = [residual_column(s) for s in SENSORS]
BIAS_ROWS = slice(400, 600)  # N1 reads 6 standard deviations high here (inside its measuring range)
MODEL = "aerofdi-diagnoser"
runner = CliRunner()


def mean_threshold_cnn(threshold: float = 3.0) -> LeNet1d:
    """A hand-set CNN: `bias` where the window's mean residual exceeds `threshold`, else `normal`."""
    section = CNNParams(scaling="window", hidden=2, dropout=0.0, features=False)
    net = LeNet1d(section, WINDOW, len(CLASSES), outlier_k=3.0)
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        first, last = net.head[0], net.head[3]
        first.weight[0, -2] = 1.0  # the window's mean, appended to the flattened features
        first.bias[0] = -threshold
        last.weight[CLASS_INDEX["bias"], 0] = 20.0
        last.bias[CLASS_INDEX[NORMAL]] = 5.0  # p_normal 0.95 on a healthy window
    return net.eval()


@pytest.fixture(scope="module")
def rig() -> pd.DataFrame:
    """One healthy recording of the hand-made linear engine, in the rig-data contract."""
    return recording(np.random.default_rng(3), "rig", SAMPLES, fault=False)


@pytest.fixture(scope="module")
def faulty(rig) -> pd.DataFrame:
    frame = rig.copy()
    frame.loc[frame.index[BIAS_ROWS], "N1"] += 6 * frame["N1"].std()
    return frame


@pytest.fixture(scope="module")
def diagnoser(rig, params) -> Diagnoser:
    """The hand-made engine model, an untrained small LSTM and a mean-threshold CNN per sensor."""
    torch.manual_seed(0)
    network = {"hidden": [8, 4], "dropout": [0.0, 0.0], "fc": 4}
    predictor = Predictor(PredictorParams(variant="lstm_hybrid", network=network)).eval()
    with torch.no_grad():  # at this seed every fully connected unit is below 0: ReLU would hide the LSTM
        predictor.net.fc.bias.fill_(1.0)
    settings = DiagnoserSettings(
        window=WINDOW,
        stride=STRIDE,
        contract=params.contract,
        predict=PredictParams(chunk=100, warmup=30, batch_chunks=4),
    )
    cnns = {s: mean_threshold_cnn() for s in SENSORS}
    return Diagnoser(scaler_of(rig), hand_model(), predictor, cnns, settings, hand_monitor())


def hand_monitor(threshold: float = 0.5) -> Monitor:
    """Two windows over `threshold` raise an alarm and two under it clear it; 20 equal readings are stuck."""
    calibration = SensorCalibration(
        threshold=threshold, frozen_samples=20, healthy_hours=0.0, false_alarms=0, longest_repeat=0
    )
    return Monitor(
        raise_windows=2,
        clear_windows=2,
        pinned_samples=3,
        range_margin=0.002,
        sensors=dict.fromkeys(SENSORS, calibration),
    )


@pytest.fixture(scope="module")
def diagnosis(diagnoser, faulty) -> Diagnosis:
    return diagnoser.diagnose(faulty, "faulty")


@pytest.fixture(scope="module")
def folder(diagnoser, tmp_path_factory) -> Path:
    return save_diagnoser(diagnoser, tmp_path_factory.mktemp("diagnoser") / "diagnoser")


def assert_same_diagnosis(a: Diagnosis, b: Diagnosis) -> None:
    """Decisions identical; probabilities to float32 rounding (the CNN's products differ with the batch size)."""
    soft = [c for c in a.samples if c.startswith("confidence_")]
    pd.testing.assert_frame_equal(
        a.windows.drop(columns=PROBABILITIES), b.windows.drop(columns=PROBABILITIES)
    )
    pd.testing.assert_frame_equal(a.samples.drop(columns=soft), b.samples.drop(columns=soft))
    pd.testing.assert_frame_equal(
        a.intervals.drop(columns="confidence"), b.intervals.drop(columns="confidence")
    )
    np.testing.assert_allclose(a.windows[PROBABILITIES], b.windows[PROBABILITIES], atol=1e-6)
    np.testing.assert_allclose(a.samples[soft], b.samples[soft], atol=1e-6)


# --- batch diagnosis --------------------------------------------------------------------------------


def test_windows_of_every_sensor_cover_every_sample_and_the_last_ends_at_the_recording_end(diagnosis):
    for sensor in SENSORS:
        mine = diagnosis.windows[diagnosis.windows["sensor"] == sensor]
        covered = np.zeros(SAMPLES, int)
        for start, end in mine[["start", "end"]].itertuples(index=False):
            covered[start:end] += 1
        assert covered.min() >= 1
        assert mine["end"].max() == SAMPLES and (mine["end"] - mine["start"] == WINDOW).all()
        assert set(mine["start"].iloc[:-1] % STRIDE) == {0}
    np.testing.assert_allclose(diagnosis.windows[PROBABILITIES].sum(axis=1), 1.0, rtol=1e-5)


def test_reconstruction_replaces_exactly_the_samples_diagnosed_faulty_with_the_prediction(diagnosis, faulty):
    samples = diagnosis.samples
    faulty_rows = samples["class_N1"] != NORMAL
    assert faulty_rows[BIAS_ROWS].mean() > 0.5 and not faulty_rows[:300].any()
    np.testing.assert_array_equal(samples["reconstructed_N1"][faulty_rows], samples["pred_N1"][faulty_rows])
    np.testing.assert_array_equal(samples["reconstructed_N1"][~faulty_rows], faulty["N1"][~faulty_rows])
    for sensor in SENSORS[1:]:  # healthy sensors keep their readings
        np.testing.assert_array_equal(samples[f"reconstructed_{sensor}"], faulty[sensor])


def test_two_simultaneous_faults_are_two_events(diagnoser, faulty):
    both = faulty.copy()
    both.loc[both.index[BIAS_ROWS], "P6"] += 6 * both["P6"].std()
    intervals = diagnoser.diagnose(both, "both").intervals
    assert intervals[["sensor", "kind"]].values.tolist() == [["N1", "bias"], ["P6", "bias"]]


def test_while_a_spool_speed_is_pinned_the_engine_moving_off_its_model_raises_no_alarm_elsewhere(
    diagnoser, rig
):
    """An N2 open circuit in closed loop: the controller cuts fuel and P31 moves far from its model."""
    spilled = rig.copy()
    spilled.loc[400:600, "N2"] = 16000.0  # pinned at the measuring range's maximum
    spilled.loc[420:700, "P31"] += 6 * rig["P31"].std()  # the engine's response, from 0.5 s after
    masking = diagnoser.monitor.model_copy(update={"loop_sensors": ["N1", "N2"], "settle_samples": 400})
    intervals = replace(diagnoser, monitor=masking).diagnose(spilled, "spilled").intervals
    assert intervals[["sensor", "kind"]].values.tolist() == [["N2", "open_circuit"]]
    (n2,) = intervals.itertuples(index=False)
    assert n2.start == 400 and n2.detected_at == rig["time"].iat[400 + 2]  # the third pinned sample
    assert n2.cleared_at >= rig["time"].iat[601]  # not before the reading left the range
    alone = diagnoser.diagnose(spilled, "spilled").intervals  # without masking P31 raises its own
    assert sorted(alone["sensor"]) == ["N2", "P31"]


def test_a_fault_interval_has_its_type_confidence_and_first_detection(diagnosis):
    (interval,) = diagnosis.intervals.itertuples(index=False)
    assert (interval.sensor, interval.kind) == ("N1", "bias")
    assert BIAS_ROWS.start - WINDOW < interval.start < BIAS_ROWS.start + WINDOW
    assert 0.5 < interval.confidence <= 1.0
    assert interval.detected_at in set(diagnosis.windows["end_time"])
    assert interval.start_time < interval.detected_at <= interval.start_time + WINDOW / 40


def test_an_alarm_clears_with_the_quiet_windows_after_it_and_one_standing_at_the_end_has_no_clear(
    diagnoser, rig, diagnosis
):
    (interval,) = diagnosis.intervals.itertuples(index=False)
    n1 = diagnosis.windows[diagnosis.windows["sensor"] == "N1"].reset_index(drop=True)
    over = np.flatnonzero(1.0 - n1["p_normal"] >= diagnoser.monitor.sensors["N1"].threshold)
    # known cleared at the end of the clear_windows-th window under the threshold after its last over it
    assert interval.cleared_at == n1["end_time"].iat[over[-1] + diagnoser.monitor.clear_windows]
    assert interval.detected_at < interval.cleared_at
    to_end = rig.copy()
    to_end.loc[BIAS_ROWS.start :, "N1"] += 6 * rig["N1"].std()
    standing = diagnoser.diagnose(to_end, "to the end")
    (alarm,) = standing.intervals.itertuples(index=False)
    assert (alarm.sensor, alarm.start) == ("N1", interval.start) and np.isnan(alarm.cleared_at)
    assert "standing" in format_intervals(standing, "to the end")


def test_a_recording_without_ambient_inputs_is_diagnosed_as_on_the_standard_day(diagnoser, faulty):
    without = diagnoser.diagnose(faulty.drop(columns=list(AMBIENT)), "faulty")
    assert_same_diagnosis(without, diagnoser.diagnose(faulty.assign(**STANDARD_DAY), "faulty"))


def test_structure_is_checked_with_file_column_and_row_but_implausible_readings_are_diagnosed(
    diagnoser, rig, params
):
    with pytest.raises(ContractError, match="rig.csv: column P6: missing required column"):
        diagnoser.diagnose(rig.drop(columns="P6"), "rig.csv")
    backwards = rig.copy()
    backwards.loc[300, "time"] = backwards.loc[298, "time"]
    with pytest.raises(ContractError, match="rig.csv: column time, row 300: not strictly increasing"):
        diagnoser.diagnose(backwards, "rig.csv")
    with pytest.raises(ContractError, match=f"needs at least {WINDOW}"):
        diagnoser.diagnose(rig.iloc[: WINDOW - 1], "rig.csv")
    implausible = rig.copy()
    implausible.loc[500:700, "N1"] = 20000.0  # far above the plausible 11,800 rpm, no fault label
    implausible["fault_N1"] = "not a label"  # labels are ignored
    with pytest.raises(ContractError, match="outside plausible"):
        validate_recording(implausible.drop(columns="fault_N1"), "rig.csv", params.contract)
    samples = diagnoser.diagnose(implausible, "rig.csv").samples
    assert (samples["class_N1"][500:701] == "open_circuit").all()  # beyond the range's 12,000: pinned
    twice = pd.concat([implausible, implausible[["fault_N1"]]], axis=1)  # a label column twice: ignored too
    assert twice.columns.duplicated().any()
    assert diagnoser.diagnose(twice, "rig.csv").intervals.equals(
        diagnoser.diagnose(implausible, "rig.csv").intervals
    )


@pytest.fixture
def bank_passes(monkeypatch) -> list[int]:
    """The windows each pass of a CNNs' bank classifies, as the real bank classifies them."""
    passes, real = [], CNNBank.probabilities

    def counted(bank, x):
        passes.append(len(x))
        return real(bank, x)

    monkeypatch.setattr(CNNBank, "probabilities", counted)
    return passes


def test_a_batch_run_never_banks_its_cnns_not_even_with_one_window_a_sensor(diagnoser, rig, bank_passes):
    """The bank is equal up to float rounding: a batch run stays the per-sensor CNNs' bits."""
    assert len(diagnoser.diagnose(rig.iloc[:WINDOW], "short").windows) == len(SENSORS)
    assert bank_passes == []


# --- streaming -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "chunk, hold",
    [(40, 256), (37, 256), (STRIDE, 256), (37, 3)],  # a stride: one window a sensor, the CNNs' bank
)
def test_streaming_decides_each_window_once_it_is_complete_and_equals_the_batch_run(
    diagnoser, faulty, diagnosis, chunk, hold, bank_passes
):
    """`hold` 3: the held feeds merged into blocks every 3, so that windows straddle the blocks."""
    stream = StreamingDiagnoser(diagnoser, "faulty", hold=hold)
    fed, emitted = 0, []
    for first in range(0, SAMPLES, chunk):
        windows = stream.feed(faulty.iloc[first : first + chunk])
        before, fed = fed, min(fed + chunk, SAMPLES)
        assert ((windows["end"] > before) & (windows["end"] <= fed)).all()  # no earlier, no later
        # the work per chunk: its rows, twice as the next batch chunk's pass warms up, never the past
        p = diagnoser.settings.predict
        assert stream.predicted_rows <= 2 * (fed - before) + (p.warmup if before == 0 else 0)
        emitted.append(windows)
    feeds = len(emitted)
    assert stream.held == feeds // hold + feeds % hold  # one block per `hold` feeds
    result = stream.close()
    assert list(result.windows.columns) == list(diagnosis.windows.columns) == WINDOW_COLUMNS
    assert sum(len(w) for w in emitted) == len(result.windows) - len(SENSORS)  # close adds the end window
    assert_same_diagnosis(result, diagnosis)
    if chunk == STRIDE:  # each feed's six windows, one pass (but the first feeds, before a whole window)
        assert len(bank_passes) == (SAMPLES - WINDOW) // STRIDE + 1 and set(bank_passes) == {len(SENSORS)}


def test_a_stream_carries_the_predictors_state_from_feed_to_feed_as_one_batch_pass(diagnoser, faulty):
    """An LSTM that remembers (its forget gates open): a pass restarted at each feed, or the next batch
    chunk's pass not warmed up on the rows before it, would predict other residuals."""
    remembering = copy.deepcopy(diagnoser.predictor)
    with torch.no_grad():
        for lstm in remembering.net.layers:
            lstm.bias_hh_l0[lstm.hidden_size : 2 * lstm.hidden_size] = 5.0
    remembering = dataclasses.replace(diagnoser, predictor=remembering)
    batch = remembering.diagnose(faulty, "faulty").samples[RESIDUALS]
    stream = StreamingDiagnoser(remembering, "faulty")
    for first in range(0, SAMPLES, 37):  # parts that straddle the batch chunks (100) and warm-ups (30)
        stream.feed(faulty.iloc[first : first + 37])
    np.testing.assert_allclose(stream.close().samples[RESIDUALS], batch, rtol=0, atol=1e-5)
    forgetful = diagnoser.diagnose(faulty, "faulty").samples[RESIDUALS]
    assert np.abs(forgetful - batch).to_numpy().max() > 1e-2  # the memory matters to the residuals


@pytest.mark.parametrize("context", ["residuals", "prediction"])
def test_cnns_that_read_context_see_it_at_their_windows_rows_and_stream_as_they_diagnose_whole(
    diagnoser, faulty, context
):
    torch.manual_seed(1)
    section = CNNParams(hidden=8, dropout=0.0, features=False, context=context)
    cnns = {s: LeNet1d(section, WINDOW, len(CLASSES), outlier_k=3.0).eval() for s in SENSORS}
    reading = dataclasses.replace(diagnoser, cnns=cnns)
    batch = reading.diagnose(faulty, "faulty")
    mine = batch.windows[batch.windows["sensor"] == "P31"]
    series = input_series(reading.scored(faulty, "faulty").residuals, "P31", context)
    cut = series[:, mine["start"].to_numpy()[:, None] + np.arange(WINDOW)].swapaxes(0, 1)
    assert cut.shape[1] == cnns["P31"].in_channels > 1
    np.testing.assert_allclose(mine[PROBABILITIES].to_numpy(), predict_cnn(cnns["P31"], cut)[1], atol=1e-5)
    stream = StreamingDiagnoser(reading, "faulty")
    for first in range(0, SAMPLES, 53):
        stream.feed(faulty.iloc[first : first + 53])
    assert_same_diagnosis(stream.close(), batch)


@pytest.mark.parametrize("gain", [False, True], ids=["level", "level and gain"])
def test_the_healthy_level_streamed_in_parts_is_removed_as_in_the_batch_run(
    diagnoser, faulty, diagnosis, gain
):
    baseline = BaselineParams(seconds=2.0, limit=0.5, gain=gain, gain_prior_s=1.0)
    levelled = dataclasses.replace(
        diagnoser, settings=diagnoser.settings.model_copy(update={"baseline": baseline})
    )
    batch = levelled.diagnose(faulty, "faulty")
    stream = StreamingDiagnoser(levelled, "faulty")
    for first in range(0, SAMPLES, 37):  # parts that end inside the 80-sample baseline and beyond it
        stream.feed(faulty.iloc[first : first + 37])
    assert_same_diagnosis(stream.close(), batch)
    # Held after its 80 samples: the level moves the residual by one constant per sensor, at most the limit;
    # the gain moves it more, from a window (80 samples) after the level on.
    moved = (diagnosis.samples[RESIDUALS] - batch.samples[RESIDUALS]).to_numpy()
    assert 0 < np.abs(moved[80]).max() <= 0.5
    assert np.ptp(moved[80:160], axis=0).max() < 1e-12
    assert (np.ptp(moved[160:], axis=0).max() > 1e-6) == gain


def test_a_saved_diagnoser_from_before_the_gain_diagnoses_without_one(diagnoser, tmp_path):
    gained = diagnoser.settings.model_copy(update={"baseline": BaselineParams(seconds=2.0, gain=True)})
    folder = save_diagnoser(dataclasses.replace(diagnoser, settings=gained), tmp_path / "diagnoser")
    saved = json.loads((folder / "diagnoser.json").read_text())
    assert load_diagnoser(folder).settings.baseline.gain
    del saved["settings"]["baseline"]["gain"]  # as the files saved before it are
    (folder / "diagnoser.json").write_text(json.dumps(saved))
    assert not load_diagnoser(folder).settings.baseline.gain


LIVE_SAMPLES = 6000  # the last fault ends at 4500: a healthy stretch follows, longer than the horizon


@pytest.fixture(scope="module")
def live(diagnoser, params) -> tuple[Diagnoser, pd.DataFrame]:
    """The diagnoser with a causal monitor (N1 and N2 the loop sensors, a spike path on T25 scaled on its
    healthy residual), and a recording with a fault of each path: N1 bias (windows), P31 stuck, N2 short
    circuit (a loop sensor: it masks the others for 37.5 s and a settling second), a P6 bias whose onset
    that masks and that runs on past it, past the monitor's first 64 looks, a T25 spike, a PH bias."""
    healthy = recording(np.random.default_rng(5), "live", LIVE_SAMPLES, fault=False)
    rule = SpikeRule(median_samples=7, guard_samples=10, guard=2.0, lone=0.4, gap_samples=400)
    scored = diagnoser.scored(healthy, "healthy")
    residual = scored.residuals[residual_column("T25")].to_numpy()
    scale = float(np.median(spike_deviation(residual, rule)))
    level = scored.predicted[prediction_column("T25")]
    t25 = {"spike_scale": scale, "spike_threshold": 12.0}  # and a scale that grows with the operating point
    t25 |= {"spike_levels": level.quantile([0.2, 0.8]).tolist(), "spike_scales": [scale, 1.1 * scale]}
    rules = hand_monitor()
    causal = rules.model_copy(
        update={
            "causal": True,
            "loop_sensors": ["N1", "N2"],
            "settle_samples": 40,
            "spike": rule,
            "sensors": rules.sensors | {"T25": rules.sensors["T25"].model_copy(update=t25)},
        }
    )
    frame, size = healthy.copy(), healthy[list(SENSORS)].std()
    frame.loc[600:1000, "N1"] += 6 * size["N1"]
    frame.loc[1220, "T25"] += 40 * size["T25"]  # between two steps of the inputs (every 40 samples)
    frame.loc[1500:1700, "P31"] = frame.loc[1500, "P31"]
    frame.loc[2200:3700, "N2"] = params.contract.sensor_range["N2"].min
    frame.loc[2230:4000, "P6"] += 6 * size["P6"]
    frame.loc[4100:4500, "PH"] += 6 * size["PH"]
    return replace(diagnoser, monitor=causal), frame


@pytest.mark.parametrize("chunk", [40, 37, 333])
def test_a_stream_raises_each_alarm_with_the_rows_that_bring_its_raise_as_the_batch_run_dates_it(live, chunk):
    """Live, each alarm comes with the feed that holds the sample the batch run says it was known at, no
    earlier and no later, with the batch run's onset, and its clear with the feed that holds the batch
    run's cleared_at; the P6 bias starts while N2's short circuit masks
    the others, and is raised when it is seen to run on past the masking. The work: no evaluation of the
    monitor in healthy running, and the samples held do not grow with the recording."""
    diagnoser, frame = live
    batch = diagnoser.diagnose(frame, "live").intervals
    assert sorted(batch["sensor"] + " " + batch["kind"]) == [
        "N1 bias", "N2 short_circuit", "P31 stuck", "P6 bias", "PH bias", "T25 spike"
    ]  # fmt: skip
    stream, raised, cleared, quiet = StreamingDiagnoser(diagnoser, "live"), [], [], []
    for first in range(0, LIVE_SAMPLES, chunk):
        rows = frame.iloc[first : first + chunk]
        before = stream._live.evaluations
        stream.feed(rows)
        alarms, clears = stream.alarms, stream.clears
        assert alarms["detected_at"].between(rows["time"].iloc[0], rows["time"].iloc[-1]).all()
        assert clears["cleared_at"].between(rows["time"].iloc[0], rows["time"].iloc[-1]).all()
        raised.append(alarms)
        cleared.append(clears)
        if first >= 4800 or first + chunk <= 500:  # healthy running, after the last fault has cleared
            quiet.append(stream._live.evaluations - before)
    live_alarms = pd.concat(raised, ignore_index=True)
    key = ["sensor", "start", "start_time", "detected_at"]
    pd.testing.assert_frame_equal(
        live_alarms[key].sort_values(key, ignore_index=True), batch[key].sort_values(key, ignore_index=True)
    )
    # each alarm cleared once, with the feed that holds the batch run's cleared_at (all clear by 4800)
    key = ["sensor", "start", "start_time", "cleared_at"]
    assert batch["cleared_at"].lt(frame["time"].iloc[4800]).all()
    pd.testing.assert_frame_equal(
        pd.concat(cleared, ignore_index=True)[key].sort_values(key, ignore_index=True),
        batch[key].sort_values(key, ignore_index=True),
    )
    masked = live_alarms[live_alarms["sensor"] == "P6"].iloc[0]
    assert masked["start"] == 3701 + 40 and masked["detected_at"] > frame["time"].iloc[3741]
    assert quiet and sum(quiet) == 0
    assert stream._live.held <= stream._live.pad + WINDOW + 2 * STRIDE
    assert_same_diagnosis(stream.close(), diagnoser.diagnose(frame, "live"))


def test_an_alarm_that_stands_longer_than_the_live_horizon_clears_live_as_the_batch_run_has_it(live):
    """T25 spikes every 300 samples keep one alarm standing for 3,100 samples, more than the horizon
    (`pad`) a raise is evaluated on and with no window over the threshold to hold the samples: the live
    monitor holds them from its onset until it clears, a gap after the last spike."""
    diagnoser, _ = live
    frame = recording(np.random.default_rng(6), "spiking", LIVE_SAMPLES, fault=False)
    spikes = np.arange(620, 3700, 300)
    frame.loc[spikes, "T25"] += 40 * frame["T25"].std()
    batch = diagnoser.diagnose(frame, "spiking").intervals
    gap = diagnoser.monitor.spike.gap_samples
    assert batch[["sensor", "kind", "start"]].values.tolist() == [["T25", "spike", spikes[0]]]
    assert batch["cleared_at"].iat[0] == frame["time"].iat[spikes[-1] + gap]
    stream, cleared, held = StreamingDiagnoser(diagnoser, "spiking"), [], 0
    for first in range(0, LIVE_SAMPLES, 40):
        stream.feed(frame.iloc[first : first + 40])
        cleared.append(stream.clears)
        held = max(held, stream._live.held)
    key = ["sensor", "start", "start_time", "cleared_at"]
    pd.testing.assert_frame_equal(pd.concat(cleared, ignore_index=True)[key], batch[key])
    assert spikes[-1] + gap - spikes[0] > 2 * stream._live.pad  # it stood longer than the horizon
    assert held > stream._live.pad + spikes[-1] - spikes[0]  # and was held from its onset on
    assert stream._live.held <= stream._live.pad + WINDOW + 2 * STRIDE  # and no longer


def test_a_reading_that_creeps_onto_its_range_end_raises_live_at_the_sample_that_tells_it(live, params):
    """No jump and no repeat, so neither the spike nor the stuck path fires with it: the pinned run
    itself must bring the live raise, at its `pinned_samples`-th sample; a long pinned run is not
    evaluated at every step after that."""
    diagnoser, _ = live
    frame = recording(np.random.default_rng(7), "creeping", LIVE_SAMPLES, fault=False)
    span = params.contract.sensor_range["P6"]
    top, margin = span.max, diagnoser.monitor.range_margin * (span.max - span.min)
    frame.loc[2000:2399, "P6"] = np.linspace(frame["P6"].iat[2000], top, 400)
    # at the end of the range, within its margin, never twice the same: the stuck path does not fire
    frame.loc[2400:3600, "P6"] = top - np.random.default_rng(8).uniform(0.0, 0.5, 1201) * margin
    batch = diagnoser.diagnose(frame, "creeping").intervals
    # the windows' alarm as it creeps up, and the pinned reading's, told at its third sample at the end
    assert batch[["sensor", "kind"]].values.tolist() == [["P6", "bias"], ["P6", "open_circuit"]]
    pinned = batch.iloc[1]
    assert pinned["detected_at"] == frame["time"].iat[pinned["start"] + diagnoser.monitor.pinned_samples - 1]
    stream, raised = StreamingDiagnoser(diagnoser, "creeping"), []
    for first in range(0, LIVE_SAMPLES, 40):
        stream.feed(frame.iloc[first : first + 40])
        raised.append(stream.alarms)
        if first == 2480:
            during = stream._live.evaluations
    key = ["sensor", "start", "start_time", "detected_at"]
    live_alarms = pd.concat(raised, ignore_index=True)[key].sort_values(key, ignore_index=True)
    pd.testing.assert_frame_equal(live_alarms, batch[key].sort_values(key, ignore_index=True))
    assert stream._live.evaluations - during < (3600 - 2480) // 40  # not one a step while pinned


def test_a_short_circuit_that_turns_into_an_open_one_clears_live_where_the_open_one_starts(live, params):
    """The reading jitters at one end of its range, then at the other: two alarms, the first clearing at
    the second's start, each clear in the feed that holds it (a reviewer's case: 'at an end' as one
    state saw no change there)."""
    diagnoser, _ = live
    frame = recording(np.random.default_rng(11), "ends", LIVE_SAMPLES, fault=False)
    span = params.contract.sensor_range["P6"]
    margin, jitter = diagnoser.monitor.range_margin * (span.max - span.min), np.random.default_rng(0)
    frame.loc[1000:1099, "P6"] = span.min + margin * jitter.uniform(0.1, 0.9, 100)
    frame.loc[1100:1199, "P6"] = span.max - margin * jitter.uniform(0.1, 0.9, 100)
    batch = diagnoser.diagnose(frame, "ends").intervals
    ends = batch[batch["kind"].isin(["short_circuit", "open_circuit"])]
    assert ends["kind"].tolist() == ["short_circuit", "open_circuit"]
    assert ends["cleared_at"].iat[0] >= frame["time"].iat[1100]
    for chunk in (40, 37):
        stream, cleared = StreamingDiagnoser(diagnoser, "ends"), []
        for first in range(0, LIVE_SAMPLES, chunk):
            rows = frame.iloc[first : first + chunk]
            stream.feed(rows)
            assert stream.clears["cleared_at"].between(rows["time"].iloc[0], rows["time"].iloc[-1]).all()
            cleared.append(stream.clears)
        key = ["sensor", "start", "start_time", "cleared_at"]
        live_clears = pd.concat(cleared, ignore_index=True)[key].sort_values(key, ignore_index=True)
        pd.testing.assert_frame_equal(live_clears, batch[key].dropna().sort_values(key, ignore_index=True))


def test_an_event_that_joined_a_standing_alarm_before_its_onset_is_read_whole_until_the_alarm_clears(live):
    """A reviewer's case: a T25 drift whose windows pass the threshold before a spike, told only later
    (a departure floor), joins the spike's alarm; later spikes keep the alarm standing long after the
    drift's span has aged out of what a raise reads. Read from the drift's first window on, the
    alarm clears live where the batch run has it (read from the alarm's onset, mid-drift, the drift
    no longer joined and the clear came 62 s early)."""
    diagnoser, _ = live
    floors = {"bias": 8.0, "drift": 8.0}
    diagnoser = replace(diagnoser, monitor=diagnoser.monitor.model_copy(update={"departure_floors": floors}))
    frame = recording(np.random.default_rng(11), "r11", LIVE_SAMPLES, fault=False)
    size = frame["T25"].std()
    ramp = np.clip((np.arange(LIVE_SAMPLES) - 1000) / 600.0, 0, 1) * 8 * size
    ramp[2600:] = 0
    frame["T25"] += ramp
    frame.loc[[1602, 2582, 2882, 3182, 3482, 3782, 4082], "T25"] += 40 * size
    batch = diagnoser.diagnose(frame, "r11").intervals
    assert batch[["sensor", "kind", "start"]].values.tolist() == [["T25", "spike", 1602]]
    stream, cleared = StreamingDiagnoser(diagnoser, "r11"), []
    for first in range(0, LIVE_SAMPLES, 40):
        stream.feed(frame.iloc[first : first + 40])
        cleared.append(stream.clears)
    key = ["sensor", "start", "start_time", "cleared_at"]
    pd.testing.assert_frame_equal(pd.concat(cleared, ignore_index=True)[key], batch[key])


def test_the_benchmark_scores_each_alarms_type_at_its_raise_as_a_stream_reports_it(live):
    diagnoser, frame = live
    scored = diagnoser.scored(frame, "live")
    diagnosis = diagnoser.assemble(*scored)
    stream, alarms = StreamingDiagnoser(diagnoser, "live"), []
    for first in range(0, LIVE_SAMPLES, 333):
        stream.feed(frame.iloc[first : first + 333])
        alarms.append(stream.alarms)
    told = pd.concat(alarms).set_index(["sensor", "start"])["kind"]
    onsets = zip(diagnosis.intervals["sensor"], diagnosis.intervals["start"], strict=True)
    assert raised_as(diagnoser, scored, diagnosis).tolist() == [told[onset] for onset in onsets]
    whole = replace(diagnoser, monitor=diagnoser.monitor.model_copy(update={"causal": False}))
    judged = whole.assemble(*scored)  # a monitor that judges whole courses: told as the whole course
    assert raised_as(whole, scored, judged).tolist() == judged.intervals["kind"].tolist()


def test_a_stream_whose_monitor_judges_whole_courses_says_it_raises_no_live_alarms(diagnoser, rig):
    stream = StreamingDiagnoser(diagnoser, "live")
    stream.feed(rig.iloc[:100])
    with pytest.raises(ValueError, match="whole course"):
        _ = stream.alarms


def test_a_streamed_chunk_with_a_bad_time_step_is_reported_at_its_row_in_the_recording(diagnoser, rig):
    stream = StreamingDiagnoser(diagnoser, "live")
    stream.feed(rig.iloc[:40])
    late = rig.iloc[40:80].copy()
    late["time"] += 0.5  # a gap of half a second between the chunks
    with pytest.raises(ContractError, match="live: column time, row 40: time step 0.525 s"):
        stream.feed(late)


def test_a_stream_fed_row_by_row_checks_each_row_against_the_last(diagnoser, rig):
    """Single rows (a part of one row continues the recording) and a column a later part lacks."""
    stream = StreamingDiagnoser(diagnoser, "live")
    for row in range(WINDOW + 1):
        stream.feed(rig.iloc[row : row + 1])
    assert len(stream.close().windows) == 2 * len(SENSORS)  # the first window and the one at the end
    stream = StreamingDiagnoser(diagnoser, "live")
    stream.feed(rig.iloc[:1])
    assert stream.feed(rig.iloc[1:2]).empty  # checked, as a recording of two rows
    back = rig.iloc[2:3].copy()
    back["time"] = rig["time"].iloc[0]
    with pytest.raises(ContractError, match="live: column time, row 2: not strictly increasing"):
        stream.feed(back)
    with pytest.raises(ContractError, match="live: column N1: missing required column"):
        stream.feed(rig.iloc[2:3].drop(columns="N1"))
    stream.feed(rig.iloc[2:WINDOW])  # the bad parts were dropped: the recording goes on
    assert len(stream.close().windows) == len(SENSORS)


def test_a_stream_merges_its_held_feeds_every_hold_of_them_and_no_fewer_than_one(diagnoser, rig):
    with pytest.raises(ValueError, match="hold is 0"):
        StreamingDiagnoser(diagnoser, "live", hold=0)
    stream = StreamingDiagnoser(diagnoser, "live", hold=1)  # every feed its own block: nothing held apart
    for first in range(0, 3 * WINDOW, WINDOW):
        stream.feed(rig.iloc[first : first + WINDOW])
    assert stream.held == 3
    assert_same_diagnosis(stream.close(), diagnoser.diagnose(rig.iloc[: 3 * WINDOW], "live"))


def test_a_stream_refuses_an_optional_channel_that_starts_or_stops_within_the_recording(diagnoser, rig):
    """The batch run of those rows would find the rows without it not a number."""
    assert "T2" in rig.columns and "PLA" not in rig.columns
    stream = StreamingDiagnoser(diagnoser, "live")
    stream.feed(rig.iloc[:40])
    with pytest.raises(ContractError, match="live: column T2, row 40: present in the recording's first rows"):
        stream.feed(rig.iloc[40:80].drop(columns="T2"))
    with pytest.raises(
        ContractError, match="live: column PLA, row 40: absent from the recording's first rows"
    ):
        stream.feed(rig.iloc[40:80].assign(PLA=50.0))
    stream.feed(rig.iloc[40:WINDOW])  # the recording goes on with its own channels
    assert len(stream.close().windows) == len(SENSORS)


# --- the folder -----------------------------------------------------------------------------------------


def test_folder_round_trip_diagnoses_the_same(folder, diagnosis, faulty):
    assert json.loads((folder / "diagnoser.json").read_text())["format"] == "aerofdi-diagnoser/1"
    assert_same_diagnosis(load_diagnoser(folder).diagnose(faulty, "faulty"), diagnosis)


@pytest.mark.parametrize(
    "damage, named",
    [
        (lambda f: (f / "cnn/N2/cnn.pt").write_bytes(b"not a checkpoint"), "cnn/N2/cnn.pt"),
        (lambda f: (f / "predictor/predictor.json").write_text("{"), "predictor/predictor.json"),
        (lambda f: (f / "scaler.json").unlink(), "scaler.json: no such file"),
        (
            lambda f: (f / "diagnoser.json").write_text(json.dumps({"format": "aerofdi-diagnoser/0"})),
            "diagnoser.json: format is 'aerofdi-diagnoser/0'.*incompatible",
        ),
    ],
)
def test_a_corrupt_or_incompatible_folder_is_a_diagnoser_file_error_naming_the_file(
    diagnoser, tmp_path, damage, named
):
    folder = save_diagnoser(diagnoser, tmp_path / "diagnoser")
    damage(folder)
    with pytest.raises(DiagnoserFileError, match=named):
        load_diagnoser(folder)


def test_a_cnn_trained_on_other_windows_is_refused(diagnoser, tmp_path):
    folder = save_diagnoser(diagnoser, tmp_path / "diagnoser")
    settings = diagnoser.settings.model_copy(update={"window": 2 * WINDOW})
    (folder / "diagnoser.json").unlink()  # the models/ layout: settings come from params
    with pytest.raises(DiagnoserFileError, match=r"cnn/N1/cnn.json: a CNN for windows of 80 samples"):
        load_diagnoser(folder, settings)


def test_params_yaml_diagnoser_settings_are_the_code_defaults(params):
    assert params.diagnoser == DiagnoserParams()
    assert params.tracking.registered_model == TrackingParams(experiment="x").registered_model == MODEL


# --- the pyfunc model and the registry ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A temporary SQLite MLflow store (and artifact folder) that the diagnoser is registered in twice."""
    root = tmp_path_factory.mktemp("mlflow")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{root / 'mlflow.db'}")
        patch.setenv("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
        patch.chdir(root)  # the default experiment's artifacts go to ./mlruns
        yield root


@pytest.fixture(scope="module")
def registered(store, diagnoser) -> list[dict]:
    versions = []
    for _ in range(2):
        with mlflow.start_run():
            versions.append(log_diagnoser(diagnoser, MODEL))
            client = mlflow.MlflowClient()
            versions[-1]["aliases_now"] = {
                a: str(client.get_model_version_by_alias(MODEL, a).version)
                for a in ("champion", "challenger")
            }
    return versions


def test_every_version_is_challenger_and_only_the_first_is_champion(registered):
    first, second = registered
    assert first["aliases"] == ["challenger", "champion"] and second["aliases"] == ["challenger"]
    assert first["aliases_now"] == {"champion": "1", "challenger": "1"}
    assert second["aliases_now"] == {"champion": "1", "challenger": "2"}


def test_the_registered_pyfunc_model_answers_like_the_diagnoser(registered, diagnoser, faulty):
    model = mlflow.pyfunc.load_model(f"models:/{MODEL}@champion")
    expected = diagnoser.diagnose(faulty, "input")
    pd.testing.assert_frame_equal(model.predict(faulty), expected.windows)
    pd.testing.assert_frame_equal(model.predict(faulty, params={"output": "samples"}), expected.samples)
    pd.testing.assert_frame_equal(model.predict(faulty, params={"output": "intervals"}), expected.intervals)
    longer = pd.concat([faulty, faulty.assign(time=faulty["time"] + SAMPLES / 40)], ignore_index=True)
    assert model.predict(longer)["end"].max() == 2 * SAMPLES  # any length: not fixed by the input example
    inputs = {c.name: c for c in model.metadata.get_input_schema().inputs}
    assert inputs["N1"].type.name == "double" and inputs["N1"].required and not inputs["fault_N1"].required
    assert not inputs["T2"].required and not inputs["P2"].required  # kept, not dropped as extra columns
    local = Path(mlflow.artifacts.download_artifacts(f"models:/{MODEL}/1"))
    assert not list(local.rglob("*.pkl"))  # logged from code: no pickle to load
    assert "torch==" in (local / "requirements.txt").read_text()


def test_register_stage_logs_the_models_folder_under_the_execution(registered, folder, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["residuals"]["window"] = WINDOW
    Path("params.yaml").write_text(yaml.safe_dump(raw))
    models = Path(shutil.copytree(folder, "models"))
    (models / "diagnoser.json").unlink()  # the layout the pipeline writes
    register.main()
    registered = json.loads((models / "registered.json").read_text())
    assert registered["name"] == raw["tracking"]["registered_model"] and registered["aliases"] == [
        "challenger"
    ]
    run = mlflow.MlflowClient().get_run(registered["run_id"])
    assert run.data.tags["aerofdi.stage"] == "register" and "mlflow.parentRunId" in run.data.tags


# --- aerofdi diagnose ------------------------------------------------------------------------------------


def test_diagnose_prints_intervals_writes_windows_and_a_figure_and_fails_on_a_bad_file(
    registered, diagnosis, faulty, tmp_path
):
    good, bad = tmp_path / "bench-1.csv", tmp_path / "bench-2.csv"
    faulty.to_csv(good, index=False)
    faulty.drop(columns="T25").to_csv(bad, index=False)
    out = tmp_path / "out"
    result = runner.invoke(app, ["diagnose", str(good), "--out", str(out)])  # the champion by default
    assert result.exit_code == 0, result.output
    assert "bench-1.csv" in result.output and "no fault" in result.output
    (line,) = [row for row in result.output.splitlines() if "bias" in row]
    assert line.split()[0] == "N1"
    windows = pd.read_csv(out / "bench-1_windows.csv")
    pd.testing.assert_frame_equal(windows, diagnosis.windows, check_dtype=False)
    assert (out / "bench-1.png").stat().st_size > 10_000
    failed = runner.invoke(app, ["diagnose", str(bad), str(good), "--out", str(out)])
    assert failed.exit_code == 1
    assert f"{bad}: column T25: missing required column" in failed.output
    assert "1 of 2 files could not be diagnosed" in failed.output and "Traceback" not in failed.output


def test_the_figure_draws_each_line_as_its_envelope_so_no_spike_is_lost():
    time = np.arange(100_000) / 40.0
    values = np.sin(time / 50.0)
    values[31_337] = 9.0  # one spike among 100,000 samples
    t, v = envelope(time, values, bins=500)
    assert len(v) == 1000 and np.all(np.diff(t) >= 0)  # two points a bin, in time order
    assert v.max() == 9.0 and v.min() == values.min()
    assert np.array_equal(envelope(time[:800], values[:800], bins=500)[1], values[:800])  # few: as they are


def test_diagnose_takes_a_local_folder_and_names_a_missing_model(store, folder, faulty, tmp_path):
    path = tmp_path / "bench.parquet"
    faulty.to_parquet(path)
    ok = runner.invoke(app, ["diagnose", str(path), "--model", str(folder), "--out", str(tmp_path)])
    assert ok.exit_code == 0, ok.output
    missing = runner.invoke(app, ["diagnose", str(path), "--model", str(tmp_path / "nowhere")])
    assert missing.exit_code == 1 and "nowhere: no such model folder" in missing.output
    unknown = runner.invoke(app, ["diagnose", str(path), "--model", "models:/no-such-model@champion"])
    assert unknown.exit_code == 1 and "models:/no-such-model@champion" in unknown.output
    assert "Traceback" not in missing.output + unknown.output


def test_diagnosing_a_local_folder_loads_neither_lightning_mlflow_scikit_learn_nor_python_control(
    folder, faulty, tmp_path
):
    """Each of them takes 0.5-2 s to import on this machine, at every `aerofdi diagnose` a test engineer runs."""
    path = tmp_path / "bench.parquet"
    faulty.to_parquet(path)
    script = (
        "import sys\n"
        "from aerofdi.cli import app\n"
        f"args = ['diagnose', {str(path)!r}, '--model', {str(folder)!r}, '--out', {str(tmp_path)!r}]\n"
        "try:\n    app(args)\nexcept SystemExit as end:\n    assert not end.code, end.code\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'lightning', 'mlflow', 'sklearn', 'control'}))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "bench.png").is_file()
    assert result.stdout.strip().splitlines()[-1] == "[]"


def test_the_console_script_skips_the_teardown_but_not_the_output_nor_the_exit_status(
    folder, faulty, tmp_path
):
    """`aerofdi diagnose` ends with os._exit: what it printed and wrote is all there, and a bad file is status 1."""
    good, bad = tmp_path / "good.parquet", tmp_path / "bad.csv"
    faulty.to_parquet(good)
    bad.write_text("time,LM\n0,1\n")
    command = [sys.executable, "-m", "aerofdi.cli", "diagnose", str(good), str(bad), "--model", str(folder)]
    result = subprocess.run([*command, "--out", str(tmp_path)], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 1, result.stderr
    assert result.stdout.startswith(str(good)) and "confidence" in result.stdout
    assert str(bad) in result.stderr and "1 of 2 files could not be diagnosed" in result.stderr
    assert (tmp_path / "good.png").stat().st_size > 0
    assert len(pd.read_csv(tmp_path / "good_windows.csv")) > 0


def test_diagnose_defaults_to_the_champion_of_the_registered_model_params_names(store, faulty, tmp_path):
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["tracking"]["registered_model"] = "another-diagnoser"
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    path = tmp_path / "bench.parquet"
    faulty.to_parquet(path)
    result = runner.invoke(app, ["diagnose", str(path), "--params", str(tmp_path / "params.yaml")])
    assert result.exit_code == 1 and "models:/another-diagnoser@champion" in result.output


# --- mlflow models serve ------------------------------------------------------------------------------


@pytest.mark.slow
def test_mlflow_models_serve_answers_a_recording_like_the_diagnoser(registered, diagnoser, faulty, store):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    command = [
        str(Path(sys.executable).parent / "mlflow"),
        "models",
        "serve",
        "-m",
        f"models:/{MODEL}@champion",
        "--env-manager",
        "local",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
    ]
    server = subprocess.Popen(
        command, cwd=store, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 120
        while True:
            try:
                urllib.request.urlopen(f"{url}/ping", timeout=2)
                break
            except OSError:
                assert server.poll() is None, server.stderr.read().decode()
                assert time.monotonic() < deadline, "the server did not start in 120 s"
                time.sleep(0.5)
        body = json.dumps({"dataframe_split": faulty.to_dict(orient="split")}).encode()
        request = urllib.request.Request(f"{url}/invocations", body, {"Content-Type": "application/json"})
        answer = pd.DataFrame(json.loads(urllib.request.urlopen(request, timeout=60).read())["predictions"])
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)
    expected = diagnoser.diagnose(faulty, "input").windows
    pd.testing.assert_frame_equal(
        answer.drop(columns=PROBABILITIES), expected.drop(columns=PROBABILITIES), check_dtype=False
    )
    np.testing.assert_allclose(answer[PROBABILITIES], expected[PROBABILITIES], rtol=1e-6)


def test_the_diagnoser_study_scores_alarms_as_the_benchmark_does_and_parts_healthy_from_spillover():
    from aerofdi.studies.diagnoser import summarise

    def recording(faults: dict[str, tuple[str, int, int]]) -> pd.DataFrame:
        frame = pd.DataFrame({"time": np.arange(4000) / 40.0})  # 100 s
        for sensor in SENSORS:
            labels = np.full(len(frame), "normal", dtype=object)
            if sensor in faults:
                kind, a, b = faults[sensor]
                labels[a:b] = kind
            frame[fault_column(sensor)] = labels
        return frame

    recordings = {"calm": recording({}), "n2": recording({"N2": ("short_circuit", 800, 1600)})}  # 20-40 s

    def alarm(name, sensor, kind, start, end, detected_at):
        return {
            "recording": name,
            "sensor": sensor,
            "kind": kind,
            "start_time": start,
            "end_time": end,
            "confidence": 0.9,
            "detected_at": detected_at,
        }

    intervals = pd.DataFrame(
        [
            alarm("calm", "P31", "bias", 50.0, 60.0, 52.0),  # healthy running
            alarm("n2", "N2", "short_circuit", 20.0, 40.0, 20.1),  # the fault, told 0.1 s after its onset
            alarm("n2", "P31", "drift", 25.0, 30.0, 27.0),  # the loop's answer to it, on another sensor
        ]
    )
    summary = summarise(recordings, intervals, [], grace_s=2.0)
    short = summary["per_type"]["short_circuit"]
    assert short["events"] == 1 and short["detection_rate"] == 1.0 and short["isolation_accuracy"] == 1.0
    assert short["delay_s"]["median"] == pytest.approx(0.1)
    healthy, spillover = summary["false_alarms"]["healthy"], summary["false_alarms"]["spillover"]
    assert healthy["P31"]["count"] == 1 and spillover["P31"]["count"] == 1 and spillover["N2"]["count"] == 0
    assert healthy["P31"]["hours"] == pytest.approx(100 / 3600)
    assert spillover["N2"]["hours"] == pytest.approx((100 - 20 - 2) / 3600)  # less its fault and the grace
    assert spillover["all"]["count"] == 1 and healthy["all"]["hours"] == pytest.approx(6 * 100 / 3600)
    assert healthy["P31"]["upper95"] > healthy["P31"]["value"] > 0
    assert summary["confidence"]["alarms"] == 3 and summary["confidence"]["right"] == 1
