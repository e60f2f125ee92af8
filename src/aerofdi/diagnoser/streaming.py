"""Streaming diagnosis: a recording fed in chunks in time order, each window decided once it is complete.

Latency: a window's decision comes with the chunk that brings its last sample, so a decision covers the
`window` samples before it (12.5 s at the defaults) and arrives at most one chunk after its last sample.
`close()` adds the window that ends at the last sample and returns the same Diagnosis as the batch run.

Why the results equal the batch run's: the predictor's output at a sample depends only on the rows of its
chunk (`predictor.predict`: chunks of `chunk` samples, each run from `warmup` samples before it) up to that
sample, because the recurrent network is causal; so each fed sample is predicted from the same rows as in
the batch run, and the predictor reruns at most `warmup + chunk` samples per fed chunk. The linear model
runs on from the state the last chunk left it in (`physics.simulation.simulate_from`), equal to the
batch run's simulation up to float rounding. So a chunk costs the same after ten hours as after ten
seconds: the stream keeps only the rows the next prediction reads (`retained_rows`) besides the parts
`close()` assembles.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from aerofdi.channels import INPUTS, SAMPLE_RATE_HZ, SENSORS, physics_column
from aerofdi.data.contract import ContractError, Problem
from aerofdi.diagnoser.core import WINDOW_COLUMNS, Diagnoser, Diagnosis
from aerofdi.physics.linear_model import discretise
from aerofdi.physics.simulation import simulate_from
from aerofdi.predictor.data import FEATURES, window_rows
from aerofdi.predictor.predict import PREDICTIONS, predict_features


class StreamingDiagnoser:
    """Feed one recording's rows in time order with `feed`; each call returns the windows its rows complete.

    Call `close()` once, at the end of the recording, for the last window and the whole Diagnosis.
    """

    def __init__(self, diagnoser: Diagnoser, name: str = "stream"):
        self.diagnoser, self.name = diagnoser, name
        # Discretised once, not at every chunk: the batch run discretises the same way.
        self._physics = discretise(diagnoser.linear_model, 1.0 / SAMPLE_RATE_HZ)
        self._state = None  # the physics model's state after the last checked row (None: not started)
        self._pending: list[pd.DataFrame] = []  # rows received but not yet checked (a check needs two rows)
        self._last_row = pd.DataFrame()  # the last row checked, as received
        self._checked: list[pd.DataFrame] = []  # every checked row, in parts: assembled once, at close
        self._rows = 0  # rows checked so far
        self._tail = pd.DataFrame()  # the normalised rows the next prediction reads (its chunk and warm-up)
        self._predicted: list[pd.DataFrame] = []
        self._residuals: list[pd.DataFrame] = []
        self._baseline = diagnoser.settings.baseline_of_recording()  # the healthy level, carried
        self._windows: list[pd.DataFrame] = []
        self._next_start = 0  # the first window on the stride grid not yet decided

    @property
    def retained_rows(self) -> int:
        """Rows kept to predict the next chunk from: at most `warmup + chunk` plus the last chunk fed."""
        return len(self._tail)

    def feed(self, chunk: pd.DataFrame) -> pd.DataFrame:
        """Check, predict and classify the next rows; the windows they complete (WINDOW_COLUMNS)."""
        checked = self._check(chunk)
        settings = self.diagnoser.settings
        if checked is None:
            return pd.DataFrame(columns=WINDOW_COLUMNS)
        done, n = self._rows, self._rows + len(checked)
        self._checked.append(checked)
        self._rows = n
        physics, self._state = simulate_from(
            self._physics, checked[list(INPUTS)].to_numpy(), 1.0 / SAMPLE_RATE_HZ, self._state
        )
        normalised = self.diagnoser.normalised(
            checked, pd.DataFrame(physics, columns=[physics_column(s) for s in SENSORS])
        )
        p = settings.predict
        first = max(0, done - done % p.chunk - p.warmup)  # the first row a new prediction reads
        self._tail = pd.concat([self._tail, normalised], ignore_index=True).iloc[first - n :]
        predicted = self._predict(self._tail, first, done)
        self._predicted.append(predicted)
        self._residuals.append(self.diagnoser.residuals(normalised, predicted, self._baseline))
        if n - settings.window < self._next_start:
            return pd.DataFrame(columns=WINDOW_COLUMNS)
        windows = self.diagnoser.classify(self._residuals_from(self._next_start), offset=self._next_start)
        self._next_start = int(windows["start"].max()) + settings.stride
        self._windows.append(windows)
        return windows

    def close(self) -> Diagnosis:
        """The window that ends at the last sample, then the whole recording's Diagnosis."""
        n = self._rows
        self.diagnoser.check_length(n, self.name)
        end = n - self.diagnoser.settings.window
        if end % self.diagnoser.settings.stride:  # off the grid: the batch run's last window
            self._windows.append(self.diagnoser.classify(self._residuals_from(end), offset=end))
        return self.diagnoser.assemble(
            pd.concat(self._checked, ignore_index=True),
            pd.concat(self._predicted, ignore_index=True),
            pd.concat(self._residuals, ignore_index=True),
            pd.concat(self._windows, ignore_index=True),
        )

    def _check(self, chunk: pd.DataFrame) -> pd.DataFrame | None:
        """New rows checked together with the last checked row (the time step across chunks); a problem's
        row counts from the recording's first row."""
        self._pending.append(chunk)
        raw = pd.concat(self._pending, ignore_index=True)
        before = self._last_row[[c for c in raw.columns if c in self._last_row.columns]]
        if len(before) + len(raw) < 2:
            return None
        try:
            checked = self.diagnoser.check_structure(pd.concat([before, raw], ignore_index=True), self.name)
        except ContractError as error:  # the bad rows are dropped: corrected rows may follow
            self._pending, shift = [], self._rows - len(before)
            raise ContractError(
                [
                    Problem(p.file, p.reason, p.column, None if p.row is None else p.row + shift)
                    for p in error.problems
                ]
            ) from None
        self._pending, self._last_row = [], raw.iloc[-1:]
        return checked.iloc[len(before) :].reset_index(drop=True)

    def _predict(self, normalised: pd.DataFrame, first: int, done: int) -> pd.DataFrame:
        """Predictions of rows [done, n) from the normalised rows [first, n), as the batch run makes them."""
        p = self.diagnoser.settings.predict
        x = normalised[list(FEATURES)].to_numpy(dtype=np.float32)
        n, parts = first + len(x), []
        for keep in range(done - done % p.chunk, n, p.chunk):
            rows = window_rows(keep - p.warmup, p.warmup + min(p.chunk, n - keep), 0, n) - first
            # The chunk's rows as one recording without a warm-up of its own: its first `warmup` rows are it.
            y = predict_features(self.diagnoser.predictor, x[rows], np.array([[0, len(rows)]]), len(rows), 0)
            parts.append(y[p.warmup + max(done - keep, 0) :])
        y = np.concatenate(parts)
        return pd.DataFrame(
            {"recording": self.name, "time": normalised["time"].to_numpy()[done - first :]}
            | {c: y[:, j] for j, c in enumerate(PREDICTIONS)}
        )

    def _residuals_from(self, start: int) -> pd.DataFrame:
        """The residuals of samples [start, n), from the last parts only."""
        parts, first = [], self._rows
        for part in reversed(self._residuals):
            if first <= start:
                break
            parts.append(part)
            first -= len(part)
        return pd.concat(parts[::-1], ignore_index=True).iloc[start - first :].reset_index(drop=True)
