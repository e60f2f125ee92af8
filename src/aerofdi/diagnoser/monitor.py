"""The monitor: a sensor's window decisions and its reading turned into alarms an operator can leave on.

One window's class is not an alarm: a CNN that sees 12.5 s of one residual is wrong now and then, and
confidently so. The monitor keeps, per sensor, an event with an onset, a raise and a clear rule and a
type decided on the event's whole course (issue 16):
- raise: `raise_windows` consecutive windows (one per stride) whose fault probability, 1 - p_normal,
  reaches the sensor's threshold. The onset is the last stride of the first of them, the samples it took
  in that the window before it had not; the alarm is known at the end of the `raise_windows`-th;
- clear: `clear_windows` consecutive windows under the threshold. The event ends one stride after the
  start of its last window over it (a fault stays in view for a window after it ends), and not before
  the alarm was known: a short alarm's windows saw the fault up to then, and ending at the start of its
  last window would leave it one sample at its onset, before the fault it saw;
- raised on what is known then (`causal`): the rules below that judge a window event (departure,
  unknown spread) are applied to its course so far, at windows over the threshold from the raise on
  (every one for EVERY_LOOK, then at doubling gaps: `told_at`); the alarm is known at the first that
  passes, and a run that never passes raises none. A spike is known once the running median of its last
  quiet neighbour is in, and is none before. A sensor in alarm raises no second alarm until it clears
  (`merged`: until `clear_windows` quiet windows, or `gap_samples` without a spike), where whether it
  still stands is known, not until the end of its course; a pinned or frozen reading is always an alarm
  of its own. An event that a loop sensor's fault masks (below) is known where it is first seen to run
  on past the masking (`unmasked`), not where the masking ends. So the alarms of a recording cut at any
  sample are the whole recording's known by then, which is what lets a stream raise them live
  (`diagnoser.live`). What remains of hindsight: the masking starts at a pinned or frozen reading's
  first sample, a few samples before that is certain;
- type: of bias, spike, drift and periodic, the one with the largest probability summed over the
  event's windows; its confidence is that class's mean probability over them. Between bias and drift
  the onset decides: the shape that fits the residual over the window before the onset and the event
  the closer, a step or a ramp (`level_type`), its confidence the two classes' summed probability.
  The event is `unknown`,
  reported on its sensor rather than forced into the nearest type, where the windows agree on no type
  the reading allows (that class's share of the summed fault probability, all fault classes, is under
  the sensor's `unknown_below`), or where the residual over the event lacks the type's own signature
  (`signature`: a bias is a level, a drift a ramp, a spike a few large samples, a periodic fault one
  tone), scored under that type's `signature_floors`. A classifier trained on seven classes puts every
  pattern in one of them, and confidently: the signature is what the type's overlay must leave in the
  residual whatever the classifier says. An unknown must still move the residual: one whose `spread`
  (its root mean square beyond a level and the operating point, in spreads of the window before) is
  under the sensor's `unknown_spread` raises no alarm, since healthy running moves as much. Circuit
  faults and stuck are the reading's to decide (below);
- onset: a bias steps and a drift ramps away from the level the residual had before; an offset that was
  there all along (an engine aged past what the predictor learnt, a unit off its fleet) does not, and
  nor does a residual that follows the operating point (that engine's gain differs from the model's,
  so its residual moves with every throttle change). An event typed bias whose residual steps at its
  onset, or drift whose residual ramps over the window before it and the event, beyond what the
  operating point explains, by less than the type's `departure_floors` (in the standard deviations of
  the window before, `departure`) raises no alarm. The statistic ignores a constant offset and a gain
  error (fitted first, so that a residual that follows a throttle ramp is no drift), so its healthy
  spread on validation holds on an engine hundreds of hours older. It is taken over the event, which
  holds at least the samples the alarm had seen when it was raised;
- fast paths on the reading itself, which need no window: `pinned_samples` samples at the measuring
  range's minimum are a short circuit, at its maximum an open circuit (within `range_margin` of the
  span), and a reading that repeats exactly for `frozen_samples` samples is stuck. On the residual, a
  spike: a sample that deviates from its running median by more than the sensor's `spike_threshold`
  (in healthy running's deviation at its operating point, `spike_scale_at`)
  and stands alone (`quiet_around`: the samples beside it deviate much less, as a smooth tone's wide
  peak does not, and its neighbours either side no more than healthy running, as a fast tone or a
  noise burst does not), known `guard_samples` after it (`spike_events`); the threshold is where the
  exponential tail of healthy validation's deviations is passed `spike.budget` times an hour, not
  validation's largest, which grows with the hours looked at. Events joined by overlaps, one of them a
  fast path's, are one event (`merged`; a causal monitor's window events and spikes reach as far as
  their alarm stands): of the reading's type where it decided one, else of the type told first;
- isolation across sensors: while a sensor the controller reads (`loop_sensors`) is pinned or frozen,
  and for `settle_samples` after, no other sensor's residual raises an alarm whose onset (to a stride,
  for the windows) falls then (`loop_masks`); a pinned or frozen reading is always its own fault;
- confidence: the probability that the alarm is right (its type, or for `unknown` a fault, is there),
  mapped from the event's raw confidence by the isotonic fit of validation's outcomes (`confidence`);
  the reading's fast paths, spikes (with a spike path), the other window types and `unknown` are right
  at different rates, so each has its own map (`confidence_group`).
The thresholds, `frozen_samples`, `unknown_below`, `unknown_spread`, the spike scale and threshold and the
departure floors (from healthy running) are calibrated per sensor on validation, the signature floors per
type over all sensors (`calibrate`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view
from pydantic import Field

from aerofdi.channels import CLASSES, NORMAL, SENSORS, UNKNOWN
from aerofdi.diagnoser.params import MonitorParams, SpikeParams
from aerofdi.schema import Interval, Strict

FORMAT = "aerofdi-monitor/1"
FAULT_CLASSES = [c for c in CLASSES if c != NORMAL]
# What the reading itself decides (pinned at a range end, frozen): never a window's type, since a reading
# that is not pinned or frozen is no circuit fault and not stuck, whatever its residual looks like.
READING_KINDS = ("short_circuit", "open_circuit", "stuck")
WINDOW_KINDS = [c for c in FAULT_CLASSES if c not in READING_KINDS]
# samples (end exclusive; known: the sample the alarm is raised at); share: the type's share of the fault
# probability over the event's windows (1 for the fast paths); signature: how much the residual over the
# event looks like its type (`signature`; NaN for the fast paths); departure: how far it departs, in its
# type's shape, from the level before its onset (`departure`; NaN for a kind that is no change of level,
# and where too little precedes it); spread: how much more the residual moves than before its onset
# (`spread`; NaN for the fast paths and where too little precedes it); clears: the sample the alarm of a
# window event or a spike is known cleared at (`clear_windows` under the threshold, `gap_samples` without
# a spike; the track's length where it stands at its end), until which another event known on the
# sensor is part of it (`merged`, which gives each alarm its events' furthest; NaN before: its end, as a
# pinned or frozen reading's is known at each sample)
EVENT_COLUMNS = [
    "kind",
    "start",
    "end",
    "confidence",
    "known",
    "share",
    "signature",
    "departure",
    "spread",
    "clears",
]
LEVEL_KINDS = ("bias", "drift")  # a change of level, so it must depart from the level before its onset


def _levels_only(floors: dict[str, float], owner: str) -> None:
    levelless = set(floors) - set(LEVEL_KINDS)
    if levelless:
        raise ValueError(f"{owner}: {sorted(levelless)} are no change of level to depart")


class SensorCalibration(Strict):
    """One sensor's calibrated rules, with what they were calibrated on."""

    threshold: float = Field(gt=0.0, le=1.0)  # fault probability that makes a window count
    frozen_samples: int = Field(ge=2)  # equal readings in a row that make the sensor stuck
    healthy_hours: float = Field(ge=0.0)  # validation time outside the sensor's labelled faults
    false_alarms: int = Field(ge=0)  # alarms in that time at the threshold
    longest_repeat: int = Field(ge=0)  # the longest run of equal healthy readings seen
    unknown_below: float = Field(default=0.0, ge=0.0, le=1.0)  # type share under which an event is unknown
    # per level type, this sensor's own departure floor, which overrides the monitor's (none: the monitor's);
    # calibration sets it to the higher of the pooled floor and the sensor's own healthy running's
    departure_floors: dict[str, float] = {}
    # the `spread` under which an event that would be unknown raises no alarm (0: none, as before it)
    unknown_spread: float = Field(default=0.0, ge=0.0)
    # healthy running's median `spike_deviation` (0: no spike path on this sensor, as before it), and the
    # deviation, in that scale, that is a spike
    spike_scale: float = Field(default=0.0, ge=0.0)
    spike_threshold: float = Field(default=0.0, ge=0.0)
    # that scale along the operating point: healthy running's median deviation (`spike_scales`) in bins
    # of the sensor's prediction, at each bin's median prediction (`spike_levels`, normalised), linear
    # between them and flat beyond (none: `spike_scale` throughout, as before them; `spike_scale_at`)
    spike_levels: list[float] = []
    spike_scales: list[float] = []

    def model_post_init(self, _) -> None:
        _levels_only(self.departure_floors, "sensor calibration")
        if len(self.spike_levels) != len(self.spike_scales) or np.any(np.diff(self.spike_levels) <= 0):
            raise ValueError("sensor calibration: spike levels must pair with scales, strictly increasing")
        if any(scale <= 0 for scale in self.spike_scales):
            raise ValueError("sensor calibration: spike scales must be positive")


class ConfidenceMap(Strict):
    """A monotone map from an event's raw confidence to the probability it is right: piecewise linear
    through the knots of an isotonic fit on validation, flat beyond them."""

    raw: list[float] = Field(min_length=1)
    probability: list[float] = Field(min_length=1)
    alarms: int = Field(ge=1)  # validation alarms it was fitted on

    def model_post_init(self, _) -> None:
        if len(self.raw) != len(self.probability) or np.any(np.diff(self.raw) <= 0):
            raise ValueError("confidence map: knots must pair up, raw confidence strictly increasing")
        if (
            np.any(np.diff(self.probability) < 0)
            or not 0 <= min(self.probability) <= max(self.probability) <= 1
        ):
            raise ValueError("confidence map: probabilities must be non-decreasing within [0, 1]")

    def __call__(self, raw: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(raw, float), self.raw, self.probability)


def confidence_group(kind: str, spike_path: bool = False) -> str:
    """Which confidence map an event's kind takes: the reading's fast paths, unknown, a window type, or
    with a spike path, spike (most spike alarms are then the path's, raised at a raw confidence of 1
    and right at its own rate)."""
    if kind in READING_KINDS:
        return "reading"
    return "spike" if spike_path and kind == "spike" else UNKNOWN if kind == UNKNOWN else "window"


class SpikeRule(Strict):
    """How the spike fast path reads a residual (`spike_events`), as calibration took it from the params."""

    median_samples: int = Field(ge=3)  # the running median a sample deviates from
    guard_samples: int = Field(ge=1)  # the neighbours either side that must be quiet
    guard: float = Field(gt=1.0)  # their median deviation, at most, in the sensor's `spike_scale`
    lone: float = Field(gt=0.0, le=1.0)  # the two beside it deviate less than this share of it
    gap_samples: int = Field(ge=1)  # spikes closer than this are one event


class Monitor(Strict):
    """The calibrated monitor (models/monitor.json)."""

    format: Literal["aerofdi-monitor/1"] = FORMAT
    raise_windows: int = Field(ge=1)
    clear_windows: int = Field(ge=1)
    pinned_samples: int = Field(ge=1)
    range_margin: float = Field(ge=0.0, lt=0.5)
    loop_sensors: list[str] = []  # the sensors the controller reads: their pinned or frozen readings mask
    settle_samples: int = Field(default=0, ge=0)  # how long after such a fault its masking lasts
    sensors: dict[str, SensorCalibration]
    # per window type, the signature under which an event of it is unknown (none: no such test)
    signature_floors: dict[str, float] = {}
    # per level type, the departure under which an event of it raises no alarm (none: no such test), on
    # every sensor without its own (SensorCalibration.departure_floors)
    departure_floors: dict[str, float] = {}
    # prior standard deviation of the predictor's gain error that a departure's fit allows (0: none, the
    # level before the onset is held, as monitors before it held it)
    gain_prior: float = Field(default=0.0, ge=0.0)
    # whether bias and drift are told apart by the shape that fits the event (`level_type`) rather than
    # by the windows' probabilities (monitors before it: by the windows)
    level_by_shape: bool = False
    # whether the operating point explains what it can of the residual before the fault's shape is fitted
    # (`departure`; monitors before it fitted the two together)
    operating_point_first: bool = False
    # per confidence group, and "all" for a group validation had too few alarms of (none: raw confidence)
    confidence: dict[str, ConfidenceMap] = {}
    spike: SpikeRule | None = None  # the spike fast path (none: monitors before it had none)
    # whether a window event's alarm is raised when its course so far passes the rules (`told_at`) rather
    # than judged on its whole course and dated at the raise (monitors before it)
    causal: bool = False

    def model_post_init(self, _) -> None:
        missing = set(SENSORS) - set(self.sensors)
        if missing:
            raise ValueError(f"monitor: no calibration for {sorted(missing)}")
        strange = set(self.loop_sensors) - set(SENSORS)
        if strange:
            raise ValueError(f"monitor: loop sensors {sorted(strange)} are not the rig's")
        untyped = set(self.signature_floors) - set(SIGNATURES)
        if untyped:
            raise ValueError(f"monitor: no signature for {sorted(untyped)}")
        _levels_only(self.departure_floors, "monitor")


@dataclass(frozen=True)
class SensorTrack:
    """What the monitor reads of one sensor: its windows in time order, its reading and its residual."""

    starts: np.ndarray  # first sample of each window
    ends: np.ndarray  # one past its last sample
    probabilities: np.ndarray  # (windows, classes) in CLASSES order
    reading: np.ndarray  # physical units, one per sample
    residual: np.ndarray  # normalised, one per sample
    prediction: np.ndarray  # the predictor's, normalised, one per sample: where the operating point is

    @classmethod
    def of(
        cls, windows: pd.DataFrame, reading: np.ndarray, residual: np.ndarray, prediction: np.ndarray
    ) -> SensorTrack:
        """From one sensor's rows of the windows table (WINDOW_COLUMNS)."""
        ordered = windows.sort_values("start", kind="stable")
        return cls(
            ordered["start"].to_numpy(np.int64),
            ordered["end"].to_numpy(np.int64),
            ordered[[f"p_{c}" for c in CLASSES]].to_numpy(float),
            np.asarray(reading, float),
            np.asarray(residual, float),
            np.asarray(prediction, float),
        )

    @property
    def window(self) -> int:
        """Samples per window (0 without windows): the reference an event's departure is measured on."""
        return int(self.ends[0] - self.starts[0]) if len(self.starts) else 0

    @property
    def fault_probability(self) -> np.ndarray:
        return 1.0 - self.probabilities[:, CLASSES.index(NORMAL)]

    def upto(self, at: int) -> SensorTrack:
        """The track as a live monitor holds it at sample `at`: the windows that have ended, the samples in.
        A causal monitor's alarms on it are the whole track's known by then (its type: the course so far)."""
        done = self.ends <= at
        return SensorTrack(
            self.starts[done],
            self.ends[done],
            self.probabilities[done],
            self.reading[:at],
            self.residual[:at],
            self.prediction[:at],
        )


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and (exclusive) ends of the runs of True."""
    edges = np.flatnonzero(np.diff(np.r_[False, mask, False].astype(np.int8)))
    return edges[::2], edges[1::2]


def _level(r: np.ndarray) -> float:
    """Bias: the share of the residual's mean square that a constant level explains."""
    return float(r.mean() ** 2 / max(float(np.mean(r**2)), 1e-300))


def _ramp(r: np.ndarray) -> float:
    """Drift: the share of the residual's mean square that a straight line explains."""
    t = np.arange(r.size, dtype=float)
    design = np.column_stack([np.ones_like(t), t - t.mean()])
    fitted = design @ np.linalg.lstsq(design, r, rcond=None)[0]
    return float(1.0 - np.sum((r - fitted) ** 2) / max(float(np.sum(r**2)), 1e-300))


def _peakedness(r: np.ndarray) -> float:
    """Spike: the residual's excess kurtosis (0 for Gaussian noise, large for a few large samples)."""
    d = r - r.mean()
    m2 = float(np.mean(d**2))
    return float(np.mean(d**4) / max(m2**2, 1e-300) - 3.0)


TONE_BINS = 2  # either side of the peak: a Hann window spreads a tone between bins over about four


def _tone(r: np.ndarray) -> float:
    """Periodic: the share of the residual's power (mean removed, Hann window) at its strongest frequency."""
    power = np.abs(np.fft.rfft((r - r.mean()) * np.hanning(r.size))[1:]) ** 2
    peak = int(np.argmax(power))
    return float(power[max(peak - TONE_BINS, 0) : peak + TONE_BINS + 1].sum() / max(power.sum(), 1e-300))


SIGNATURES = {"bias": _level, "drift": _ramp, "spike": _peakedness, "periodic": _tone}
MIN_SIGNATURE_SAMPLES = 16  # a shorter event is too short to tell a signature from noise


def signature(kind: str, residual: np.ndarray) -> float:
    """How much `residual` (over an event) looks like what a fault of `kind` adds to it; NaN where the
    kind has no signature (the fast paths' kinds) or the event is too short to tell."""
    score = SIGNATURES.get(kind)
    r = np.asarray(residual, float)
    if score is None or r.size < MIN_SIGNATURE_SAMPLES or not np.isfinite(r).all():
        return float("nan")
    return score(r)


def departure(
    track: SensorTrack,
    kind: str,
    start: int,
    end: int,
    gain_prior: float,
    operating_point_first: bool = False,
) -> float:
    """How far the residual departs, over the window before `start` and [start, end), in the shape a
    fault of the level type `kind` gives it and beyond what the operating point explains: in the standard
    deviations of the window before about the fit. NaN for another kind, or where fewer than
    MIN_SIGNATURE_SAMPLES precede.

    A bias steps at its onset: the shape is a step at `start`, the departure its height. A drift ramps,
    and is told late, when it has ramped for a while already: the shape is a straight line in time over
    the whole span, the departure its rise. Beside the shape and a level, the fit has a slope on the
    sensor's prediction: the predictor's gain error on this engine, given a zero-mean prior of standard
    deviation `gain_prior` (0: no slope). The prior keeps the slope near zero where the operating point
    hardly moved; where it moved, the slope follows the engine, and a sensor's own bias or drift is the
    shape. Fitted together, the shape takes what the two share: a throttle ramp is a line in time too, so
    an aged engine's residual that follows a ramp reads as a drift. With `operating_point_first` the
    slope is fitted first and the shape gets what it leaves: the engine has the benefit of the doubt,
    and a drift during a ramp is told once the residual moves where the operating point does not.
    """
    fit = (
        _level_fit(track, kind, start, end, gain_prior, operating_point_first)
        if kind in LEVEL_KINDS
        else None
    )
    return float("nan") if fit is None else fit[0]


def level_type(track: SensorTrack, kind: str, start: int, end: int, monitor: Monitor) -> tuple[str, float]:
    """A level event's type and its `departure`. With `monitor.level_by_shape`, the type is bias or drift,
    whichever shape fits the residual over the window before `start` and [start, end) the closer (least
    squares; `kind`, the windows' vote, where too little precedes): a CNN that sees 12.5 s from the
    middle of a fault cannot tell a closed-loop bias from a drift; the onset can: a bias steps, a drift
    ramps from zero."""
    kinds = LEVEL_KINDS if monitor.level_by_shape else (kind,)
    fits = {
        k: _level_fit(track, k, start, end, monitor.gain_prior, monitor.operating_point_first) for k in kinds
    }
    if fits[kind] is None:  # the fits need the same samples whatever the shape
        return kind, float("nan")
    best = min(kinds, key=lambda k: fits[k][1])
    return best, fits[best][0]


def _level_fit(
    track: SensorTrack, kind: str, start: int, end: int, gain_prior: float, operating_point_first: bool
) -> tuple[float, float] | None:
    """`departure`'s fit: the shape's height in the spread of the window before, and the sum of squares
    left over the whole span; None where it cannot be fitted."""
    first = _fit_start(track, start, end)
    if first is None:
        return None
    at = np.arange(first, end)
    shape = (at >= start).astype(float) if kind == "bias" else (at - first) / (end - first)
    level, y = np.ones(end - first), track.residual[first:end]
    columns, ridge = [level, shape], [0.0, 0.0]
    if gain_prior > 0 and operating_point_first:
        y = _beyond_operating_point(track, first, start, end, gain_prior)
    elif gain_prior > 0:
        columns.append(_gain_slope(track, first, end))
        ridge.append(_gain_penalty(track, first, start, gain_prior))
    coefficients, left = _ridge_fit(columns, ridge, y)
    spread = float(np.std(left[: start - first]))
    return float(abs(coefficients[1]) / max(spread, 1e-12)), float(left @ left)


def spread(track: SensorTrack, start: int, end: int, gain_prior: float) -> float:
    """How much more the residual moves over [start, end) than over the window before, once a level and
    what the operating point explains are fitted out (as `departure` fits them first): the event's root
    mean square in standard deviations of the window before. A fault of a kind no class describes (a
    noise burst, an intermittent contact) must still move the residual; a window event whose residual
    moves no more than healthy running does is the classifier's mistake, not an unknown fault. NaN where
    fewer than MIN_SIGNATURE_SAMPLES precede."""
    first = _fit_start(track, start, end)
    if first is None:
        return float("nan")
    left = _beyond_operating_point(track, first, start, end, gain_prior)
    before = start - first
    return float(np.sqrt(np.mean(left[before:] ** 2)) / max(float(np.std(left[:before])), 1e-12))


def _fit_start(track: SensorTrack, start: int, end: int) -> int | None:
    """The first sample of the span [window before `start`, `end`) that the onset fits use; None where
    too little precedes, the span is empty or not finite."""
    first = max(start - track.window, 0)
    span = slice(first, end)
    if (
        start - first < MIN_SIGNATURE_SAMPLES
        or end <= start
        or not np.isfinite(track.residual[span]).all()
        or not np.isfinite(track.prediction[span]).all()
    ):
        return None
    return first


def _gain_slope(track: SensorTrack, first: int, end: int) -> np.ndarray:
    point = track.prediction[first:end]
    return point - point.mean()


def _gain_penalty(track: SensorTrack, first: int, start: int, gain_prior: float) -> float:
    """The ridge on the gain slope: the window before's variance over the prior's (zero-mean, std `gain_prior`)."""
    return max(float(track.residual[first:start].var()), 1e-12) / gain_prior**2


def _beyond_operating_point(
    track: SensorTrack, first: int, start: int, end: int, gain_prior: float
) -> np.ndarray:
    """The residual over [first, end) less a level and, with a gain prior, the slope on the prediction."""
    level, y = np.ones(end - first), track.residual[first:end]
    if gain_prior <= 0:
        return y - y.mean()
    slope, penalty = _gain_slope(track, first, end), _gain_penalty(track, first, start, gain_prior)
    return _ridge_fit([level, slope], [0.0, penalty], y)[1]


def _ridge_fit(columns: list[np.ndarray], ridge: list[float], y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of y on the columns, each shrunk by its ridge penalty, and what they leave of y."""
    design = np.column_stack(columns)
    coefficients = np.linalg.solve(design.T @ design + np.diag(ridge), design.T @ y)
    return coefficients, y - design @ coefficients


def alarm_spans(over: np.ndarray, raise_windows: int, clear_windows: int) -> list[tuple[int, int, int]]:
    """(first, raised, last) window of each alarm, from which windows are over the threshold.

    An alarm is raised by `raise_windows` windows over it in a row and cleared by `clear_windows` under
    it in a row: a shorter gap keeps it, and shorter runs while clear raise nothing.
    """
    spans, current = [], None
    for a, b in zip(*_runs(np.asarray(over, bool)), strict=True):
        if current is not None and a - current[2] - 1 < clear_windows:
            current[2] = b - 1
            continue
        if current is not None:
            spans.append(tuple(current))
            current = None
        if b - a >= raise_windows:
            current = [a, a + raise_windows - 1, b - 1]
    if current is not None:
        spans.append(tuple(current))
    return spans


def window_events(track: SensorTrack, calibration: SensorCalibration, monitor: Monitor) -> pd.DataFrame:
    """The alarms the windows raise (EVENT_COLUMNS), each typed on its whole course.

    With `monitor.causal`, an alarm is raised (`known`) at the first window over the threshold at which
    the event's course so far passes the rules an alarm must pass (`alarmed`, `told_at`), and a run of
    windows whose course never passes them raises none: an alarm is dated where the recording up to then
    raises it (but for the loop masking, `unmasked`). Its type and confidence are still the whole
    course's, told at the event's end. Without (monitors before it), the rules judge the whole course
    (`sensor_events`) and the alarm is dated at the raise, with hindsight an operator's monitor does
    not have.
    """
    over = track.fault_probability >= calibration.threshold
    rows = []
    for first, raised, last in alarm_spans(over, monitor.raise_windows, monitor.clear_windows):
        known = int(track.ends[raised] - 1)
        if monitor.causal:
            known = told_at(track, over, first, raised, last, calibration, monitor)
            if known is None:
                continue
        cleared = last + monitor.clear_windows  # the window that clears it: its end, or none yet
        clears = int(track.ends[cleared] - 1) if cleared < len(track.ends) else len(track.reading)
        rows.append(_window_event(track, first, last, known, monitor) | {"clears": clears})
    return pd.DataFrame(rows, columns=EVENT_COLUMNS)


def _window_event(track: SensorTrack, first: int, last: int, known: int, monitor: Monitor) -> dict:
    """The event of windows [first, last], its alarm known at sample `known` (one row of EVENT_COLUMNS)."""
    stride = (
        track.ends[first] - track.ends[first - 1] if first > 0 else track.ends[first] - track.starts[first]
    )
    onset = int(max(track.starts[first], track.ends[first] - stride))
    faults = track.probabilities[first : last + 1][:, [CLASSES.index(c) for c in FAULT_CLASSES]]
    summed = faults.sum(axis=0)
    kind = FAULT_CLASSES[max((FAULT_CLASSES.index(c) for c in WINDOW_KINDS), key=lambda i: summed[i])]
    end = int(max(track.starts[last] + stride, known + 1))  # not before it was raised: it saw that far
    chosen, departed = [kind], float("nan")
    if kind in LEVEL_KINDS:
        kind, departed = level_type(track, kind, onset, end, monitor)
        if monitor.level_by_shape:  # the windows say the level changed, the onset how: one probability
            chosen = list(LEVEL_KINDS)
    columns = [FAULT_CLASSES.index(c) for c in chosen]
    return {
        "kind": kind,
        "start": onset,
        "end": end,
        "confidence": float(faults[:, columns].sum(axis=1).mean()),
        "known": known,
        "share": float(summed[columns].sum() / max(summed.sum(), 1e-12)),
        "signature": signature(kind, track.residual[onset:end]),
        "departure": departed,
        "spread": spread(track, onset, end, monitor.gain_prior),
    }


EVERY_LOOK = 64  # windows over the threshold after the raise at which a causal monitor looks at each one


def looks(count: int) -> list[int]:
    """Of `count` windows over the threshold from the raise on, those a causal monitor looks at: each of
    the first EVERY_LOOK, then the 128th, the 256th, ... (positions from 0, the raise)."""
    return [p for p in range(count) if is_look(p)]


def is_look(position: int) -> bool:
    """Whether a causal monitor looks at the window over the threshold at `position` from the raise (0)."""
    return position < EVERY_LOOK or position & (position - 1) == 0


def told_at(
    track: SensorTrack,
    over: np.ndarray,
    first: int,
    raised: int,
    last: int,
    calibration: SensorCalibration,
    monitor: Monitor,
) -> int | None:
    """The sample at which the event of windows [first, last] is first known to raise an alarm: the last
    of the first window over the threshold, from the raise on, at which its course so far (windows
    [first, that one], samples to that one's last) passes `alarmed`; None where it never does.

    The course is looked at with each window over the threshold for the first EVERY_LOOK of them, then
    at doubling gaps (the 128th, the 256th, ...): a run that the CNN holds over the threshold for hours
    and the rules keep rejecting (an aged engine's offset) costs a few dozen looks, not one per second
    of it, and an alarm it raises late is told up to twice as late as it could have been. Not at the
    run's last window past them: while it runs, nothing says which is the last.
    """
    windows = raised + np.flatnonzero(over[raised : last + 1])
    for k in windows[looks(len(windows))]:
        seen = int(track.ends[k] - 1)
        so_far = pd.DataFrame([_window_event(track, first, int(k), seen, monitor)], columns=EVENT_COLUMNS)
        if alarmed(so_far, calibration, monitor)[0]:
            return seen
    return None


def pinned_events(reading: np.ndarray, span: Interval, monitor: Monitor) -> pd.DataFrame:
    """Circuit faults: the reading at an end of its measuring range for `pinned_samples` samples or more."""
    margin = monitor.range_margin * (span.max - span.min)
    rows = []
    for kind, at_end in (
        ("short_circuit", reading <= span.min + margin),
        ("open_circuit", reading >= span.max - margin),
    ):
        for a, b in zip(*_runs(at_end), strict=True):
            if b - a >= monitor.pinned_samples:
                rows.append(
                    {
                        "kind": kind,
                        "start": int(a),
                        "end": int(b),
                        "confidence": 1.0,
                        "known": int(a + monitor.pinned_samples - 1),
                        "share": 1.0,
                        "signature": float("nan"),
                    }
                )
    return pd.DataFrame(rows, columns=EVENT_COLUMNS)


def repeats(reading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and ends of the runs of exactly equal readings (every sample is in one)."""
    edges = np.r_[0, np.flatnonzero(np.diff(reading) != 0) + 1, len(reading)]
    return edges[:-1], edges[1:]


def frozen_events(reading: np.ndarray, span: Interval, frozen_samples: int, monitor: Monitor) -> pd.DataFrame:
    """Stuck: `frozen_samples` equal readings in a row or more, away from the range's ends (a pinned
    reading is a circuit fault)."""
    margin = monitor.range_margin * (span.max - span.min)
    starts, ends = repeats(reading)
    keep = (
        (ends - starts >= frozen_samples)
        & (reading[starts] > span.min + margin)
        & (reading[starts] < span.max - margin)
    )
    return pd.DataFrame(
        {
            "kind": "stuck",
            "start": starts[keep],
            "end": ends[keep],
            "confidence": 1.0,
            "known": starts[keep] + frozen_samples - 1,
            "share": 1.0,
            "signature": float("nan"),
        },
        columns=EVENT_COLUMNS,
    )


def merged(fast: pd.DataFrame, windowed: pd.DataFrame, standing: bool = True) -> pd.DataFrame:
    """The window events, the fast paths' absorbing those they overlap: events joined by overlaps, where
    one of them is a fast path's, are one event over their union, known when the first was. Its type is
    the reading's where the reading decided one (pinned or frozen, which is certain), else that of the
    event told first, a spike's on a tie: a spiking fault seen by the windows in between is one alarm,
    not one per burst of spikes, and a spike late in a fault the windows typed does not retype it.

    With `standing` (a causal monitor), what an alarm is joined by is decided as it is known
    (`standing_groups`): events are taken in the order they are known, and each joins the last alarm
    still standing when it is known (a window event's or a spike's stands until it `clears`, a reading's
    to its end): a sensor in alarm raises no second one until it clears, and one known after the clear
    is a new alarm, even where it started before. The alarm keeps the onset and the type of its
    first-known event. A pinned or frozen reading is a fault of its own, never part of an alarm that
    stood before it. Without (monitors that judge whole courses), events join what they overlap over
    their whole courses, sorted by onset: with hindsight, as how far an event runs is not known when
    the next starts, nor is an event known before its raise.

    Each alarm's `clears` is where the last of its events' stands to (a reading's: its end): the sample
    it is known cleared at, or the track's length where it still stands."""
    if fast.empty:
        return windowed.reset_index(drop=True)
    fast = fast.assign(clears=fast["clears"].fillna(fast["end"]))  # a reading's stands to its end
    events = pd.concat(
        [fast.assign(rank=np.where(fast["kind"].isin(READING_KINDS), 0, 1)), windowed.assign(rank=2)],
        ignore_index=True,
    )
    if standing:
        events = events.sort_values(["known", "rank"], kind="stable")
        group = standing_groups(events)
    else:
        events = events.sort_values(["start", "rank"], kind="stable")
        start, end = events["start"].to_numpy(np.int64), events["end"].to_numpy(np.int64)
        group = np.r_[0, np.cumsum(start[1:] >= np.maximum.accumulate(end)[:-1])]  # a new one past every end
    rows = []
    for _, members in events.groupby(group, sort=True):
        if members["rank"].min() == 2:  # window events alone stay as they are
            rows.extend(members.to_dict("records"))
            continue
        if standing:  # in the order known: the first is the alarm
            lead, start = members.iloc[0], members["start"].iloc[0]
        else:
            certain = members["rank"].min() == 0
            lead = members.sort_values(["rank"] if certain else ["known", "rank"], kind="stable").iloc[0]
            start = members["start"].min()
        rows.append(
            lead.to_dict()
            | {
                "start": start,
                "end": members["end"].max(),
                "known": members["known"].min(),
                "clears": members["clears"].max(),
            }
        )
    return pd.DataFrame(rows, columns=EVENT_COLUMNS).astype(
        {"start": np.int64, "end": np.int64, "known": np.int64, "clears": np.int64}
    )


def standing_groups(events: pd.DataFrame) -> np.ndarray:
    """`merged`'s alarm for each of `events` (sorted by known, with `rank` 0 for a reading's): each joins
    the last alarm known before it that still stands when it is known (its events' reach, `clears`,
    passes the sample it is known at; an event starts by then), unless it is a reading's, which is an
    alarm of its own. Where it stood only at the start, the operator was told it cleared before
    this event was known: joined to it, the event would never raise an alarm."""
    known, reading = events["known"].to_numpy(np.int64), events["rank"].to_numpy() == 0
    reach = events["clears"].fillna(events["end"]).to_numpy(np.int64)
    group, reaches = np.empty(len(events), np.int64), []  # per alarm so far, the furthest its events reach
    for i in range(len(events)):
        joined = (
            None
            if reading[i]
            else next((g for g in reversed(range(len(reaches))) if known[i] < reaches[g]), None)
        )
        if joined is None:
            joined = len(reaches)
            reaches.append(reach[i])
        group[i], reaches[joined] = joined, max(reaches[joined], reach[i])
    return group


def reading_events(track: SensorTrack, span: Interval, frozen_samples: int, monitor: Monitor) -> pd.DataFrame:
    """The reading's own events: pinned (short and open circuit) and frozen (stuck)."""
    return pd.concat(
        [
            pinned_events(track.reading, span, monitor),
            frozen_events(track.reading, span, frozen_samples, monitor),
        ],
        ignore_index=True,
    )


def _running_median(x: np.ndarray, width: int) -> np.ndarray:
    """The centred running median of an odd `width` along the first axis (each column of a 2-D `x` its
    own), the ends padded with the end values (a partition, three times as fast as `np.median` over the
    windows and equal to it; the median is one of the samples, so a column's is the same bits alone)."""
    half = width // 2
    padded = np.pad(x, [(half, half)] + [(0, 0)] * (x.ndim - 1), mode="edge")
    return np.partition(sliding_window_view(padded, width, axis=0), half, axis=-1)[..., half]


def spike_deviation(residual: np.ndarray, rule: SpikeRule) -> np.ndarray:
    """How far each sample of the residual (or each column's, of a 2-D one) is from its running median:
    a step, a ramp, a dropout of some samples and the operating point carry the median with them; a
    lone sample does not."""
    r = np.asarray(residual, float)
    return np.abs(r - _running_median(r, rule.median_samples))


def neighbour_scale(deviation: np.ndarray, guard_samples: int, at: np.ndarray) -> np.ndarray:
    """At each sample of `at`, the larger of the median deviations of the `guard_samples` before it and of
    those after it: a tone or a noise burst deviates everywhere, and at its onset or end one side of a
    sample is still quiet, so both must be."""
    g = guard_samples
    sides = sliding_window_view(np.pad(deviation, g, mode="edge"), g)  # sides[i]: samples i - g .. i - 1
    return np.maximum(np.median(sides[at], axis=1), np.median(sides[at + g + 1], axis=1))


def quiet_around(deviation: np.ndarray, at: np.ndarray, rule: SpikeRule, scale: np.ndarray) -> np.ndarray:
    """The samples of `at` that stand alone: the two beside each deviate by less than `lone` of it (a
    smooth tone's peak is wide, and its deviation from the running median gathers there), and the
    neighbours either side are as quiet as healthy running (`neighbour_scale`), in each sample's
    `scale` (`spike_scale_at`)."""
    beside = np.maximum(deviation[np.maximum(at - 1, 0)], deviation[np.minimum(at + 1, len(deviation) - 1)])
    at = at[beside < rule.lone * deviation[at]]
    return at[neighbour_scale(deviation, rule.guard_samples, at) <= rule.guard * scale[at]]


def spike_scale_at(calibration: SensorCalibration, prediction: np.ndarray) -> np.ndarray:
    """The sensor's spike scale at each sample, from its prediction: the operating point, which a fault on
    the sensor does not move. On the virtual rig P31's healthy deviations are four times as large at
    the throttle's top as at its bottom (its transducer's noise is a share of the reading): one scale
    for all set the threshold by the top, where a spike of 7 % of the reading passed unseen below."""
    return _scale_along(
        calibration.spike_levels, calibration.spike_scales, calibration.spike_scale, prediction
    )


def _scale_along(
    levels: list[float], scales: list[float], scale: float, prediction: np.ndarray
) -> np.ndarray:
    """`scales` at `levels` interpolated at each prediction, flat beyond; `scale` throughout without."""
    return np.interp(prediction, levels, scales) if levels else np.full(len(prediction), scale)


def spike_wait(monitor: Monitor) -> int:
    """Samples after a spike until it is known: its neighbours after it, and for a causal monitor the
    samples the running median of the last of them takes in too."""
    rule = monitor.spike
    return rule.guard_samples + (rule.median_samples // 2 if monitor.causal else 0)


def spike_samples(track: SensorTrack, calibration: SensorCalibration, monitor: Monitor) -> np.ndarray:
    """The samples whose `spike_deviation` passes the sensor's threshold and that stand alone
    (`quiet_around`); for a causal monitor, those known by the track's end (`spike_wait`): one whose
    neighbours have not all come is no spike yet, nor does it join an event."""
    rule = monitor.spike
    if rule is None or calibration.spike_scale <= 0:
        return np.empty(0, np.int64)
    deviation, scale = spike_deviation(track.residual, rule), spike_scale_at(calibration, track.prediction)
    at = quiet_around(deviation, np.flatnonzero(deviation > calibration.spike_threshold * scale), rule, scale)
    return at[at + spike_wait(monitor) < len(deviation)] if monitor.causal else at


def spike_events(track: SensorTrack, calibration: SensorCalibration, monitor: Monitor) -> pd.DataFrame:
    """Spikes (`spike_samples`): those closer than `gap_samples` are one event, known once the neighbours
    after its first have come (`spike_wait`). For a causal monitor, a spike known only once the gap
    after the one before has passed (that alarm cleared) starts an event of its own."""
    at = spike_samples(track, calibration, monitor)
    if not at.size:
        return pd.DataFrame(columns=EVENT_COLUMNS)
    told = spike_wait(monitor) if monitor.causal else 0
    breaks = np.flatnonzero(np.diff(at) + told >= monitor.spike.gap_samples)
    first, last = at[np.r_[0, breaks + 1]], at[np.r_[breaks, at.size - 1]]
    known = np.minimum(first + spike_wait(monitor), len(track.residual) - 1)
    return pd.DataFrame(
        {
            "kind": "spike",
            "start": first,
            "end": np.maximum(last, known) + 1,
            "confidence": 1.0,
            "known": known,
            "share": 1.0,
            "signature": float("nan"),
            # its alarm stands until `gap_samples` pass without a spike (`merged`), as far as is known
            "clears": np.minimum(
                np.maximum(last + monitor.spike.gap_samples, np.maximum(last, known) + 1), len(track.residual)
            ),
        },
        columns=EVENT_COLUMNS,
    )


def fast_events(
    track: SensorTrack, span: Interval, calibration: SensorCalibration, monitor: Monitor
) -> pd.DataFrame:
    """The fast paths' events: the reading's own, and the spikes away from them (a reading that jumps
    to an end of its range or freezes leaves a lone deviation where it does)."""
    reading = reading_events(track, span, calibration.frozen_samples, monitor)
    spikes = spike_events(track, calibration, monitor)
    if len(reading) and len(spikes):
        reach = monitor.spike.guard_samples
        lo, hi = reading["start"].to_numpy(np.int64) - reach, reading["end"].to_numpy(np.int64) + reach
        # causal: only a reading known by the spike's raise explains it; one told later was not yet there
        told = reading["known"].to_numpy(np.int64)
        near = [
            bool(np.any((lo < end) & (hi > start) & (~monitor.causal | (told <= known))))
            for start, end, known in spikes[["start", "end", "known"]].to_numpy(np.int64)
        ]
        spikes = spikes[~np.array(near)]
    return pd.concat([reading, spikes], ignore_index=True) if len(spikes) else reading


def loop_masks(
    tracks: dict[str, SensorTrack], ranges: dict[str, Interval], monitor: Monitor
) -> dict[str, np.ndarray]:
    """Per sensor, the samples where another sensor's fault has taken the engine off its model.

    A pinned or frozen reading of a sensor the controller reads (`loop_sensors`) is certain, and the
    controller acts on it: the engine runs where the model was never fitted, and every other residual
    moves. An alarm that another sensor's residual raises then, or within `settle_samples` after, is
    that fault's consequence (alarm suppression by root cause, as ISA-18.2 has it), not a fault of its
    own (`sensor_events`). The cost: a second, independent fault that starts in that time is told only
    when the masking ends, and only if it lasts beyond (`unmasked`).
    """
    n = len(next(iter(tracks.values())).reading)
    masks = {s: np.zeros(n, bool) for s in tracks}
    for loop in monitor.loop_sensors:
        events = reading_events(tracks[loop], ranges[loop], monitor.sensors[loop].frozen_samples, monitor)
        for start, end in events[["start", "end"]].to_numpy(np.int64):
            for sensor, mask in masks.items():
                if sensor != loop:
                    mask[start : end + monitor.settle_samples] = True
    return masks


def _stride(track: SensorTrack) -> int:
    """Samples between window ends (0 with fewer than two windows): a window event's onset resolution."""
    return int(track.ends[1] - track.ends[0]) if len(track.ends) > 1 else 0


def _earlier(mask: np.ndarray, lead: int) -> np.ndarray:
    """`mask` with each of its runs starting `lead` samples earlier."""
    out = mask.copy()
    for start in _runs(mask)[0]:
        out[max(start - lead, 0) : start] = True
    return out


def sensor_events(
    track: SensorTrack,
    span: Interval,
    calibration: SensorCalibration,
    monitor: Monitor,
    mask: np.ndarray | None = None,
) -> pd.DataFrame:
    """Every event of one sensor (EVENT_COLUMNS), in order of onset, those of its residual as told
    outside `mask` (`loop_masks`).

    The reading's own events (pinned, frozen) are never masked: no engine response pins or freezes
    another sensor's reading, so they are a fault of their own, as is each of two loop sensors' faults.
    A spike's onset is exact; a window event's is known to a stride (the new samples of its first
    window), so for the windows the masking starts a stride less one sample early: an event whose onset
    stride holds the masking's first sample was raised by windows that saw the other fault.
    """
    fast = fast_events(track, span, calibration, monitor)
    windowed = window_events(track, calibration, monitor)
    if mask is not None:
        spikes = ~fast["kind"].isin(READING_KINDS)
        seen = monitor.causal and bool(mask.any())  # where a live monitor sees it run on past the masking
        sightings = _spike_sightings(track, calibration, monitor) if seen else None
        fast = pd.concat([fast[~spikes], unmasked(fast[spikes], mask, sightings)], ignore_index=True)
        sightings = _window_sightings(track, calibration) if seen else None
        windowed = unmasked(windowed, _earlier(mask, max(_stride(track) - 1, 0)), sightings)
    events = merged(fast, windowed, monitor.causal)
    if not monitor.causal:  # causal: the window events that raise no alarm are gone already
        events = events[alarmed(events, calibration, monitor)].reset_index(drop=True)
    called = unknown(events, calibration, monitor)
    return events.assign(kind=events["kind"].where(~called, UNKNOWN))


def alarmed(events: pd.DataFrame, calibration: SensorCalibration, monitor: Monitor) -> np.ndarray:
    """Which events raise an alarm: no mere offset (`departed`), and of a trained type or, unknown, moving
    the residual more than healthy running does (`unknown_spread`; NaN: it moves). The fast paths' events
    always do."""
    moved = ~(events["spread"].to_numpy(float) < calibration.unknown_spread)
    return departed(events, calibration, monitor) & (~unknown(events, calibration, monitor) | moved)


def departed(events: pd.DataFrame, calibration: SensorCalibration, monitor: Monitor) -> np.ndarray:
    """Which events are no mere offset: all but those of a level type that depart from the level before
    their onset by less than its floor, the sensor's own where it has one (NaN either side: kept)."""
    floor = events["kind"].map(monitor.departure_floors | calibration.departure_floors).to_numpy(float)
    return ~(events["departure"].to_numpy(float) < floor)


def unknown(events: pd.DataFrame, calibration: SensorCalibration, monitor: Monitor) -> np.ndarray:
    """Which events are of no trained type: their windows agree on none, or the residual lacks the
    signature of the one they chose."""
    floor = events["kind"].map(monitor.signature_floors).to_numpy(float)  # NaN: a kind without a floor
    lacking = events["signature"].to_numpy(float) < floor  # False against NaN either side
    return (events["share"].to_numpy(float) < calibration.unknown_below) | lacking


def unmasked(
    events: pd.DataFrame, mask: np.ndarray, sightings: tuple[np.ndarray, np.ndarray] | None = None
) -> pd.DataFrame:
    """The events as told once `mask` is over: one that starts inside it starts where it ends, and is
    known where a live monitor first sees it run on past that; one that ends inside it is gone.

    `sightings` (reach, at), in order: where the event's course reaches (the last sample a window over
    the threshold puts in its event, a spike) and when that is known. An event raised inside the masking
    is known at the first sighting that reaches past the masking's end, one raised after it where it
    was. Without them (monitors that judge whole courses), it is known where the masking ends if its
    whole course runs past: with hindsight, as the course after the masking was not known then.
    """
    start, end = events["start"].to_numpy(np.int64), events["end"].to_numpy(np.int64)
    known = events["known"].to_numpy(np.int64)
    clear = np.r_[np.flatnonzero(~mask), len(mask)]  # unmasked samples, then the recording's end
    later = clear[np.searchsorted(clear, start)]  # the first unmasked sample from each start on
    kept = later < end
    if sightings is None:
        known = np.maximum(known, later)
    else:
        reach, at = (np.r_[a, np.iinfo(np.int64).max] for a in sightings)  # a sentinel past every end
        first = np.searchsorted(reach, later)  # the first sighting that reaches `later`
        raised_after = known >= later
        kept &= raised_after | (reach[first] < end)  # seen in its own course, not the next event's
        known = np.where(raised_after, known, at[first])
        end = np.maximum(end, known + 1)  # it saw that far when it was told
    return events.assign(start=later, end=end, known=known)[kept].reset_index(drop=True)


def _window_sightings(track: SensorTrack, calibration: SensorCalibration) -> tuple[np.ndarray, np.ndarray]:
    """`unmasked`'s sightings of window events: each window over the threshold puts the samples to its
    start and a stride in its event, known at its end."""
    over = track.fault_probability >= calibration.threshold
    return track.starts[over] + _stride(track) - 1, track.ends[over] - 1


def _spike_sightings(
    track: SensorTrack, calibration: SensorCalibration, monitor: Monitor
) -> tuple[np.ndarray, np.ndarray]:
    """`unmasked`'s sightings of spike events: each spike, known `spike_wait` after it."""
    at = spike_samples(track, calibration, monitor)
    return at, at + (spike_wait(monitor) if monitor.spike is not None else 0)


def recording_events(
    tracks: dict[str, SensorTrack], ranges: dict[str, Interval], monitor: Monitor
) -> dict[str, pd.DataFrame]:
    """Every sensor's events in one recording, those that a loop sensor's fault explains left out."""
    masks = loop_masks(tracks, ranges, monitor)
    return {
        s: with_confidence(
            sensor_events(tracks[s], ranges[s], monitor.sensors[s], monitor, masks[s]), monitor
        )
        for s in tracks
    }


def with_confidence(events: pd.DataFrame, monitor: Monitor) -> pd.DataFrame:
    """The events with their raw confidence mapped to the probability that they are right."""
    if not monitor.confidence or events.empty:
        return events
    confidence = events["confidence"].to_numpy(float).copy()
    spike_path = monitor.spike is not None
    groups = events["kind"].map(lambda kind: confidence_group(kind, spike_path)).to_numpy(object)
    for group in np.unique(groups):
        mapping = monitor.confidence.get(group, monitor.confidence.get("all"))
        if mapping is not None:
            confidence[groups == group] = mapping(confidence[groups == group])
    return events.assign(confidence=confidence)


def calibrate(
    tracks: Sequence[dict[str, SensorTrack]],
    labels: Sequence[dict[str, np.ndarray]],
    ranges: dict[str, Interval],
    params: MonitorParams,
    sample_rate_hz: float,
) -> Monitor:
    """Per sensor, the lowest threshold whose alarms in healthy validation time keep within the budget.

    `tracks` and `labels` (each sample's fault label, normal where healthy) hold one dict per validation
    recording. An alarm is false when it overlaps none of the sensor's labelled faults, each extended
    by `grace_s` after its end; that extension is not healthy time either. `frozen_samples` is
    `frozen_margin` times the longest run of equal healthy readings (at least `min_frozen_samples`),
    fixed first: a stuck alarm is an alarm too, and the loop sensors' pinned and frozen readings decide
    what is masked (`loop_masks`). Where no threshold keeps within the budget the highest is taken, and
    its false alarms say so. The unknown rules are then set from the window events that overlap labelled
    faults (and no pinned or frozen reading), so that `unknown_rate` of them (the lower quantile) may be
    called unknown by each, and none where there are none: `unknown_below` from their type shares, per
    sensor; each type's signature floor (`signature_floor`), over all sensors (the signatures have no
    units), where at least `signature_events` correctly typed events give one.
    """
    grace = round(params.grace_s * sample_rate_hz)
    healthy = [{s: np.asarray(r[s]) == NORMAL for s in SENSORS} for r in labels]
    clean = [{s: _clean(h[s], grace) for s in SENSORS} for h in healthy]
    frozen, longest = {}, {}
    for sensor in SENSORS:
        longest[sensor] = max(
            (_longest_repeat(t[sensor].reading, c[sensor]) for t, c in zip(tracks, clean, strict=True)),
            default=0,
        )
        frozen[sensor] = max(params.min_frozen_samples, math.ceil(params.frozen_margin * longest[sensor]))
    rule = spike_rule(params.spike, sample_rate_hz)
    spikes = {
        s: spike_calibration(tracks, clean, s, rule, params.spike, sample_rate_hz) if rule else {}
        for s in SENSORS
    }
    base = Monitor(
        raise_windows=params.raise_windows,
        clear_windows=params.clear_windows,
        pinned_samples=params.pinned_samples,
        range_margin=params.range_margin,
        loop_sensors=params.loop_sensors,
        settle_samples=round(params.settle_s * sample_rate_hz),
        gain_prior=params.gain_prior,
        level_by_shape=params.level_by_shape,
        operating_point_first=params.operating_point_first,
        spike=rule,
        causal=params.causal,
        sensors={
            s: SensorCalibration(
                threshold=1.0,
                frozen_samples=frozen[s],
                healthy_hours=sum(int(c[s].sum()) for c in clean) / sample_rate_hz / 3600.0,
                false_alarms=0,
                longest_repeat=longest[s],
                **spikes[s],
            )
            for s in SENSORS
        },
    )
    masks = [loop_masks(t, ranges, base) for t in tracks]
    calibrated, typed = {}, []
    for sensor in SENSORS:
        allowed = math.floor(params.false_alarm_budget * base.sensors[sensor].healthy_hours)
        for threshold in sorted(params.thresholds):
            choice = base.sensors[sensor].model_copy(update={"threshold": threshold})
            events = [
                sensor_events(t[sensor], ranges[sensor], choice, base, m[sensor])
                for t, m in zip(tracks, masks, strict=True)
            ]
            count = sum(_false(e, h[sensor], grace) for e, h in zip(events, healthy, strict=True))
            if count <= allowed:
                break
        labelled = pd.concat(
            [
                _labelled_events(t[sensor], ranges[sensor], choice, base, r[sensor])
                for t, r in zip(tracks, labels, strict=True)
            ],
            ignore_index=True,
        )
        typed.append(labelled[labelled["kind"] == labelled["labelled"]])
        calibrated[sensor] = choice.model_copy(
            update={"false_alarms": count, "unknown_below": _lower(labelled["share"], params.unknown_rate)}
        )
    typed = pd.concat(typed, ignore_index=True)
    floors = {
        kind: signature_floor(kind, events, tracks, clean, params.unknown_rate)
        for kind, events in typed.dropna(subset=["signature"]).groupby("kind")
        if len(events) >= params.signature_events
    }
    levels = {
        kind: events
        for kind, events in typed.dropna(subset=["departure"]).groupby("kind")
        if kind in LEVEL_KINDS and len(events) >= params.signature_events
    }
    departures, own = {}, {}
    for kind, events in levels.items():
        departures[kind], own[kind] = departure_floor(kind, events, tracks, clean, params)
    if params.departure_per_sensor:
        calibrated = {
            sensor: calibration.model_copy(update={"departure_floors": {k: own[k][sensor] for k in own}})
            for sensor, calibration in calibrated.items()
        }
    if params.unknown_spread and len(typed):
        calibrated = {
            sensor: calibrated[sensor].model_copy(update={"unknown_spread": floor})
            for sensor, floor in spread_floors(tracks, clean, _event_length(typed), params).items()
        }
    return base.model_copy(
        update={"sensors": calibrated, "signature_floors": floors, "departure_floors": departures}
    )


def spike_rule(params: SpikeParams, sample_rate_hz: float) -> SpikeRule | None:
    """The spike fast path's settings in samples (none where its budget is 0: no spike path)."""
    if params.budget <= 0:
        return None
    return SpikeRule(
        median_samples=params.median_samples,
        guard_samples=params.guard_samples,
        guard=params.guard,
        lone=params.lone,
        gap_samples=max(1, round(params.gap_s * sample_rate_hz)),
    )


def spike_calibration(
    tracks: Sequence[dict[str, SensorTrack]],
    clean: Sequence[dict[str, np.ndarray]],
    sensor: str,
    rule: SpikeRule,
    params: SpikeParams,
    sample_rate_hz: float,
) -> dict[str, float | list[float]]:
    """A sensor's spike fields of SensorCalibration from its healthy validation running: the scale is the
    median `spike_deviation`, over all of it and in `levels` equal-count bins of the prediction
    (`spike_scale_at`); the threshold, in the scale at each sample, is where an exponential fitted to the
    tail of the deviations whose neighbours are quiet (`tail_threshold`) is passed `budget` times a
    sensor-hour. Validation's own largest deviation would not do: it grows with the hours looked at, and
    a benchmark or a campaign holds ten or a hundred times validation's. Zeros, no spike path, where
    there is no scale."""
    off = {"spike_scale": 0.0, "spike_threshold": 0.0}
    runs = [
        (spike_deviation(t[sensor].residual, rule), t[sensor].prediction, c[sensor])
        for t, c in zip(tracks, clean, strict=True)
    ]
    healthy = np.concatenate([d[c] for d, _, c in runs]) if runs else np.empty(0)
    scale = float(np.median(healthy)) if healthy.size else 0.0
    if not scale > 0:
        return off
    levels, scales = _binned_scale(np.concatenate([p[c] for _, p, c in runs]), healthy, params.levels)
    quiet = []
    for deviation, prediction, c in runs:
        local = _scale_along(levels, scales, scale, prediction)
        quiet.append((deviation / local)[quiet_around(deviation, np.flatnonzero(c), rule, local)])
    quiet = np.concatenate(quiet)
    if not quiet.size:
        return off
    rate = params.budget / (sample_rate_hz * 3600.0)  # per healthy sample
    threshold = tail_threshold(quiet, params.tail, rate)
    return {
        "spike_scale": scale,
        "spike_threshold": threshold,
        "spike_levels": levels,
        "spike_scales": scales,
    }


def _binned_scale(
    prediction: np.ndarray, deviation: np.ndarray, bins: int
) -> tuple[list[float], list[float]]:
    """The median deviation in `bins` equal-count bins of the prediction, at each bin's median prediction
    (strictly increasing; none where fewer than two bins remain, or `bins` is 1)."""
    if bins < 2:
        return [], []
    order = np.argsort(prediction, kind="stable")
    levels, scales = [], []
    for part in np.array_split(order, bins):
        if not part.size:  # fewer samples than bins
            continue
        level, scale = float(np.median(prediction[part])), float(np.median(deviation[part]))
        if scale > 0 and (not levels or level > levels[-1]):
            levels.append(level)
            scales.append(scale)
    return (levels, scales) if len(levels) > 1 else ([], [])


def tail_threshold(values: np.ndarray, tail: float, rate: float) -> float:
    """The value a share `rate` of `values`' distribution passes, from an exponential fitted to the excess
    over its 1 - `tail` quantile (peaks over a threshold with the generalised Pareto's shape at 0): it
    reaches beyond the data where `rate` is under one sample's share. Healthy residuals are mostly lighter
    tailed than that, so the threshold errs high."""
    start = float(np.quantile(values, 1.0 - tail))
    excess = values[values > start] - start
    mean = float(excess.mean()) if excess.size else 0.0
    return start + mean * max(math.log(tail / rate), 0.0)


def signature_floor(
    kind: str,
    typed: pd.DataFrame,
    tracks: Sequence[dict[str, SensorTrack]],
    clean: Sequence[dict[str, np.ndarray]],
    rate: float,
) -> float:
    """The signature under which an event called `kind` is unknown: where it is both weaker than the
    type's own validation events show (their `rate` quantile, the lower value) and no stronger than
    healthy running gives by chance (the 1 - `rate` quantile over healthy validation segments as long
    as the type's events, tiled without overlap). The first alone rests on a dozen events and calls a
    weak but real fault unknown; the second says what "no such pattern" looks like on this rig."""
    length = _event_length(typed)
    healthy = [signature(kind, t.residual[a : a + length]) for t, a in _segments(tracks, clean, length)]
    return _weaker(typed["signature"], healthy, rate)


def departure_floor(
    kind: str,
    typed: pd.DataFrame,
    tracks: Sequence[dict[str, SensorTrack]],
    clean: Sequence[dict[str, np.ndarray]],
    params: MonitorParams,
) -> tuple[float, dict[str, float]]:
    """The departure under which an event of a level type raises no alarm: healthy running's 1 -
    `unknown_rate` quantile over healthy segments as long as the type's validation events, each with a
    window of healthy running before it and judged as the monitor judges (`looked_at`); over all sensors,
    and per sensor the higher of that and its own (`_raised`: healthy running departs by more on a
    sensor whose residual follows the operating point less closely; on the virtual rig P31's 95 % is
    three times N2's). The events' side is the types' own events' `unknown_rate` quantile, used only
    where there is no healthy segment.

    Not the weaker of the two, as a signature's floor is: below a signature floor an event is still an
    alarm (unknown), below this one it is none, so this floor is what holds the false alarms on an engine
    older than validation's. Where validation's weakest correctly typed events depart less than healthy
    running, a floor at them lets healthy running through: on seed 4242 a predictor that typed more weak
    events right (bias 0.24 against healthy running's 0.83) raised 1.35 false alarms per sensor-hour
    against 0.04 with this floor."""
    length = _event_length(typed)
    healthy = _healthy_by_sensor(
        tracks,
        clean,
        length,
        lambda t, a, end: departure(t, kind, a, end, params.gain_prior, params.operating_point_first),
        params,
    )
    rate = 1.0 - params.unknown_rate
    own = _lower(typed["departure"], params.unknown_rate)
    return _raised(lambda values: float(np.quantile(values, rate)) if values else own, healthy)


def spread_floors(
    tracks: Sequence[dict[str, SensorTrack]],
    clean: Sequence[dict[str, np.ndarray]],
    length: int,
    params: MonitorParams,
) -> dict[str, float]:
    """Per sensor, the `spread` under which an event that would be unknown raises no alarm: the
    1 - `unknown_rate` quantile of healthy running's over segments `length` long, each with a window of
    healthy running before it and judged as the monitor judges (`looked_at`), the sensor's own where it
    is higher than all sensors' pooled. No validation event is of an untrained kind, so healthy running
    alone sets it."""
    healthy = _healthy_by_sensor(
        tracks, clean, length, lambda t, a, end: spread(t, a, end, params.gain_prior), params
    )
    rate = 1.0 - params.unknown_rate
    return _raised(lambda values: float(np.quantile(values, rate)) if values else 0.0, healthy)[1]


def looked_at(length: int, stride: int, params: MonitorParams) -> list[int]:
    """The lengths from its onset at which a causal monitor judges an event `length` samples long
    (`told_at`: from the raise, every stride for EVERY_LOOK, then at doubling gaps), or the whole length
    for one that judges whole courses. A floor that holds healthy running at one look a segment lets
    it through at one of the many a causal monitor takes, so healthy running is judged as they are."""
    first = params.raise_windows * stride
    if not params.causal or stride <= 0 or length < first:
        return [length]
    return [first + j * stride for j in looks((length - first) // stride + 1)]


def _healthy_by_sensor(
    tracks: Sequence[dict[str, SensorTrack]],
    clean: Sequence[dict[str, np.ndarray]],
    length: int,
    statistic: Callable[[SensorTrack, int, int], float],
    params: MonitorParams,
) -> dict[str, list[float]]:
    """Per sensor, `statistic(track, first sample, end)` of each healthy validation segment `length`
    long that has a window of healthy running before it, at its worst over the ends the monitor judges
    it at (`looked_at`)."""
    return {
        sensor: [
            max(statistic(t, a, a + n) for n in looked_at(length, _stride(t), params))
            for t, a in _segments(tracks, clean, length, lead=True, sensors=(sensor,))
        ]
        for sensor in SENSORS
    }


def _raised(
    floor: Callable[[list[float]], float], healthy: dict[str, list[float]]
) -> tuple[float, dict[str, float]]:
    """`floor` of every sensor's healthy values pooled, and per sensor the higher of that and `floor` of
    its own: a sensor whose healthy running reaches further gets a higher floor, none a lower one."""
    pooled = floor([value for values in healthy.values() for value in values])
    return pooled, {sensor: max(pooled, floor(values)) for sensor, values in healthy.items()}


def _event_length(events: pd.DataFrame) -> int:
    return max(int(np.median(events["end"] - events["start"])), MIN_SIGNATURE_SAMPLES)


def _segments(tracks, clean, length: int, lead: bool = False, sensors: Sequence[str] = SENSORS):
    """(track, first sample) of every healthy validation segment `length` long, tiled without overlap
    over each of `sensors`' clean runs; with `lead`, only after a window of the run."""
    for t, c in zip(tracks, clean, strict=True):
        for sensor in sensors:
            skip = t[sensor].window if lead else 0
            for first, end in zip(*_runs(c[sensor]), strict=True):
                for a in range(first + skip, end - length + 1, length):
                    yield t[sensor], a


def _weaker(own: pd.Series, healthy: list[float], rate: float) -> float:
    """The lower of the events' `rate` quantile and healthy running's 1 - `rate` quantile."""
    low = _lower(own, rate)
    return min(low, float(np.quantile(healthy, 1.0 - rate))) if healthy else low


def _lower(values: pd.Series, rate: float) -> float:
    """The `rate` quantile (the lower value) of `values`; 0 where there are none."""
    return float(np.quantile(values.to_numpy(float), rate, method="lower")) if len(values) else 0.0


def _clean(healthy: np.ndarray, grace: int) -> np.ndarray:
    """Healthy samples that are not within `grace` samples after a labelled fault."""
    faulty = ~np.asarray(healthy, bool)
    after = np.convolve(faulty.astype(np.int64), np.ones(grace + 1, np.int64))[: len(faulty)] > 0
    return ~after


def _wholly(clean: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Whether each span [start, end) lies wholly in clean samples."""
    count = np.r_[0, np.cumsum(clean)]
    return count[ends] - count[starts] == ends - starts


def _longest_repeat(reading: np.ndarray, clean: np.ndarray) -> int:
    """The longest run of equal readings wholly in clean samples."""
    starts, ends = repeats(reading)
    inside = _wholly(clean, starts, ends)
    return int((ends - starts)[inside].max()) if inside.any() else 0


def _labelled_events(
    track: SensorTrack, span: Interval, calibration: SensorCalibration, monitor: Monitor, labels: np.ndarray
) -> pd.DataFrame:
    """The window events that overlap a labelled fault of the sensor and no pinned or frozen reading (the
    reading decides the type itself), each with the label most of its faulty samples carry. A spike the
    fast path saw stays in: the unknown rules are for the window events it does not see, a noise burst
    the windows call a spike among them, and its own events are what they are set from."""
    windowed = window_events(track, calibration, monitor)
    fast = reading_events(track, span, calibration.frozen_samples, monitor)
    labels = np.asarray(labels)
    covered = np.zeros(len(track.reading), bool)
    for start, end in fast[["start", "end"]].to_numpy(np.int64):
        covered[start:end] = True
    kept = []
    for start, end in windowed[["start", "end"]].to_numpy(np.int64):
        faulty = labels[start:end][labels[start:end] != NORMAL]
        if faulty.size and not covered[start:end].any():
            kinds, counts = np.unique(faulty, return_counts=True)
            kept.append(str(kinds[np.argmax(counts)]))
        else:
            kept.append(None)
    return windowed.assign(labelled=kept).dropna(subset=["labelled"]).reset_index(drop=True)


def _false(events: pd.DataFrame, healthy: np.ndarray, grace: int) -> int:
    """Events that touch no labelled fault of the sensor (nor its grace after)."""
    spans = events[["start", "end"]].to_numpy(np.int64)
    return int(_wholly(_clean(healthy, grace), spans[:, 0], spans[:, 1]).sum())
