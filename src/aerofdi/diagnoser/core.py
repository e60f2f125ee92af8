"""The diagnoser: one recording in; per sensor, window classes, fault intervals and the reconstructed signal out.

It chains the trained parts as the pipeline does: the linear model's physics predictions, the PGNN
predictor on the normalised inputs and physics (in chunks with warm-up, `predictor.predict`), residual =
normalised reading - prediction (Eq. 15), and each sensor's CNN on residual windows. Windows start every
`stride` samples from the first, and one more ends at the last sample, so every sample is covered.
Each sample takes the soft vote of the windows over it (`diagnosis.reconstruction`); where a sensor is
judged faulty its reconstructed signal is the prediction in physical units, elsewhere the reading.

A recording's structure is checked as the rig-data contract says (columns, types, time base), but never
its plausibility: an implausible reading is what the diagnoser is there to find. Fault labels are ignored.
A recording without the ambient inputs T2, P2 is taken at the standard day, as ingestion takes it (the
contract's `validate_recording` fills them for both).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd
from pydantic import Field
from torch import nn

from aerofdi.channels import (
    AMBIENT,
    CLASSES,
    INPUTS,
    NORMAL,
    SENSORS,
    fault_column,
    physics_column,
    prediction_column,
)
from aerofdi.classifier.cnn import predict_series
from aerofdi.classifier.reconstruction import UNDECIDED, fault_intervals, reconstruct, sample_decisions
from aerofdi.classifier.windows import CLASS_INDEX, residual_column, residual_frame, stream_starts
from aerofdi.config import ContractParams
from aerofdi.data.contract import ContractError, Problem, validate_recording
from aerofdi.data.normalise import Scaler
from aerofdi.physics.linear_model import LinearEngineModel
from aerofdi.physics.predict import predict_recordings as predict_physics
from aerofdi.predictor.params import PredictParams
from aerofdi.predictor.predict import predict_recordings
from aerofdi.schema import Strict

PROBABILITIES = [f"p_{c}" for c in CLASSES]
WINDOW_COLUMNS = ["sensor", "start", "end", "start_time", "end_time", "class", *PROBABILITIES]
INTERVAL_COLUMNS = ["sensor", "kind", "start", "end", "start_time", "end_time", "confidence", "detected_at"]
NORMAL_INDEX = CLASS_INDEX[NORMAL]
READ = ["recording", "time", *INPUTS, *AMBIENT, *SENSORS]  # what the diagnosis reads of a recording
SAMPLE_CLASSES = np.asarray(
    [*CLASSES, "undecided"], dtype=object
)  # index UNDECIDED (-1): no window covers it


class DiagnoserSettings(Strict):
    """What ties the trained parts together: the classifiers' window, the diagnosis stride, the contract."""

    window: int = Field(ge=8)  # samples per window: the CNNs' input length (`residuals.window`)
    stride: int = Field(ge=1)  # samples between window starts (`diagnoser.stride`)
    predict: PredictParams  # the predictor's chunks and warm-up, as the residual stage ran it
    contract: ContractParams  # time base and columns of a recording


@dataclass(frozen=True)
class Diagnosis:
    """A recording's diagnosis; sample positions count data rows from 0, `end` is exclusive."""

    windows: pd.DataFrame  # one row per (sensor, window): WINDOW_COLUMNS
    samples: pd.DataFrame  # one row per sample: time; per sensor the reading, pred_, residual_, class_,
    #                        confidence_ and reconstructed_ columns
    intervals: pd.DataFrame  # one row per fault interval: INTERVAL_COLUMNS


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

    def check(self, frame: pd.DataFrame, name: str) -> pd.DataFrame:
        """The recording with float64 channels; a ContractError naming file, column and row if it is malformed."""
        checked = self.check_structure(frame, name)
        self.check_length(len(checked), name)
        return checked

    def check_structure(self, frame: pd.DataFrame, name: str) -> pd.DataFrame:
        """Columns, types and time base (of a whole recording or a streamed part); the channels it reads."""
        labels = [fault_column(s) for s in SENSORS if fault_column(s) in frame.columns]
        checked = validate_recording(
            frame.drop(columns=labels), name, self.settings.contract, check_plausibility=False
        )
        return checked.assign(recording=name)[READ]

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
        """residual_* (normalised reading - prediction), as the classifiers were trained on."""
        return residual_frame(normalised, predicted, predicted_column=prediction_column)

    def classify(self, residuals: pd.DataFrame, offset: int = 0, cover_end: bool = False) -> pd.DataFrame:
        """Every window on the stride grid of `residuals` (whose first row is sample `offset`), classified."""
        w = self.settings.window
        time = residuals["time"].to_numpy(float)
        parts = []
        for sensor in SENSORS:
            table = stream_starts(residuals, sensor, w, self.settings.stride, cover_end)
            classes, probabilities = predict_series(
                self.cnns[sensor],
                residuals[residual_column(sensor)].to_numpy(),
                table["row"].to_numpy(np.int64),
            )
            first = table["start"].to_numpy(int)
            part = pd.DataFrame(
                {
                    "sensor": sensor,
                    "start": first + offset,
                    "end": first + offset + w,
                    "start_time": time[first],
                    "end_time": time[first + w - 1],
                    "class": np.asarray(CLASSES, dtype=object)[classes],
                }
            )
            parts.append(pd.concat([part, pd.DataFrame(probabilities, columns=PROBABILITIES)], axis=1))
        return pd.concat(parts, ignore_index=True)[WINDOW_COLUMNS]

    def diagnose(
        self, frame: pd.DataFrame, name: str = "recording", timings: dict | None = None
    ) -> Diagnosis:
        """The whole recording at once; `timings`, when given, receives the seconds of each step (the benchmark)."""
        clock = _Clock(timings)
        checked = clock("check", self.check, frame, name)
        physics = clock("physics", predict_physics, self.linear_model, checked)
        normalised = clock("normalise", self.normalised, checked, physics)
        p = self.settings.predict
        predicted = clock(
            "predictor", predict_recordings, self.predictor, normalised, p.chunk, p.warmup, p.batch_chunks
        )
        residuals = clock("residuals", self.residuals, normalised, predicted)
        windows = clock("cnns", self.classify, residuals, cover_end=True)
        return clock("assemble", self.assemble, checked, predicted, residuals, windows)

    def assemble(
        self, checked: pd.DataFrame, predicted: pd.DataFrame, residuals: pd.DataFrame, windows: pd.DataFrame
    ) -> Diagnosis:
        """Windows to samples: each sample's class and confidence, the reconstruction and the intervals."""
        name, n = str(checked["recording"].iat[0]), len(checked)
        time = checked["time"].to_numpy(float)
        physical = self.scaler.to_physical(predicted)
        samples, intervals, ordered = {"time": time}, [], []
        for sensor in SENSORS:
            mine = windows[windows["sensor"] == sensor].sort_values("start", kind="stable")
            ordered.append(mine)
            mine = mine.assign(recording=name)
            decisions = sample_decisions(
                mine,
                mine["class"].map(CLASS_INDEX).to_numpy(),
                self.settings.window,
                {name: n},
                mine[PROBABILITIES].to_numpy(),
            )
            cls, share = decisions[name]
            reading = checked[sensor].to_numpy(float)
            prediction = physical[prediction_column(sensor)].to_numpy(float)
            faulty = (cls != NORMAL_INDEX) & (cls != UNDECIDED)
            values = [
                reading,
                prediction,
                residuals[residual_column(sensor)].to_numpy(float),
                SAMPLE_CLASSES[cls],
                share,
                reconstruct(reading, prediction, faulty),
            ]
            samples |= dict(zip(sample_columns(sensor), values))
            intervals.append(
                _timed_intervals(fault_intervals(decisions), mine, time, sensor, self.settings.window)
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


def _timed_intervals(
    found: pd.DataFrame, windows: pd.DataFrame, time: np.ndarray, sensor: str, window: int
) -> pd.DataFrame:
    """Intervals with their times and first detection: the end of the first window of that kind over them.

    That is when a streaming run has the decision. A sample's class is the soft vote, so an interval
    can lack such a window; its detection time is then NaN. `windows` are sorted by start, and all
    have the same length, so the first window of a kind over an interval is the first to end.
    """
    starts, ends = windows["start"].to_numpy(np.int64), windows["end_time"].to_numpy(float)
    kinds, detected = windows["class"].to_numpy(), np.full(len(found), np.nan)
    for kind in found["kind"].unique():
        of_kind, rows = np.flatnonzero(kinds == kind), np.flatnonzero(found["kind"].to_numpy() == kind)
        first = np.searchsorted(
            starts[of_kind], found["start"].to_numpy(np.int64)[rows] - window, side="right"
        )
        past = np.searchsorted(starts[of_kind], found["end"].to_numpy(np.int64)[rows], side="left")
        over = first < past  # windows with start in (interval start - window, interval end) overlap it
        detected[rows[over]] = ends[of_kind[first[over]]]
    return found.assign(
        sensor=sensor,
        start_time=time[found["start"].to_numpy(int)],
        end_time=time[found["end"].to_numpy(int) - 1],
        detected_at=detected,
    )
