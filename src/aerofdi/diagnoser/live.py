"""Live alarms: each alarm the monitor raises, reported with the fed rows that bring the sample it is known at.

A causal monitor (`Monitor.causal`) raises an alarm at a sample, `known`, on the recording up to it: the
alarms of a recording cut at any sample are the whole recording's known by then (tests/test_monitor.py).
So a stream can report each alarm as the batch run dates it: at each sample, the events of the recording
up to it that were not known before. Evaluating the monitor over the whole past at every feed would cost
more with every hour, and almost always find nothing. `LiveMonitor` takes the new rows in steps of at
most a stride (one window end each) and evaluates a sensor only at a step where the step could raise an
alarm on it (`_could_raise`: a window over its threshold at a look of an alarm span not yet raised, the
reading at an end of its range or repeating, a residual sample past the spike threshold, or a loop
sensor's reading fault while a span waits), and then over a horizon that holds what the evaluation
reads: the span from the window before it (its onset fits read that far), and `pad` samples for the
fast paths and the loop masking. A step's cost is bounded by the open event, not by the history.

What it reports is the event as known at its raise: its type and confidence on the course so far. The
batch run (and `StreamingDiagnoser.close()`) types an event on its whole course, so the type can differ;
the onset and the raise are the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from aerofdi.channels import CLASSES, NORMAL, SENSORS
from aerofdi.diagnoser.monitor import (
    Monitor,
    SensorTrack,
    alarm_spans,
    is_look,
    loop_masks,
    repeats,
    sensor_events,
    spike_deviation,
    with_confidence,
)
from aerofdi.schema import Interval

ALARM_COLUMNS = ["sensor", "kind", "start", "start_time", "confidence", "detected_at"]
ALARM_TYPES = {"sensor": "str", "kind": "str", "start": np.int64} | dict.fromkeys(ALARM_COLUMNS[3:], float)


def no_alarms() -> pd.DataFrame:
    """No alarm, in ALARM_COLUMNS typed as the batch run's intervals are."""
    return pd.DataFrame(columns=ALARM_COLUMNS).astype(ALARM_TYPES)


_NORMAL = CLASSES.index(NORMAL)


@dataclass
class _Rows:
    """The fed samples from `first` on, in the blocks they came in: time, and per sensor (columns in
    SENSORS order) the reading, the residual and the prediction."""

    first: int = 0
    blocks: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    n: int = 0  # samples fed

    def append(
        self, time: np.ndarray, reading: np.ndarray, residual: np.ndarray, prediction: np.ndarray
    ) -> None:
        self.blocks.append((self.n, time, reading, residual, prediction))
        self.n += len(time)

    def get(self, lo: int, hi: int) -> tuple[np.ndarray, ...]:
        """(time, reading, residual, prediction) of samples [lo, hi), lo not before `first`."""
        parts = [b for b in self.blocks if b[0] < hi and b[0] + len(b[1]) > lo]
        return tuple(
            np.concatenate([b[k][max(lo - b[0], 0) : hi - b[0]] for b in parts]) for k in range(1, 5)
        )

    def drop_before(self, first: int) -> None:
        """Forget the samples before `first`; the rest held as one block once they are many (one-row feeds)."""
        self.first = max(self.first, first)
        self.blocks = [b for b in self.blocks if b[0] + len(b[1]) > self.first]
        if len(self.blocks) > 64:
            start = self.blocks[0][0]
            self.blocks = [(start, *self.get(start, self.n))]


@dataclass
class _Windows:
    """One sensor's classified windows from `first` (an index among all its windows) on: their starts,
    ends and whether each is over the sensor's threshold; `told`, the first window of the span whose
    alarm has been reported (-1: none)."""

    starts: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    ends: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    probabilities: np.ndarray = field(default_factory=lambda: np.empty((0, len(CLASSES))))
    over: np.ndarray = field(default_factory=lambda: np.empty(0, bool))
    first: int = 0
    told: int = -1


class LiveMonitor:
    """Feed a recording's rows and their windows in time order (`feed`); each call returns the alarms they
    raise (ALARM_COLUMNS), each as the batch run dates it."""

    def __init__(self, monitor: Monitor, ranges: dict[str, Interval], window: int, stride: int):
        if not monitor.causal:
            raise ValueError(
                "this monitor judges each event on its whole course (calibrated before `causal`): it "
                "raises no alarm live; re-run the pipeline's `calibrate` stage for one that does"
            )
        self.monitor, self.ranges, self.window, self.stride = monitor, ranges, window, stride
        spike = monitor.spike
        self._spike_reach = 0 if spike is None else spike.guard_samples + spike.median_samples // 2
        frozen = max(c.frozen_samples for c in monitor.sensors.values())
        fast = max(frozen, monitor.pinned_samples)
        # before a step (or the window before a span), what an evaluation reads: a loop sensor's fault
        # that masks the step (its masking lasts `settle_samples` after it, and it must be seen whole
        # for as long as it takes to tell), and a spike's group (one spike every gap at most) with the
        # running medians and the neighbours of its first
        gap = 0 if spike is None else spike.gap_samples
        self.pad = monitor.settle_samples + 2 * fast + 2 * gap + 2 * (self._spike_reach + 1) + stride
        self._rows = _Rows()
        self._windows = {s: _Windows() for s in SENSORS}
        # per loop sensor, the end of the last step whose reading touched a range end or repeated
        self._loop_fault = dict.fromkeys(monitor.loop_sensors, -(10**12))
        self.evaluations = 0  # the monitor's runs over a sensor's horizon, all feeds together: the work done

    @property
    def held(self) -> int:
        """Samples held for later evaluations: `pad` and a stride, and an open alarm span's."""
        return self._rows.n - self._rows.first

    def feed(
        self,
        time: np.ndarray,
        reading: np.ndarray,
        residual: np.ndarray,
        prediction: np.ndarray,
        windows: pd.DataFrame,
    ) -> pd.DataFrame:
        """New rows (readings in physical units, residuals and predictions normalised, columns in SENSORS
        order) and the windows they complete (WINDOW_COLUMNS; all end within the samples fed)."""
        done = self._rows.n
        self._rows.append(
            np.asarray(time, float), *(np.asarray(a, float) for a in (reading, residual, prediction))
        )
        for sensor, mine in windows.groupby("sensor", sort=False):
            self._add_windows(str(sensor), mine.sort_values("start", kind="stable"))
        raised, a = [], done
        while a < self._rows.n:  # steps that end on the stride grid: one window end each at most
            b = min((a // self.stride + 1) * self.stride, self._rows.n)
            for loop in self._loop_fault:  # where the controller's sensors last read a fault
                if self._reading_fault(loop, a, b, self.monitor.sensors[loop].frozen_samples):
                    self._loop_fault[loop] = b
            for sensor in SENSORS:
                if self._could_raise(sensor, a, b):
                    raised.append(self._raised(sensor, a, b))
            a = b
        self._forget()
        return pd.concat([no_alarms(), *raised], ignore_index=True).astype(ALARM_TYPES)

    def _add_windows(self, sensor: str, mine: pd.DataFrame) -> None:
        held, threshold = self._windows[sensor], self.monitor.sensors[sensor].threshold
        probabilities = mine[[f"p_{c}" for c in CLASSES]].to_numpy(float)
        held.starts = np.r_[held.starts, mine["start"].to_numpy(np.int64)]
        held.ends = np.r_[held.ends, mine["end"].to_numpy(np.int64)]
        held.probabilities = np.r_[held.probabilities, probabilities]
        held.over = np.r_[held.over, 1.0 - probabilities[:, _NORMAL] >= threshold]

    def _span(self, sensor: str, b: int) -> tuple[int, int, int] | None:
        """The (first, raised, last) windows (held indices) of the sensor's last alarm span among the windows
        that end by sample `b`, where it is still open or its event could reach the samples an evaluation
        at `b` reads; else None."""
        held = self._windows[sensor]
        count = int(np.searchsorted(held.ends, b, side="right"))
        spans = alarm_spans(held.over[:count], self.monitor.raise_windows, self.monitor.clear_windows)
        if not spans:
            return None
        last = spans[-1][2]
        still_open = count - 1 - last < self.monitor.clear_windows
        reaching = held.starts[last] + self.window > b - self.stride - self.pad
        return spans[-1] if still_open or reaching else None

    def _could_raise(self, sensor: str, a: int, b: int) -> bool:
        """Whether the step [a, b) could raise an alarm on the sensor (never False where it does)."""
        span, held, j = self._span(sensor, b), self._windows[sensor], SENSORS.index(sensor)
        waiting = span is not None and held.first + span[0] != held.told
        if waiting:
            raised = span[1]
            new = np.flatnonzero((held.ends > a) & (held.ends <= b) & held.over)
            new = new[(new >= raised) & (new <= span[2])]
            if any(is_look(int(np.count_nonzero(held.over[raised : k + 1])) - 1) for k in new):
                return True
        frozen = self.monitor.sensors[sensor].frozen_samples
        if self._reading_fault(sensor, a, b, frozen) or self._spiking(sensor, j, a, b):
            return True
        # a loop sensor's fault may have masked the span: it is told at the first window over the
        # threshold that reaches past the masking's end, a window after it, maybe at no look
        lead = self.monitor.settle_samples + self.window + 2 * self.stride
        return waiting and any(
            b - self._loop_fault[loop] <= lead for loop in self._loop_fault if loop != sensor
        )

    def _reading_fault(self, sensor: str, a: int, b: int, frozen: int) -> bool:
        """Whether the reading over [a, b) touches an end of its range, or repeats `frozen` times in a row
        reaching into it."""
        j, span = SENSORS.index(sensor), self.ranges[sensor]
        lo = max(a - frozen + 1, self._rows.first)
        reading = self._rows.get(lo, b)[1][:, j]
        margin = self.monitor.range_margin * (span.max - span.min)
        ends = reading[max(a - lo, 0) :]
        if np.any(ends <= span.min + margin) or np.any(ends >= span.max - margin):
            return True
        starts, stops = repeats(reading)
        return bool(np.any(stops - starts >= frozen))

    def _spiking(self, sensor: str, j: int, a: int, b: int) -> bool:
        """Whether a residual sample whose spike would be known in [a, b) is past the spike threshold."""
        rule, calibration = self.monitor.spike, self.monitor.sensors[sensor]
        if rule is None or calibration.spike_scale <= 0:
            return False
        half = rule.median_samples // 2
        first, stop = a - self._spike_reach, b - self._spike_reach  # the spikes' first samples
        if stop <= 0:
            return False
        lo = max(first - half, self._rows.first)
        deviation = spike_deviation(self._rows.get(lo, stop + half)[2][:, j], rule)
        return bool(
            np.any(
                deviation[max(first - lo, 0) : stop - lo]
                > calibration.spike_threshold * calibration.spike_scale
            )
        )

    def _raised(self, sensor: str, a: int, b: int) -> pd.DataFrame:
        """The sensor's events of the recording up to sample `b` that are known in [a, b), with their times."""
        held, span = self._windows[sensor], self._span(sensor, b)
        self.evaluations += 1
        count = int(np.searchsorted(held.ends, b, side="right"))
        before = count if span is None else max(span[0] - 1, 0)  # the windows from the one before the span
        h = max(min(int(held.starts[before]) if before < count else a, a) - self.pad, self._rows.first)
        time, reading, residual, prediction = self._rows.get(h, b)
        empty = (np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, len(CLASSES))))

        def track(s: str, windows=empty) -> SensorTrack:
            k = SENSORS.index(s)
            return SensorTrack(*windows, reading[:, k], residual[:, k], prediction[:, k])

        mine = track(
            sensor,
            (held.starts[before:count] - h, held.ends[before:count] - h, held.probabilities[before:count]),
        )
        tracks = {sensor: mine} | {s: track(s) for s in self.monitor.loop_sensors if s != sensor}
        mask = loop_masks(tracks, self.ranges, self.monitor)[sensor]
        calibration = self.monitor.sensors[sensor]
        events = with_confidence(
            sensor_events(mine, self.ranges[sensor], calibration, self.monitor, mask), self.monitor
        )
        events = events.assign(**{c: events[c] + h for c in ("start", "end", "known")})
        new = events[(events["known"] >= a) & (events["known"] < b)]
        if span is not None:  # an alarm over the span's onset: nothing the span brings later raises another
            onset = int(held.ends[span[0]]) - self.stride
            if np.any((events["start"] <= onset) & (events["end"] > onset)):
                held.told = held.first + span[0]
        return pd.DataFrame(
            {
                "sensor": sensor,
                "kind": new["kind"].to_numpy(),
                "start": new["start"].to_numpy(np.int64),
                "start_time": time[new["start"].to_numpy(np.int64) - h],
                "confidence": new["confidence"].to_numpy(float),
                "detected_at": time[new["known"].to_numpy(np.int64) - h],
            }
        )

    def _forget(self) -> None:
        """Drop the windows and samples no later evaluation reads."""
        keep = self._rows.n - self.pad - self.stride
        for sensor, held in self._windows.items():
            span = self._span(sensor, self._rows.n)
            if span is not None:
                cut = max(span[0] - 1, 0)
            else:  # from the window before the trailing run over the threshold: it may become a span
                under = np.flatnonzero(~held.over)
                cut = max(int(under[-1]) if under.size else 0, 0)
            if cut > 0:
                held.starts, held.ends = held.starts[cut:], held.ends[cut:]
                held.probabilities, held.over = held.probabilities[cut:], held.over[cut:]
                held.first += cut
            if held.starts.size:
                keep = min(keep, int(held.starts[0]) - self.pad)
        self._rows.drop_before(keep)
