"""Live alarms: each alarm the monitor raises, reported with the fed rows that bring the sample it is known at.

A causal monitor (`Monitor.causal`) raises an alarm at a sample, `known`, on the recording up to it: the
alarms of a recording cut at any sample are the whole recording's known by then (tests/test_monitor.py).
So a stream can report each alarm as the batch run dates it: at each sample, the events of the recording
up to it that were not known before. Evaluating the monitor over the whole past at every feed would cost
more with every hour, and almost always find nothing. `LiveMonitor` takes the new rows in steps of at
most a stride (one window end each) and evaluates a sensor only at a step where the step could raise an
alarm on it (`_could_raise`: a window over its threshold at a look of an alarm span not yet raised, the
reading at an end of its range or repeating, a lone residual sample past the spike threshold, or any
window over the threshold of a waiting span whose onset a loop sensor's fault may mask), and then over
a horizon that holds what the evaluation reads: the spans from the window before them (their onset fits
read that far), and `pad` samples for the fast paths and the loop masking. A step's cost is bounded by
the open event, not by the history.

What it reports is the event as known at its raise: its type and confidence on the course so far. The
batch run (and `StreamingDiagnoser.close()`) types an event on its whole course, so the type can differ;
the onset and the raise are the same.

An alarm raised stands until the batch run's `cleared_at`, and is reported cleared with the rows that
bring it. Its clear can only come at a step where the last of its events' can: the `clear_windows`-th
window under the threshold after one over it ends there, a spike's gap passes, or the reading leaves an
end of its range or ends a frozen run (`_could_clear`). Only there is the sensor evaluated for it. While
an alarm stands, every evaluation of its sensor reads from before its onset and every span seen since
its raise (`_reading_from`), so that it sees the alarm whole, and those samples are held.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view

from aerofdi.channels import CLASSES, SENSORS
from aerofdi.diagnoser.core import NORMAL_INDEX, PROBABILITIES
from aerofdi.diagnoser.monitor import (
    Monitor,
    SensorTrack,
    alarm_spans,
    is_look,
    loop_masks,
    quiet_around,
    repeats,
    sensor_events,
    spike_deviation,
    spike_scale_at,
    spike_wait,
    with_confidence,
)
from aerofdi.schema import Interval

ALARM_COLUMNS = ["sensor", "kind", "start", "start_time", "confidence", "detected_at"]
ALARM_TYPES = {"sensor": "str", "kind": "str", "start": np.int64} | dict.fromkeys(ALARM_COLUMNS[3:], float)
CLEAR_COLUMNS = ["sensor", "start", "start_time", "cleared_at"]  # the alarm by its sensor and onset
CLEAR_TYPES = {c: ALARM_TYPES.get(c, float) for c in CLEAR_COLUMNS}


def no_alarms() -> pd.DataFrame:
    """No alarm, in ALARM_COLUMNS typed as the batch run's intervals are."""
    return pd.DataFrame(columns=ALARM_COLUMNS).astype(ALARM_TYPES)


def no_clears() -> pd.DataFrame:
    """No alarm cleared, in CLEAR_COLUMNS."""
    return pd.DataFrame(columns=CLEAR_COLUMNS).astype(CLEAR_TYPES)


class _Rows:
    """The fed samples from `first` on, in one growing block: per sample the time and, per sensor
    (SENSORS order), the reading, the residual and the prediction. Held in place, so that `get` is a
    view; the block is compacted (and doubled where it must) when it is full."""

    def __init__(self, capacity: int = 4096):
        self.first = self.n = self._offset = 0  # first held, samples fed, the block's first sample
        self._block = np.empty((capacity, 1 + 3 * len(SENSORS)))

    def append(
        self, time: np.ndarray, reading: np.ndarray, residual: np.ndarray, prediction: np.ndarray
    ) -> None:
        rows = len(time)
        if self.n + rows - self._offset > len(self._block):
            kept = self._block[self.first - self._offset : self.n - self._offset]
            size = max(len(self._block), 2 * (len(kept) + rows))
            block = np.empty((size, self._block.shape[1])) if size > len(self._block) else self._block
            block[: len(kept)] = kept  # moves down: a copy where the two overlap is still right
            self._block, self._offset = block, self.first
        at = self.n - self._offset
        self._block[at : at + rows] = np.column_stack([time, reading, residual, prediction])
        self.n += rows

    def get(self, lo: int, hi: int) -> tuple[np.ndarray, ...]:
        """(time, reading, residual, prediction) of samples [lo, hi), lo not before `first` (views)."""
        rows, k = self._block[lo - self._offset : hi - self._offset], len(SENSORS)
        return rows[:, 0], rows[:, 1 : 1 + k], rows[:, 1 + k : 1 + 2 * k], rows[:, 1 + 2 * k :]

    def drop_before(self, first: int) -> None:
        self.first = max(self.first, first)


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


def _told_in(flags: np.ndarray, length: int, first: int) -> np.ndarray:
    """Per column of `flags` (samples, sensors), whether a run of `length` flagged samples in a row
    reaches that length at or after row `first`: the sample that tells a pinned or frozen reading."""
    if length <= 0:
        return flags[first:].any(axis=0)
    if len(flags) < length:  # the recording's first samples: no run that long yet
        return np.zeros(flags.shape[1], bool)
    window = sliding_window_view(flags, length, axis=0).all(axis=-1)  # rows t .. t + length - 1 flagged
    before = np.r_[np.zeros((1, flags.shape[1]), bool), flags[:-length]]  # the sample before each run
    onset = window & ~before[: len(window)]
    return onset[max(first - length + 1, 0) :].any(axis=0)


class LiveMonitor:
    """Feed a recording's rows and their windows in time order (`feed`); each call returns the alarms they
    raise (ALARM_COLUMNS) and those they clear (CLEAR_COLUMNS), each as the batch run dates it."""

    def __init__(self, monitor: Monitor, ranges: dict[str, Interval], window: int, stride: int):
        if not monitor.causal:
            raise ValueError(
                "this monitor judges each event on its whole course (calibrated before `causal`): it "
                "raises no alarm live; re-run the pipeline's `calibrate` stage for one that does"
            )
        self.monitor, self.ranges, self.window, self.stride = monitor, ranges, window, stride
        spike = monitor.spike
        self._spike_reach = 0 if spike is None else spike_wait(monitor)  # from a spike to when it is known
        frozen = max(c.frozen_samples for c in monitor.sensors.values())
        fast = max(frozen, monitor.pinned_samples)
        # before a step (or the window before a span), what an evaluation reads: a loop sensor's fault
        # that masks the step (its masking lasts `settle_samples` after it, and it must be seen whole
        # for as long as it takes to tell), and a spike's group (one spike every gap at most) with the
        # running medians and the neighbours of its first
        gap = 0 if spike is None else spike.gap_samples
        self.pad = monitor.settle_samples + 2 * fast + 2 * gap + 2 * (self._spike_reach + 1) + stride
        calibrations = [monitor.sensors[s] for s in SENSORS]
        self._frozen = np.array([c.frozen_samples for c in calibrations])
        margins = [monitor.range_margin * (ranges[s].max - ranges[s].min) for s in SENSORS]
        self._low = np.array([ranges[s].min + m for s, m in zip(SENSORS, margins, strict=True)])
        self._high = np.array([ranges[s].max - m for s, m in zip(SENSORS, margins, strict=True)])
        # the sensors with a spike path (SENSORS indices), and each one's calibration
        self._spiking = [j for j, c in enumerate(calibrations) if spike and c.spike_scale > 0]
        self._calibrations = calibrations
        self._rows = _Rows()
        self._windows = {s: _Windows() for s in SENSORS}
        # per loop sensor, the end of the last step at which a fast path could raise an alarm on it
        self._loop_fault = dict.fromkeys(monitor.loop_sensors, -(10**12))
        # per sensor, the alarms raised and not yet cleared: (onset, its time); and the samples that
        # could be spikes in the last gap (a spike alarm clears a gap after its last spike)
        self._standing: dict[str, list[tuple[int, float]]] = {s: [] for s in SENSORS}
        # while one stands, the first window (an index among all the sensor's) an evaluation reads: every
        # span seen since its raise, so that an event that joined it is seen whole (`_reading_from`)
        self._since: dict[str, int | None] = dict.fromkeys(SENSORS)
        self._spikes = {s: np.empty(0, np.int64) for s in SENSORS}
        self.evaluations = 0  # the monitor's runs over a sensor's horizon, all feeds together: the work done

    @property
    def held(self) -> int:
        """Samples held for later evaluations: `pad` and a stride, and an open alarm span's or a standing
        alarm's."""
        return self._rows.n - self._rows.first

    def feed(
        self,
        time: np.ndarray,
        reading: np.ndarray,
        residual: np.ndarray,
        prediction: np.ndarray,
        windows: pd.DataFrame,
    ) -> tuple[pd.DataFrame | None, pd.DataFrame | None]:
        """New rows (readings in physical units, residuals and predictions normalised, columns in SENSORS
        order) and the windows they complete (WINDOW_COLUMNS; all end within the samples fed); the
        alarms they raise (ALARM_COLUMNS) and those they clear (CLEAR_COLUMNS), each None where there
        is none (most feeds: a frame costs)."""
        done = self._rows.n
        self._rows.append(time, reading, residual, prediction)
        if len(windows):
            self._add_windows(windows)
        raised, cleared, a = [], [], done
        while a < self._rows.n:  # steps that end on the stride grid: one window end each at most
            b = min((a // self.stride + 1) * self.stride, self._rows.n)
            fast, known = self._fast_paths(a, b)
            for loop in self._loop_fault:  # where the controller's sensors last read a fault (or spiked)
                if fast[SENSORS.index(loop)]:
                    self._loop_fault[loop] = b
            for j, sensor in enumerate(SENSORS):
                if self._could_raise(sensor, a, b, bool(known[j])):
                    raised.append(self._raised(sensor, a, b))
                if self._could_clear(sensor, j, a, b):  # after: a reading pinned for a moment clears at once
                    cleared.extend(self._cleared(sensor, b))
            a = b
        self._forget()
        raised = [r for r in raised if len(r)]
        return (
            pd.concat(raised, ignore_index=True).astype(ALARM_TYPES) if raised else None,
            pd.DataFrame(cleared, columns=CLEAR_COLUMNS).astype(CLEAR_TYPES) if cleared else None,
        )

    def _add_windows(self, windows: pd.DataFrame) -> None:
        """Each sensor's new windows, in order of their start (as arrays: a feed's frame costs more)."""
        # column by column: selecting the columns as a frame first costs twice as much
        numbers = np.column_stack([windows[c].to_numpy(float) for c in ("start", "end", *PROBABILITIES)])
        order = np.argsort(numbers[:, 0], kind="stable")
        numbers, sensors = numbers[order], windows["sensor"].to_numpy()[order]
        for sensor, held in self._windows.items():
            mine = numbers[sensors == sensor]
            if not len(mine):
                continue
            over = 1.0 - mine[:, 2 + NORMAL_INDEX] >= self.monitor.sensors[sensor].threshold
            held.starts = np.concatenate([held.starts, mine[:, 0].astype(np.int64)])
            held.ends = np.concatenate([held.ends, mine[:, 1].astype(np.int64)])
            held.probabilities = np.concatenate([held.probabilities, mine[:, 2:]])
            held.over = np.concatenate([held.over, over])

    def _spans(self, sensor: str, b: int) -> list[tuple[int, int, int]]:
        """The (first, raised, last) windows (held indices) of the sensor's alarm spans among the windows
        that end by sample `b` that are still open or whose alarm could stand into the samples an
        evaluation at `b` reads (its `clears`), in order."""
        held = self._windows[sensor]
        count = int(np.searchsorted(held.ends, b, side="right"))
        spans = alarm_spans(held.over[:count], self.monitor.raise_windows, self.monitor.clear_windows)
        clears = self.window + self.monitor.clear_windows * self.stride
        return [
            span
            for span in spans
            if count - 1 - span[2] < self.monitor.clear_windows
            or held.starts[span[2]] + clears > b - self.stride - self.pad
        ]

    def _waiting(self, sensor: str, b: int, spans: list[tuple[int, int, int]]) -> tuple[int, int, int] | None:
        """Of the sensor's `spans` by sample `b`, the open one whose alarm has not been raised; else None."""
        held = self._windows[sensor]
        if not spans or held.first + spans[-1][0] == held.told:
            return None
        count = int(np.searchsorted(held.ends, b, side="right"))
        return spans[-1] if count - 1 - spans[-1][2] < self.monitor.clear_windows else None

    def _masked(self, sensor: str, first: int) -> bool:
        """Whether a loop sensor's fault may mask the onset of the sensor's span from held window `first`
        (a superset: the last fault of each is held, at or after the onset less the settling)."""
        onset = int(self._windows[sensor].ends[first]) - self.stride
        since = onset - self.monitor.settle_samples - self.stride
        return any(at >= since for loop, at in self._loop_fault.items() if loop != sensor)

    def _could_raise(self, sensor: str, a: int, b: int, fast: bool) -> bool:
        """Whether the step [a, b) could raise an alarm on the sensor (never False where it does); `fast`:
        whether a fast path could (`_fast_paths`)."""
        if fast:
            return True
        held = self._windows[sensor]
        new = np.flatnonzero((held.ends > a) & (held.ends <= b) & held.over)
        if not new.size:  # most steps: no window over the threshold ends in it, and the spans are not read
            return False
        span = self._waiting(sensor, b, self._spans(sensor, b))
        if span is None:
            return False
        first, raised, last = span
        new = new[(new >= raised) & (new <= last)]
        if not new.size:
            return False
        # a masked span is told at the first window over the threshold that reaches past the masking's
        # end, a look or not; else at a look
        return self._masked(sensor, first) or any(
            is_look(int(np.count_nonzero(held.over[raised : k + 1])) - 1) for k in new
        )

    def _fast_paths(self, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Per sensor (SENSORS order), whether its fast paths fire in [a, b), and whether they could raise
        an alarm there. They fire where the reading touches an end of its range or repeats
        `frozen_samples` times in a row into the step, or a residual sample whose spike would be known
        then passes the spike threshold (those samples are kept a gap, for `_could_clear`). They could
        raise where a spike does, or where the reading's run at a range end or of equal samples reaches
        the length that tells it (`pinned_samples`, `frozen_samples`) in the step: a longer run was
        told before, and its later samples raise nothing."""
        reach = max(self._frozen.max(), self.monitor.pinned_samples)
        lo = max(a - reach, self._rows.first)
        reading = self._rows.get(lo, b)[1]
        low, high = reading <= self._low, reading >= self._high
        hit = (low | high)[a - lo :].any(axis=0)
        known = _told_in(low, self.monitor.pinned_samples, a - lo)
        known |= _told_in(high, self.monitor.pinned_samples, a - lo)
        same = np.r_[np.zeros((1, len(SENSORS)), bool), np.diff(reading, axis=0) == 0]
        for j in np.flatnonzero(same[a - lo :].any(axis=0)):
            starts, stops = repeats(reading[:, j])
            hit[j] |= bool(np.any((stops - starts >= self._frozen[j]) & (stops > a - lo)))
            known[j] |= bool(_told_in(same[:, j : j + 1], self._frozen[j] - 1, a - lo)[0])
        rule = self.monitor.spike
        first, stop = a - self._spike_reach, b - self._spike_reach  # the first samples of those spikes
        if rule is None or stop <= 0:
            return hit, known
        # the deviations about each candidate that `quiet_around` reads: its neighbours either side,
        # each with its running median's samples; the last of them is b - 1
        lo = max(first - self._spike_reach, self._rows.first)
        _, _, residual, prediction = self._rows.get(lo, b)
        deviations = spike_deviation(residual[:, self._spiking], rule)  # one pass for them all
        for deviation, j in zip(deviations.T, self._spiking, strict=True):
            calibration = self._calibrations[j]
            scale = spike_scale_at(calibration, prediction[:, j])
            candidates = slice(max(first - lo, 0), stop - lo)
            limit = calibration.spike_threshold * scale[candidates]
            at = candidates.start + np.flatnonzero(deviation[candidates] > limit)
            spikes = lo + quiet_around(deviation, at, rule, scale) if at.size else at
            if spikes.size:  # kept for a gap: an alarm of spikes clears a gap after its last
                hit[j] = known[j] = True
                held, wait = self._spikes[SENSORS[j]], max(rule.gap_samples, self._spike_reach + 1)
                self._spikes[SENSORS[j]] = np.r_[held[held + wait >= a], spikes]
        return hit, known

    def _could_clear(self, sensor: str, j: int, a: int, b: int) -> bool:
        """Whether the step [a, b) could clear an alarm standing on the sensor (never False where it
        does): the `clear_windows`-th window under the threshold after one over it ends in it, a gap
        passes since a sample that could be a spike, or the reading leaves an end of its range (each end
        apart: a short circuit can turn into an open one) or a run of `frozen_samples` equal samples in
        it (a pinned or frozen reading's alarm stands to its end; shorter repeats, as a quantised
        reading has, end no alarm)."""
        if not self._standing[sensor]:
            return False
        held, quiet = self._windows[sensor], self.monitor.clear_windows
        for k in np.flatnonzero((held.ends > a) & (held.ends <= b)):
            if k >= quiet and held.over[k - quiet] and not held.over[k - quiet + 1 : k + 1].any():
                return True
        if self.monitor.spike is not None:  # a gap after the last spike, or (a gap that short) once told
            spikes = self._spikes[sensor]
            passed = np.r_[spikes + self.monitor.spike.gap_samples, spikes + self._spike_reach + 1]
            if np.any((passed >= a) & (passed < b)):
                return True
        lo = max(a - int(self._frozen[j]) - 1, self._rows.first)
        reading = self._rows.get(lo, b)[1][:, j]
        left = [(end[:-1] & ~end[1:]).any() for end in (reading <= self._low[j], reading >= self._high[j])]
        starts, stops = repeats(reading)  # a frozen run ends at its first differing sample, in the step
        frozen = (stops - starts >= self._frozen[j]) & (stops + lo >= a) & (stops < len(reading))
        return bool(any(left) or frozen.any())

    def _raised(self, sensor: str, a: int, b: int) -> pd.DataFrame:
        """The sensor's events of the recording up to sample `b` that are known in [a, b), with their times."""
        held, spans = self._windows[sensor], self._spans(sensor, b)
        span = self._waiting(sensor, b, spans)
        events, time, h = self._evaluated(sensor, a, b, self._reading_from(sensor, spans))
        new = events[(events["known"] >= a) & (events["known"] < b)]
        if span is not None and not self._masked(sensor, span[0]):
            # an alarm over the span's onset: nothing the span brings later raises another (a masked
            # one's event may start where the masking ends, apart from what covered the onset)
            onset = int(held.ends[span[0]]) - self.stride
            if np.any((events["start"] <= onset) & (events["end"] > onset)):
                held.told = held.first + span[0]
        starts = new["start"].to_numpy(np.int64)
        self._standing[sensor].extend(zip(starts.tolist(), time[starts - h].tolist(), strict=True))
        if starts.size:
            self._since[sensor] = held.first + self._reading_from(sensor, spans)
        return pd.DataFrame(
            {
                "sensor": sensor,
                "kind": new["kind"].to_numpy(),
                "start": starts,
                "start_time": time[starts - h],
                "confidence": new["confidence"].to_numpy(float),
                "detected_at": time[new["known"].to_numpy(np.int64) - h],
            }
        )

    def _cleared(self, sensor: str, b: int) -> list[tuple]:
        """The sensor's standing alarms that the recording up to sample `b` has cleared (CLEAR_COLUMNS
        rows), seen whole (`_reading_from`)."""
        standing, spans = self._standing[sensor], self._spans(sensor, b)
        events, time, h = self._evaluated(sensor, self._onset(sensor), b, self._reading_from(sensor, spans))
        clears = dict(zip(events["start"].tolist(), events["clears"].tolist(), strict=True))
        done = [(start, t) for start, t in standing if clears.get(start, b) < b]
        self._standing[sensor] = [alarm for alarm in standing if alarm not in done]
        if not self._standing[sensor]:
            self._since[sensor] = None
        return [(sensor, start, t, float(time[clears[start] - h])) for start, t in done]

    def _onset(self, sensor: str) -> int:
        """The earliest onset of the sensor's standing alarms (there is one)."""
        return min(start for start, _ in self._standing[sensor])

    def _reading_from(self, sensor: str, spans: list[tuple[int, int, int]]) -> int | None:
        """The held window an evaluation of the sensor reads from (None: none, `pad` before the step):
        the one before the spans, and while an alarm stands, before its onset and every span seen
        since its raise: an event that joined it, begun before it, is then read whole."""
        held = self._windows[sensor]
        first = [max(spans[0][0] - 1, 0)] if spans else []
        if self._standing[sensor]:
            onset = self._onset(sensor)
            first.append(max(int(np.searchsorted(held.ends, onset, side="right")) - 1, 0))
            if self._since[sensor] is not None:
                first.append(self._since[sensor] - held.first)
        return min(first) if first else None

    def _evaluated(
        self, sensor: str, a: int, b: int, before: int | None
    ) -> tuple[pd.DataFrame, np.ndarray, int]:
        """The sensor's events (EVENT_COLUMNS, in samples of the recording) of the recording up to sample
        `b`, over the horizon from `pad` before `a` or before held window `before`; the horizon's times
        and its first sample."""
        held = self._windows[sensor]
        self.evaluations += 1
        count = int(np.searchsorted(held.ends, b, side="right"))
        before = count if before is None else before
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
        loops = [s for s in self.monitor.loop_sensors if s != sensor]
        # where no loop sensor's fast path fired in the horizon, nothing masks
        mask = np.zeros(len(time), bool)
        if any(self._loop_fault[s] > h for s in loops):
            tracks = {sensor: mine} | {s: track(s) for s in loops}
            mask = loop_masks(tracks, self.ranges, self.monitor)[sensor]
        calibration = self.monitor.sensors[sensor]
        events = with_confidence(
            sensor_events(mine, self.ranges[sensor], calibration, self.monitor, mask), self.monitor
        )
        return events.assign(**{c: events[c] + h for c in ("start", "end", "known", "clears")}), time, h

    def _forget(self) -> None:
        """Drop the windows and samples no later evaluation reads."""
        keep = self._rows.n - self.pad - self.stride
        for sensor, held in self._windows.items():
            spans = self._spans(sensor, self._rows.n)
            if spans:
                cut = max(spans[0][0] - 1, 0)
            else:  # from the window before the trailing run over the threshold: it may become a span
                under = np.flatnonzero(~held.over)
                cut = int(under[-1]) if under.size else 0
            if self._standing[sensor]:  # what an evaluation reads while an alarm stands (`_reading_from`)
                first = self._reading_from(sensor, spans)
                self._since[sensor] = held.first + first
                cut = min(cut, first)
                keep = min(keep, self._onset(sensor) - self.pad)
            if cut > 0:
                held.starts, held.ends = held.starts[cut:], held.ends[cut:]
                held.probabilities, held.over = held.probabilities[cut:], held.over[cut:]
                held.first += cut
            if held.starts.size:
                keep = min(keep, int(held.starts[0]) - self.pad)
        self._rows.drop_before(keep)
