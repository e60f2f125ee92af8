"""Streaming diagnosis: a recording fed in chunks in time order, each window decided once it is complete.

Latency: a window's decision comes with the chunk that brings its last sample, so a decision covers the
`window` samples before it (12.5 s at the defaults) and arrives at most one chunk after its last sample.
`close()` adds the window that ends at the last sample and returns the same Diagnosis as the batch run.

Why the results equal the batch run's: the batch run predicts in chunks of `chunk` samples
(`predictor.predict`), each from a pass of the recurrent network that starts `warmup` samples before it
from a zero state. A stream keeps each such pass open (`_Pass`): the rows a feed brings run on from the
state the last feed left, and an LSTM is causal, so each sample gets the batch run's prediction up to
float rounding, for the cost of the new rows once per pass that reads them (twice while the next
chunk's pass warms up, where `warmup` is under `chunk`, as at the defaults). The linear
model runs on from the state the last chunk left it in (`physics.simulation.simulate_from`), equal to the
batch run's simulation up to float rounding. So a chunk costs the same after ten hours as after ten
seconds (`predicted_rows`); the stream keeps the residuals' last window for the classifiers besides the
parts `close()` assembles.

A chunk is carried as arrays, not frames, from its check to its classification: the frames a batch run
builds once per recording cost a 1-s chunk (40 rows) more than its arithmetic (about 20 ms of 53 on a
2-core machine). The arrays are the frames' columns, computed by the same functions (the contract's
`recording_channels`, `Scaler.normalise`, `Baseline.remove`), and `close()` builds the frames once.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pandas as pd
import torch

from aerofdi.channels import INPUTS, SAMPLE_RATE_HZ, SENSORS, physics_column
from aerofdi.classifier.windows import residual_column
from aerofdi.data.contract import OPTIONAL, ContractError, Problem
from aerofdi.diagnoser.core import WINDOW_COLUMNS, Diagnoser, Diagnosis, checked_frame
from aerofdi.diagnoser.live import LiveMonitor, no_alarms, no_clears
from aerofdi.physics.linear_model import discretise
from aerofdi.physics.simulation import simulate_from
from aerofdi.predictor.data import FEATURES
from aerofdi.predictor.model import Predictor
from aerofdi.predictor.predict import PREDICTIONS


@dataclass
class _Pass:
    """One batch chunk's pass of the predictor, kept open from feed to feed: it predicts rows
    [keep, keep + chunk) and reads from `keep - warmup` (before the recording, its first row repeated, as
    `predictor.data.window_rows` has it)."""

    keep: int
    at: int  # the next row it reads
    state: list | None = None  # each recurrent layer's (h, c) after the rows read (None: zero; an MLP: [])


class StreamingDiagnoser:
    """Feed one recording's rows in time order with `feed`; each call returns the windows its rows complete.

    Call `close()` once, at the end of the recording, for the last window and the whole Diagnosis.
    """

    def __init__(self, diagnoser: Diagnoser, name: str = "stream", hold: int = 256):
        """`hold`: feeds whose rows and windows are held apart before they are merged into one block
        (`_Held`)."""
        if hold < 1:
            raise ValueError(f"hold is {hold}: a stream merges its held feeds every hold >= 1 of them")
        if not isinstance(diagnoser.predictor, Predictor):
            raise TypeError(
                f"streaming needs the pipeline's predictor, not {type(diagnoser.predictor).__name__}"
            )
        self.diagnoser, self.name = diagnoser, name
        # Discretised once, not at every chunk: the batch run discretises the same way.
        self._physics = discretise(diagnoser.linear_model, 1.0 / SAMPLE_RATE_HZ)
        # each feature's channel (a physics: its sensor)
        self._scales = dict(diagnoser.scaler.scaled(FEATURES))
        self._state = None  # the physics model's state after the last checked row (None: not started)
        self._pending: list[pd.DataFrame] = []  # rows not yet checked (the first check needs two)
        self._last_time: float | None = None  # the time of the last row checked
        self._optional: frozenset[str] | None = None  # the optional channels the first rows brought
        self._rows = 0  # rows checked so far
        self._passes: list[_Pass] = []  # the predictor's passes still open, in row order
        self._next_keep = 0  # the first row of the next batch chunk without a pass
        self._predicted_rows = 0  # rows the last feed ran through the predictor
        self._parts = _Held(_Part.merged, hold)  # every checked row, in parts: assembled at close
        self._baseline = diagnoser.settings.baseline_of_recording()  # the healthy level, carried
        self._windows = _Held(partial(pd.concat, ignore_index=True), hold)
        self._next_start = 0  # the first window on the stride grid not yet decided
        monitor = diagnoser.monitor
        self._live = (  # the alarms as they are raised: a monitor calibrated to judge whole courses has none
            LiveMonitor(
                monitor,
                diagnoser.settings.contract.sensor_range,
                diagnoser.settings.window,
                diagnoser.settings.stride,
            )
            if monitor is not None and monitor.causal
            else None
        )
        self._alarms: pd.DataFrame | None = None  # the last feed's alarms (None: none)
        self._clears: pd.DataFrame | None = None  # and the alarms it cleared

    @property
    def predicted_rows(self) -> int:
        """Rows the last feed ran through the predictor: the rows it brought, once per pass that reads
        them (twice where the next batch chunk's pass warms up on them, with `warmup` under `chunk`),
        and the first feed the warm-up before the recording."""
        return self._predicted_rows

    @property
    def held(self) -> int:
        """Parts of the recording held for `close()`: a block per `hold` feeds, and the feeds since."""
        return len(self._parts.items)

    @property
    def alarms(self) -> pd.DataFrame:
        """The alarms the last feed raised (`live.ALARM_COLUMNS`), each with the feed that brings the sample it
        is known at, typed on its course so far (`close()` types each event on its whole course)."""
        return self._told(self._alarms, no_alarms)

    @property
    def clears(self) -> pd.DataFrame:
        """The alarms the last feed cleared (`live.CLEAR_COLUMNS`: the alarm by its sensor and onset, and
        `cleared_at`), each with the feed that brings the sample the batch run says it cleared at."""
        return self._told(self._clears, no_clears)

    def _told(self, told: pd.DataFrame | None, empty: Callable[[], pd.DataFrame]) -> pd.DataFrame:
        if self._live is None:
            raise ValueError(
                "no live alarms: this diagnoser's monitor judges each event on its whole course, or it has "
                "none (models/monitor.json); re-run the pipeline's `calibrate` stage for a causal one"
            )
        return empty() if told is None else told

    def feed(self, chunk: pd.DataFrame) -> pd.DataFrame:
        """Check, predict and classify the next rows; the windows they complete (WINDOW_COLUMNS). The alarms
        they raise are `alarms`, those they clear `clears`."""
        self._alarms = self._clears = None  # also where the rows are refused
        channels = self._check(chunk)
        settings, scaler = self.diagnoser.settings, self.diagnoser.scaler
        if channels is None:
            return pd.DataFrame(columns=WINDOW_COLUMNS)
        done = self._rows
        self._rows += len(channels["time"])
        physics, self._state = simulate_from(
            self._physics, np.column_stack([channels[c] for c in INPUTS]), 1.0 / SAMPLE_RATE_HZ, self._state
        )
        # The predictor's features and the readings, normalised as `Diagnoser.normalised` normalises them.
        named = channels | {physics_column(s): physics[:, j] for j, s in enumerate(SENSORS)}
        features = np.column_stack([scaler.normalise(self._scales[c], named[c]) for c in FEATURES])
        readings = np.column_stack([scaler.normalise(s, channels[s]) for s in SENSORS])
        predicted = self._predict(features.astype(np.float32), done)
        residuals = self._baseline.remove(readings - predicted, predicted)  # as `Diagnoser.residuals`
        self._parts.append(_Part(channels, predicted, residuals, readings))
        if self._rows - settings.window >= self._next_start:
            windows = self.diagnoser.classify(
                self._residuals_from(self._next_start), offset=self._next_start, banked=True
            )
            self._next_start = int(windows["start"].max()) + settings.stride
            self._windows.append(windows)
        else:  # built only here: an empty frame costs half a millisecond, a tenth of a chunk's classification
            windows = pd.DataFrame(columns=WINDOW_COLUMNS)
        if self._live is not None:
            physical = np.column_stack([channels[s] for s in SENSORS])
            self._alarms, self._clears = self._live.feed(
                channels["time"], physical, residuals, predicted, windows
            )
        return windows

    def close(self) -> Diagnosis:
        """The window that ends at the last sample, then the whole recording's Diagnosis."""
        n = self._rows
        self.diagnoser.check_length(n, self.name)
        end = n - self.diagnoser.settings.window
        if end % self.diagnoser.settings.stride:  # off the grid: the batch run's last window
            self._windows.append(self.diagnoser.classify(self._residuals_from(end), offset=end))
        whole = _Part.merged(self._parts.items)
        return self.diagnoser.assemble(
            checked_frame(self.name, whole.channels),
            pd.DataFrame(
                {"recording": self.name, "time": whole.channels["time"]}
                | {c: whole.predicted[:, j] for j, c in enumerate(PREDICTIONS)}
            ),
            pd.DataFrame({"recording": self.name} | _residual_columns([whole])),
            pd.concat(self._windows.items, ignore_index=True),
        )

    def _check(self, chunk: pd.DataFrame) -> dict[str, np.ndarray] | None:
        """New rows checked as `Diagnoser.check_channels` gives them, their first time step from the last
        checked row; a problem's row counts from the recording's first row."""
        self._pending.append(chunk)
        raw = self._pending[0] if len(self._pending) == 1 else pd.concat(self._pending, ignore_index=True)
        if len(raw) < (2 if self._last_time is None else 1):  # the first check needs a time step
            return None
        optional = frozenset(c for c in OPTIONAL if c in raw.columns)
        try:
            self._check_optional(optional)
            checked = self.diagnoser.check_channels(raw, self.name, self._last_time)
        except ContractError as error:  # the bad rows are dropped: corrected rows may follow
            self._pending = []
            raise ContractError(
                [
                    dataclasses.replace(p, row=None if p.row is None else p.row + self._rows)
                    for p in error.problems
                ]
            ) from None
        self._pending, self._last_time, self._optional = [], float(checked["time"][-1]), optional
        # Copies: a view would keep the chunk's whole float block (every column it came with) alive.
        return {c: values.copy() for c, values in checked.items()}

    def _check_optional(self, optional: frozenset[str]) -> None:
        """A part brings the optional channels (PLA, T2, P2) the first rows brought, no other: a batch run
        of the whole recording would find the rows without one not a number, or fill the day in for all."""
        if self._optional is None or optional == self._optional:
            return
        raise ContractError(
            [
                Problem(
                    self.name,
                    f"{'absent from' if c in optional else 'present in'} the recording's first rows: a "
                    "channel cannot start or stop within a recording",
                    column=c,
                    row=0,
                )
                for c in sorted(optional ^ self._optional)
            ]
        )

    def _predict(self, x: np.ndarray, done: int) -> np.ndarray:
        """Predictions (rows, sensors) of the new rows [done, n), features `x`, each by its batch chunk's pass."""
        p = self.diagnoser.settings.predict
        n = done + len(x)
        while self._next_keep - p.warmup < n:  # a pass opens with the first row it reads
            self._passes.append(_Pass(self._next_keep, self._next_keep - p.warmup))
            self._next_keep += p.chunk
        y, self._predicted_rows = np.empty((len(x), len(PREDICTIONS)), np.float32), 0
        with torch.inference_mode():
            for run in self._passes:
                rows = np.arange(run.at, min(n, run.keep + p.chunk))
                out, run.state = self.diagnoser.predictor.run(
                    torch.from_numpy(x[np.maximum(rows, 0) - done])[None], dropout=False, state=run.state
                )
                kept = rows >= run.keep
                y[rows[kept] - done] = out[0].numpy()[kept]
                run.at, self._predicted_rows = rows[-1] + 1, self._predicted_rows + len(rows)
        self._passes = [run for run in self._passes if run.at < run.keep + p.chunk]
        return y

    def _residuals_from(self, start: int) -> dict[str, np.ndarray]:
        """The residual columns of samples [start, n), from the last parts only: what `classify` reads,
        not framed (framing them cost a 1-s chunk about 2 ms)."""
        parts, first = [], self._rows
        for part in reversed(self._parts.items):
            if first <= start:
                break
            parts.append(part)
            first -= len(part.predicted)
        parts[-1] = parts[-1].after(start - first)  # sliced before the copy: it may be a merged block
        return _residual_columns(parts[::-1])


@dataclass
class _Part:
    """One feed's checked rows: channels (`Diagnoser.check_channels`), predictions (rows, sensors, float32),
    residuals less the healthy level, and the normalised readings (rows, sensors)."""

    channels: dict[str, np.ndarray]
    predicted: np.ndarray
    residuals: np.ndarray
    readings: np.ndarray

    def after(self, skip: int) -> _Part:
        """Its rows but the first `skip` (views)."""
        return _Part(
            {c: v[skip:] for c, v in self.channels.items()},
            self.predicted[skip:],
            self.residuals[skip:],
            self.readings[skip:],
        )

    @staticmethod
    def merged(parts: list[_Part]) -> _Part:
        """The parts' rows, in order, as one part (a single part itself)."""
        if len(parts) == 1:
            return parts[0]
        return _Part(
            {c: np.concatenate([p.channels[c] for p in parts]) for c in parts[0].channels},
            *(
                np.concatenate([getattr(p, name) for p in parts])
                for name in ("predicted", "residuals", "readings")
            ),
        )


@dataclass
class _Held:
    """What a stream holds for `close()`, one item a feed: every `size` items merged into one block
    (`merge`), so that a stream running for hours holds a few hundred blocks, not an object per feed.
    Held apart, 1-s feeds grew the process by 107 MiB an hour (780 B a row); merged, by 44 (the arrays
    themselves are 240 B a row)."""

    merge: Callable[[list], object]
    size: int
    items: list = field(default_factory=list)  # the merged blocks, then the feeds' items since
    blocks: int = 0

    def append(self, item) -> None:
        self.items.append(item)
        if len(self.items) - self.blocks >= self.size:
            self.items[self.blocks :] = [self.merge(self.items[self.blocks :])]
            self.blocks += 1


def _residual_columns(parts: list[_Part]) -> dict[str, np.ndarray]:
    """The parts' rows as the columns of `Diagnoser.residuals`' frame: time, residual_*, normalised
    readings (a single part's without a copy)."""

    def joined(arrays: list[np.ndarray]) -> np.ndarray:
        return arrays[0] if len(arrays) == 1 else np.concatenate(arrays)

    residuals, readings = joined([p.residuals for p in parts]), joined([p.readings for p in parts])
    return (
        {"time": joined([p.channels["time"] for p in parts])}
        | {residual_column(s): residuals[:, j] for j, s in enumerate(SENSORS)}
        | {s: readings[:, j] for j, s in enumerate(SENSORS)}
    )
