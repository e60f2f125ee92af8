"""The diagnoser: one recording in; per sensor, window classes, fault intervals and the reconstructed signal out.

It chains the trained parts as the pipeline does: the linear model's physics predictions, the PGNN
predictor on the normalised inputs and physics (in chunks with warm-up, `predictor.predict`), residual =
normalised reading - prediction (Eq. 15), and each sensor's CNN on residual windows. Windows start every
`stride` samples from the first, and one more ends at the last sample, so every sample is covered.
The monitor (`diagnoser.monitor`, calibrated on validation) turns each sensor's windows and reading into
events, the fault intervals; a sample inside one takes its kind, and there the reconstructed signal is
the prediction in physical units, elsewhere the reading.

A recording's structure is checked as the rig-data contract says (columns, types, time base), but never
its plausibility: an implausible reading is what the diagnoser is there to find. Fault labels are ignored.
A recording without the ambient inputs T2, P2 is taken at the standard day, as ingestion takes it (the
contract's `recording_channels` fills them, as `validate_recording` does for ingestion).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
import pandas as pd
import torch
from pydantic import Field
from torch import nn

from aerofdi.channels import (
    AMBIENT,
    CLASSES,
    INPUTS,
    NORMAL,
    SENSORS,
    physics_column,
    prediction_column,
)
from aerofdi.classifier.cnn import CNNBank, predict_series
from aerofdi.classifier.params import BaselineParams
from aerofdi.classifier.reconstruction import reconstruct, vote_shares
from aerofdi.classifier.windows import (
    CLASS_INDEX,
    Baseline,
    diagnosis_starts,
    finite_windows,
    input_series,
    residual_column,
    residual_frame,
)
from aerofdi.config import ContractParams
from aerofdi.data.contract import ContractError, Problem, recording_channels
from aerofdi.data.normalise import Scaler
from aerofdi.diagnoser.monitor import Monitor, SensorTrack, recording_events
from aerofdi.frames import Columns
from aerofdi.physics.linear_model import LinearEngineModel
from aerofdi.physics.predict import predict_recordings as predict_physics
from aerofdi.predictor.params import PredictParams
from aerofdi.predictor.predict import predict_recordings
from aerofdi.schema import Strict

PROBABILITIES = [f"p_{c}" for c in CLASSES]
WINDOW_COLUMNS = ["sensor", "start", "end", "start_time", "end_time", "class", *PROBABILITIES]
INTERVAL_COLUMNS = [
    "sensor",
    "kind",
    "start",
    "end",
    "start_time",
    "end_time",
    "confidence",
    "detected_at",
    "cleared_at",  # when the alarm is known cleared (the monitor's `clears`); NaN: it stands at the end
]
NORMAL_INDEX = CLASS_INDEX[NORMAL]
READ = ["recording", "time", *INPUTS, *AMBIENT, *SENSORS]  # what the diagnosis reads of a recording


class DiagnoserSettings(Strict):
    """What ties the trained parts together: the classifiers' window, the diagnosis stride, the contract."""

    window: int = Field(ge=8)  # samples per window: the CNNs' input length (`residuals.window`)
    stride: int = Field(ge=1)  # samples between window starts (`diagnoser.stride`)
    predict: PredictParams  # the predictor's chunks and warm-up, as the residual stage ran it
    contract: ContractParams  # time base and columns of a recording
    # each recording's healthy level, as the residual stage removed it (`residuals.baseline`); off for
    # models trained before it
    baseline: BaselineParams = BaselineParams(seconds=0)

    def baseline_of_recording(self) -> Baseline:
        """A new recording's healthy level, before its first row."""
        return Baseline.of(self.baseline, self.contract.sample_rate_hz, self.window)


@dataclass(frozen=True)
class Diagnosis:
    """A recording's diagnosis; sample positions count data rows from 0, `end` is exclusive."""

    windows: pd.DataFrame  # one row per (sensor, window): WINDOW_COLUMNS
    samples: pd.DataFrame  # one row per sample: time; per sensor the reading, pred_, residual_, class_,
    #                        confidence_ and reconstructed_ columns
    intervals: pd.DataFrame  # one row per fault interval: INTERVAL_COLUMNS


class Scored(NamedTuple):
    """A recording as far as the windows' classes: what the monitor then reads (`Diagnoser.assemble`)."""

    checked: pd.DataFrame  # the recording's channels, float64
    predicted: pd.DataFrame  # the predictor's output, normalised
    residuals: pd.DataFrame  # residual_* per sensor, normalised
    windows: pd.DataFrame  # WINDOW_COLUMNS


def checked_frame(name: str, channels: Mapping[str, np.ndarray]) -> pd.DataFrame:
    """A checked recording (`Diagnoser.check_channels`) as the frame the diagnosis reads."""
    return pd.DataFrame({"recording": name} | {c: channels[c] for c in READ[1:]})


def sample_columns(sensor: str) -> list[str]:
    """The per-sample columns of one sensor in `Diagnosis.samples`."""
    return [
        sensor,
        prediction_column(sensor),
        residual_column(sensor),
        f"class_{sensor}",
        f"confidence_{sensor}",
        f"reconstructed_{sensor}",
    ]


@dataclass(frozen=True)
class Diagnoser:
    """The scaler, the linear physics model, the predictor and one CNN per sensor, with their settings."""

    scaler: Scaler
    linear_model: LinearEngineModel
    predictor: nn.Module
    cnns: Mapping[str, nn.Module]
    settings: DiagnoserSettings
    monitor: Monitor | None = None  # calibrated on validation; without it the diagnoser gives windows only

    def check(self, frame: pd.DataFrame, name: str) -> pd.DataFrame:
        """The recording with float64 channels; a ContractError naming file, column and row if it is malformed."""
        checked = self.check_structure(frame, name)
        self.check_length(len(checked), name)
        return checked

    def check_structure(self, frame: pd.DataFrame, name: str) -> pd.DataFrame:
        """Columns, types and time base (of a whole recording); the channels it reads."""
        return checked_frame(name, self.check_channels(frame, name))

    def check_channels(
        self, frame: pd.DataFrame, name: str, after: float | None = None
    ) -> dict[str, np.ndarray]:
        """`check_structure` of a whole recording, or of a streamed part that continues one whose last row
        was at time `after`, as float64 arrays: time and channels."""
        channels = recording_channels(frame, name, self.settings.contract, after)
        return {c: channels[c] for c in READ[1:]}

    def check_length(self, rows: int, name: str) -> None:
        """A recording shorter than one window cannot be diagnosed."""
        if rows < self.settings.window:
            seconds = self.settings.window / self.settings.contract.sample_rate_hz
            raise ContractError(
                [
                    Problem(
                        name,
                        f"{rows} data rows: diagnosis needs at least "
                        f"{self.settings.window} ({seconds:g} s, one window)",
                    )
                ]
            )

    def normalised(self, checked: pd.DataFrame, physics: pd.DataFrame) -> pd.DataFrame:
        """Readings, inputs and physics predictions in the predictor's normalised units."""
        phys = [physics_column(s) for s in SENSORS]
        return self.scaler.transform(pd.concat([checked, physics[phys].set_index(checked.index)], axis=1))

    def residuals(self, normalised: pd.DataFrame, predicted: pd.DataFrame) -> pd.DataFrame:
        """residual_* (normalised reading - prediction, less the recording's healthy level), as the
        classifiers were trained on."""
        frame = residual_frame(normalised, predicted, predicted_column=prediction_column)
        prediction = predicted[[prediction_column(s) for s in SENSORS]].to_numpy(float)
        return self.settings.baseline_of_recording().remove_frame(frame, prediction)

    def classify(
        self, residuals: Columns, offset: int = 0, cover_end: bool = False, banked: bool = False
    ) -> pd.DataFrame:
        """Every window on the stride grid of `residuals` (one recording's residual frame or its columns,
        from sample `offset`), classified; `banked`: a stream's feed, whose one window a sensor the CNNs
        may classify as one network."""
        w = self.settings.window
        time = np.asarray(residuals["time"], dtype=float)
        grid = diagnosis_starts(len(time), w, self.settings.stride, cover_end)
        starts = {
            s: grid[
                finite_windows(np.isfinite(np.asarray(residuals[residual_column(s)], dtype=float)), grid, w)
            ]
            for s in SENSORS
        }
        found = self.sensor_probabilities(residuals, starts, banked)
        firsts = [starts[s] for s in SENSORS]
        classes, probabilities = [found[s][0] for s in SENSORS], [found[s][1] for s in SENSORS]
        # One frame from the six sensors' arrays: a frame per sensor, concatenated, cost a streamed 1-s
        # chunk 3-11 ms more (of 19-37 ms for its classification, on a machine whose pace drifted).
        first, p = np.concatenate(firsts), np.concatenate(probabilities)
        columns = {
            "sensor": np.repeat(SENSORS, [len(f) for f in firsts]).astype(object),
            "start": first + offset,
            "end": first + offset + w,
            "start_time": time[first],
            "end_time": time[first + w - 1],
            "class": np.asarray(CLASSES, dtype=object)[np.concatenate(classes)],
        }
        return pd.DataFrame(columns | dict(zip(PROBABILITIES, p.T)))  # WINDOW_COLUMNS, in order

    def sensor_probabilities(
        self, residuals: Columns, starts: Mapping[str, np.ndarray], banked: bool = False
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per sensor, `window_probabilities` of its windows `starts[sensor]`. With `banked` (a stream's
        feed), where each sensor has one window and they are the CNNs', the six in one pass (`CNNBank`,
        equal up to float rounding: a batch run never takes it, so that it gives the same bits)."""
        if not banked or self.bank is None or any(len(rows) != 1 for rows in starts.values()):
            return {s: self.window_probabilities(s, residuals, starts[s]) for s in SENSORS}
        w = self.settings.window
        x = np.stack(
            [
                input_series(residuals, s, self.cnns[s].params.context)[:, starts[s][0] : starts[s][0] + w]
                for s in SENSORS
            ]
        )
        p = self.bank.probabilities(torch.as_tensor(x, dtype=torch.float32)).numpy()
        return {s: (p[i : i + 1].argmax(axis=1), p[i : i + 1]) for i, s in enumerate(SENSORS)}

    @cached_property
    def bank(self) -> CNNBank | None:
        """The six CNNs as one network, where they share an architecture and classify the windows (a
        reference row of the benchmark brings another classifier)."""
        if type(self).window_probabilities is not Diagnoser.window_probabilities:
            return None
        return CNNBank.of([self.cnns[s] for s in SENSORS])

    def window_probabilities(
        self, sensor: str, residuals: Columns, starts: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Class index and class probabilities of each window of `sensor` that begins at a row of `starts`
        of `residuals`: its CNN's, on the residuals it reads (a reference row of the benchmark brings
        another classifier)."""
        net = self.cnns[sensor]
        return predict_series(net, input_series(residuals, sensor, net.params.context), starts)

    def diagnose(
        self, frame: pd.DataFrame, name: str = "recording", timings: dict | None = None
    ) -> Diagnosis:
        """The whole recording at once; `timings`, when given, receives the seconds of each step (the benchmark)."""
        clock = _Clock(timings)
        return clock("assemble", self.assemble, *self.scored(frame, name, clock))

    def scored(self, frame: pd.DataFrame, name: str = "recording", clock: _Clock | None = None) -> Scored:
        """The checked recording, its predictions, residuals and classified windows: all before the monitor."""
        clock = clock or _Clock(None)
        checked = clock("check", self.check, frame, name)
        physics = clock("physics", predict_physics, self.linear_model, checked)
        normalised = clock("normalise", self.normalised, checked, physics)
        p = self.settings.predict
        predicted = clock(
            "predictor", predict_recordings, self.predictor, normalised, p.chunk, p.warmup, p.batch_chunks
        )
        residuals = clock("residuals", self.residuals, normalised, predicted)
        return Scored(checked, predicted, residuals, clock("cnns", self.classify, residuals, cover_end=True))

    @staticmethod
    def tracks_of(scored: Scored) -> dict[str, SensorTrack]:
        """Per sensor, what the monitor reads of a scored recording: its classified windows, its reading, its
        residual and its prediction."""
        windows = scored.windows
        return {
            s: SensorTrack.of(
                windows[windows["sensor"] == s],
                scored.checked[s].to_numpy(float),
                scored.residuals[residual_column(s)].to_numpy(float),
                scored.predicted[prediction_column(s)].to_numpy(float),
            )
            for s in SENSORS
        }

    def assemble(
        self, checked: pd.DataFrame, predicted: pd.DataFrame, residuals: pd.DataFrame, windows: pd.DataFrame
    ) -> Diagnosis:
        """Windows to events (the monitor) and samples: each sample's class and confidence, the reconstruction."""
        if self.monitor is None:
            raise ValueError(
                "this diagnoser has no calibrated monitor (models/monitor.json): it gives windows only"
            )
        n = len(checked)
        time = checked["time"].to_numpy(float)
        physical = self.scaler.to_physical(predicted)
        tracks = self.tracks_of(Scored(checked, predicted, residuals, windows))
        found = recording_events(tracks, self.settings.contract.sensor_range, self.monitor)
        samples, intervals, ordered = {"time": time}, [], []
        for sensor in SENSORS:
            mine = windows[windows["sensor"] == sensor].sort_values("start", kind="stable")
            ordered.append(mine)
            reading = checked[sensor].to_numpy(float)
            events = found[sensor]
            kind, confidence = _sample_events(events, mine, self.settings.window, n)
            prediction = physical[prediction_column(sensor)].to_numpy(float)
            values = [
                reading,
                prediction,
                residuals[residual_column(sensor)].to_numpy(float),
                kind,
                confidence,
                reconstruct(reading, prediction, kind != NORMAL),
            ]
            samples |= dict(zip(sample_columns(sensor), values))
            start, end = events["start"].to_numpy(int), events["end"].to_numpy(int)
            clears = events["clears"].to_numpy(float)
            cleared = clears < n  # else it stands at the recording's end
            intervals.append(
                events.assign(
                    sensor=sensor,
                    start_time=time[start],
                    end_time=time[end - 1],
                    detected_at=time[events["known"].to_numpy(int)],
                    cleared_at=np.where(cleared, time[np.where(cleared, clears, 0).astype(int)], np.nan),
                )
            )
        return Diagnosis(
            windows=pd.concat(ordered, ignore_index=True),
            samples=pd.DataFrame(samples),
            intervals=pd.concat(intervals, ignore_index=True)[INTERVAL_COLUMNS],
        )


class _Clock:
    """Calls a step and, when asked to, adds its wall seconds to `timings[step]`."""

    def __init__(self, timings: dict | None):
        self.timings = timings

    def __call__(self, step: str, function, *args, **kwargs):
        if self.timings is None:
            return function(*args, **kwargs)
        start = time.perf_counter()
        result = function(*args, **kwargs)
        self.timings[step] = self.timings.get(step, 0.0) + time.perf_counter() - start
        return result


def _sample_events(
    events: pd.DataFrame, windows: pd.DataFrame, window: int, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's class (its event's kind, else normal) and confidence (the event's; elsewhere the
    mean normal probability of the windows over it)."""
    shares = vote_shares(windows["start"].to_numpy(np.int64), window, n, windows[PROBABILITIES].to_numpy())
    kind = np.full(n, NORMAL, dtype=object)
    confidence = shares[:, NORMAL_INDEX].copy()
    for event in events.itertuples(index=False):
        kind[event.start : event.end] = event.kind
        confidence[event.start : event.end] = event.confidence
    return kind, confidence
