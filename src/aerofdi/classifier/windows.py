"""Residual windows with one label each: the classifiers' samples.

Labelling rule, per sensor and per recording (only that sensor's label column counts, so a window of a
healthy sensor in a recording where another sensor is faulty is `normal`):
- a fault window lies wholly inside one fault interval of the sensor (one run of one label);
- a `normal` window lies wholly outside every fault of the sensor;
- a window that straddles a boundary is excluded (left to the streaming evaluation);
- a `drift` window is kept only once the drift is measurable: its deviation, averaged over the `drift_probe`
  samples at the window's start, exceeds `drift_k` x the sensor's healthy residual spread (the standard
  deviation of the residual over healthy training windows). Below that it is excluded, not called normal.
  A `stuck` window needs no such rule: its reading loses its noise from the onset.
- a window with a non-finite residual sample is excluded.
Fault windows are taken every `stride` samples, normal windows every `normal_stride`, both from each
recording's first sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view

from aerofdi.channels import (
    CLASSES,
    NORMAL,
    SENSORS,
    fault_column,
    physics_column,
    true_column,
)
from aerofdi.classifier.params import BaselineParams, Context, ResidualParams
from aerofdi.frames import Columns, with_columns

CLASS_INDEX = {name: i for i, name in enumerate(CLASSES)}
DRIFT = "drift"


def residual_column(sensor: str) -> str:
    """Name of the column that carries `sensor`'s residual (measured - predicted, normalised units)."""
    return f"residual_{sensor}"


def input_series(frame: Columns, sensor: str, context: Context = "none") -> np.ndarray:
    """A sensor's classifier input over the rows of a residual frame (or its columns), (channels,
    samples): its residual, then its `context` (`classifier.params.Context`) with a non-finite sample
    taken as 0 (a gap there is no reason to stop here)."""
    own = np.asarray(frame[residual_column(sensor)], dtype=float)
    if context == "residuals":
        extra = [np.asarray(frame[residual_column(s)], dtype=float) for s in SENSORS if s != sensor]
    elif context == "prediction":
        extra = [np.asarray(frame[sensor], dtype=float) - own]
    else:
        extra = []
    return np.vstack([own, *(np.nan_to_num(e, nan=0.0, posinf=0.0, neginf=0.0) for e in extra)])


@dataclass
class Windows:
    """Labelled windows of one sensor: X (n, channels, L) float32 (`input_series`: its residual first),
    y (n,) class index, one table row per window."""

    X: np.ndarray
    y: np.ndarray
    table: pd.DataFrame  # recording, start (sample within the recording), time (of the start), label
    excluded: dict[str, int] = field(default_factory=dict)  # straddling, drift_unmeasurable, nonfinite

    @property
    def own(self) -> np.ndarray:
        """X (n, 1, L) of the sensor's own residual: what a classifier of one residual reads."""
        return self.X[:, :1]


def residual_frame(
    measured: pd.DataFrame,
    predicted: pd.DataFrame,
    sensors=SENSORS,
    predicted_column: Callable[[str], str] = physics_column,
) -> pd.DataFrame:
    """Residual frame (row-aligned inputs, same normalised units): residual_*, labels, readings and truth."""
    if (
        len(measured) != len(predicted)
        or not (measured["recording"].to_numpy() == predicted["recording"].to_numpy()).all()
    ):
        raise ValueError("measured and predicted frames are not row-aligned by recording")
    residuals = {
        residual_column(s): measured[s].to_numpy() - predicted[predicted_column(s)].to_numpy()
        for s in sensors
    }
    kept = [c for s in sensors for c in (fault_column(s), s, true_column(s)) if c in measured.columns]
    return with_columns(measured[["recording", "time"]], residuals | {c: measured[c] for c in kept})


@dataclass
class Baseline:
    """One recording's healthy residual level, and its gain on the operating point, removed from every
    residual of the recording (`residuals.baseline`).

    The level is learnt over the first `samples` samples, then held: an engine that has aged, or differs
    from the engines trained on, sits off the predictor from its first second. Such an engine's residual
    also moves with the operating point, as a slope on the sensor's prediction that the engines trained on
    did not have (on the benchmark's 400-600 h engine P31's slow residual wandered 2.8 times as far as on
    the young engine, two thirds of it a slope on its own prediction). With `gain_prior` > 0 that slope is
    learnt as the recording runs, after the level is held: by ridge least squares of the residual on the
    prediction's departure from its mean over the level's samples, over the rows at least `gain_lag`
    behind (a window never judges with a gain its own rows taught), pulled towards none by `gain_prior`
    rows' worth of unit departure. A residual beyond `limit` teaches it nothing: that is a fault, not the
    engine.

    Causal: the level at a sample is the mean of the finite residuals up to it (then held), and the gain
    uses only rows before it, so a stream fed in parts removes, bit for bit, what the whole recording removes.
    """

    samples: int
    limit: float
    gain_lag: int = 0  # rows between the last row that teaches the gain and the row it is removed from
    gain_prior: float = 0.0  # the ridge, in rows of unit departure (0: no gain)
    seen: int = 0  # rows of the recording passed so far
    total: np.ndarray = field(default_factory=lambda: np.zeros(len(SENSORS)))
    count: np.ndarray = field(default_factory=lambda: np.zeros(len(SENSORS)))
    operating: np.ndarray = field(default_factory=lambda: np.zeros(len(SENSORS)))  # predictions summed
    operating_count: np.ndarray = field(default_factory=lambda: np.zeros(len(SENSORS)))
    # the running sums of departure x residual and departure^2 at the last max(gain_lag, 1) rows: what a
    # later row's gain still needs
    gain_sums: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, len(SENSORS))))

    @classmethod
    def of(cls, params: BaselineParams, rate_hz: float, window: int) -> Baseline:
        """A new recording's baseline as `params` set it, the gain one `window` behind; no gain without a
        level, whose rows are the operating point it is measured from."""
        samples = params.samples(rate_hz)
        gained = params.gain and samples > 0
        return cls(
            samples,
            params.limit,
            gain_lag=window,
            gain_prior=params.gain_prior_s * rate_hz if gained else 0.0,
        )

    def remove(self, residual: np.ndarray, predicted: np.ndarray | None = None) -> np.ndarray:
        """The recording's next rows of residual (n, sensors) less the level, and less the gain times the
        departure of `predicted` (the same rows' predictions; needed with a gain); the state advanced."""
        start = self.seen
        inside = min(max(self.samples - start, 0), len(residual))  # rows still learning the level
        level = self._level(residual[:inside], len(residual) - inside)
        if self.gain_prior <= 0:
            return residual - level
        if predicted is None:
            raise ValueError("a baseline with a gain needs the rows' predictions")
        operating = self._operating(predicted[:inside])
        departure = predicted - operating
        levelled = residual - level
        taught = np.isfinite(levelled) & np.isfinite(departure) & (np.abs(levelled) <= self.limit)
        taught[: max(self.samples - start, 0)] = False  # nothing is learnt while the level is
        pairs = np.stack(
            [np.where(taught, departure * levelled, 0.0), np.where(taught, departure**2, 0.0)], 1
        )
        previous = self.gain_sums[-1:] if len(self.gain_sums) else np.zeros((1, *pairs.shape[1:]))
        # One running sum from the first row on (carried as its first term), so parts add as the whole does.
        sums = np.concatenate([self.gain_sums, np.cumsum(np.concatenate([previous, pairs]), axis=0)[1:]])
        kept = len(self.gain_sums)
        # The row `gain_lag` behind each new row is sums' row kept + j - lag; one before the recording: none.
        behind = kept + np.arange(len(residual)) - self.gain_lag
        lagged = np.where((behind >= 0)[:, None, None], sums[np.clip(behind, 0, None)], 0.0)
        gain = lagged[:, 0] / (lagged[:, 1] + self.gain_prior)
        self.gain_sums = sums[-max(self.gain_lag, 1) :]
        return levelled - gain * np.where(np.isfinite(departure), departure, 0.0)

    def _level(self, head: np.ndarray, after: int) -> np.ndarray:
        """The level at each of the rows: the running mean over `head` (rows still learning it), then held
        for `after` more rows; the state advanced past them."""
        mean, self.total, self.count = _running_mean(self.total, self.count, head)
        self.seen += len(head) + after
        level = np.vstack([mean[1:], np.broadcast_to(mean[-1], (after, len(mean[-1])))])
        return np.clip(level, -self.limit, self.limit)

    def _operating(self, head: np.ndarray) -> np.ndarray:
        """The prediction's mean over the level's rows, as it stands after `head`: the operating point the
        level was learnt at, which the gain's departure is measured from."""
        mean, self.operating, self.operating_count = _running_mean(self.operating, self.operating_count, head)
        return mean[-1]

    def remove_frame(self, frame: pd.DataFrame, predicted: np.ndarray | None = None) -> pd.DataFrame:
        """`remove` on the residual_* columns of the recording's next rows (`predicted`: their predictions)."""
        columns = [residual_column(s) for s in SENSORS]
        removed = self.remove(frame[columns].to_numpy(float), predicted)
        return with_columns(frame, dict(zip(columns, removed.T, strict=True)))


def _running_mean(total: np.ndarray, count: np.ndarray, head: np.ndarray):
    """Per column, the mean of the finite values so far before `head` and after each of its rows (n + 1
    rows), and the sum and count after it. The sums run from the first row on, carried in as their first
    term, so a recording fed in parts adds as the whole does."""
    used = np.isfinite(head)
    total = np.cumsum(np.vstack([total, np.where(used, head, 0.0)]), axis=0)
    count = np.cumsum(np.vstack([count, used]), axis=0)
    return np.divide(total, count, out=np.zeros_like(total), where=count > 0), total[-1], count[-1]


def remove_baseline(
    frame: pd.DataFrame, baseline: Callable[[], Baseline], predicted: np.ndarray | None = None
) -> pd.DataFrame:
    """`frame`'s residual_* columns less each recording's own healthy level and gain (a new `baseline()`
    per recording; `predicted`: the frame's rows' predictions, (n, sensors)); unchanged where it learns
    over no samples."""
    if baseline().samples == 0 or frame.empty:
        return frame
    recordings = frame.groupby("recording", sort=False).indices.values()  # each one's rows, by position
    parts = [
        baseline().remove_frame(frame.iloc[rows], None if predicted is None else predicted[rows])
        for rows in recordings
    ]
    return pd.concat(parts).loc[frame.index]


def injected_deviation(frame: pd.DataFrame, sensor: str) -> np.ndarray | None:
    """The deviation a fault added to the reading (reading - truth), where the frame carries the truth."""
    if sensor in frame.columns and true_column(sensor) in frame.columns:
        return frame[sensor].to_numpy(float) - frame[true_column(sensor)].to_numpy(float)
    return None


def _runs(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run id of each sample and the first sample of each run (a run: consecutive equal labels)."""
    change = np.r_[False, labels[1:] != labels[:-1]]
    run_id = np.cumsum(change)
    return run_id, np.flatnonzero(np.r_[True, change[1:]])


def _mean_ahead(values: np.ndarray, run_id: np.ndarray, probe: int) -> np.ndarray:
    """Mean of `values` over the `probe` samples from each sample on, truncated at the end of its run."""
    n = len(values)
    csum = np.r_[0.0, np.cumsum(values)]
    last = np.r_[np.flatnonzero(run_id[1:] != run_id[:-1]), n - 1][run_id]  # last sample of each run
    end = np.minimum(np.arange(n) + probe, last + 1)
    return (csum[end] - csum[np.arange(n)]) / (end - np.arange(n))


def drift_deviation(
    residual: np.ndarray, labels: np.ndarray, deviation: np.ndarray | None = None, probe: int = 20
) -> np.ndarray:
    """Per sample of a drift interval, the drift's deviation measured over the `probe` samples from it.

    With the injected deviation known (reading - truth, the residual's units) it is |mean(deviation)|:
    averaging removes the sensor noise. Without it, the residual's level change since the onset:
    |mean(residual ahead) - mean(residual over the `probe` samples before the onset)| (0 when the
    recording starts in the drift). NaN outside drift intervals.
    """
    residual = np.asarray(residual, float)
    labels = np.asarray(labels)
    out = np.full(len(labels), np.nan)
    drift = labels == DRIFT
    if not drift.any():
        return out
    run_id, run_start = _runs(labels)
    if deviation is not None:
        out[drift] = np.abs(_mean_ahead(np.asarray(deviation, float), run_id, probe))[drift]
        return out
    ahead = _mean_ahead(residual, run_id, probe)
    onset = run_start[run_id]
    before = np.zeros(len(labels))
    for start in np.unique(onset[drift]):
        if start > 0:
            before[onset == start] = residual[max(0, start - probe) : start].mean()
    out[drift] = np.abs(ahead - before)[drift]
    return out


def drift_measurable(
    residual: np.ndarray,
    labels: np.ndarray,
    spread: float,
    params: ResidualParams,
    deviation: np.ndarray | None = None,
) -> np.ndarray:
    """The drift rule per sample: a drift window starting there counts if its deviation > k x spread."""
    dev = drift_deviation(residual, labels, deviation, params.drift_probe)
    return np.nan_to_num(dev, nan=-np.inf) > params.drift_k * spread


def label_windows(
    labels: np.ndarray,
    window: int,
    stride: int,
    normal_stride: int,
    measurable: np.ndarray | None = None,
    finite: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """Window starts and labels of one recording's label sequence, by the module's rule.

    Args:
        measurable: per sample, whether a drift window starting there is measurable (default: all).
        finite: per sample, whether the residual is finite (default: all).
    """
    labels = np.asarray(labels)
    n = len(labels)
    excluded = {"straddling": 0, "drift_unmeasurable": 0, "nonfinite": 0}
    if n < window:
        return np.empty(0, int), np.empty(0, object), excluded
    run_id, _ = _runs(labels)

    def pure(starts: np.ndarray) -> np.ndarray:
        return run_id[starts] == run_id[starts + window - 1]

    grid = np.arange(0, n - window + 1, stride)
    fault = grid[labels[grid] != NORMAL]
    excluded["straddling"] = int((~pure(grid)).sum())
    fault = fault[pure(fault)]
    if measurable is not None:
        low = (labels[fault] == DRIFT) & ~np.asarray(measurable)[fault]
        excluded["drift_unmeasurable"] = int(low.sum())
        fault = fault[~low]
    normal = np.arange(0, n - window + 1, normal_stride)
    normal = normal[(labels[normal] == NORMAL) & pure(normal)]
    starts = np.sort(np.r_[fault, normal])
    ok = np.ones(len(starts), bool) if finite is None else finite_windows(finite, starts, window)
    excluded["nonfinite"] = int((~ok).sum())
    starts = starts[ok]
    return starts, labels[starts], excluded


def _recordings(frame: pd.DataFrame) -> list[np.ndarray]:
    """Row positions of each recording, in order of first appearance."""
    return list(frame.groupby("recording", sort=False).indices.values())


def healthy_spread(frame: pd.DataFrame, sensor: str, params: ResidualParams) -> float:
    """Standard deviation of the sensor's residual over the samples of its healthy (normal) windows."""
    residual = frame[residual_column(sensor)].to_numpy(float)
    labels = frame[fault_column(sensor)].to_numpy()
    parts = []
    for rows in _recordings(frame):
        r = residual[rows]
        starts, names, _ = label_windows(
            labels[rows], params.window, params.normal_stride, params.normal_stride, finite=np.isfinite(r)
        )
        covered = np.zeros(len(rows), bool)
        for s in starts[names == NORMAL]:
            covered[s : s + params.window] = True
        parts.append(r[covered])
    samples = np.concatenate(parts) if parts else np.empty(0)
    if samples.size < 2:
        raise ValueError(f"{sensor}: no healthy windows to measure the residual spread on")
    return float(samples.std())


def sensor_windows(
    frame: pd.DataFrame,
    sensor: str,
    params: ResidualParams,
    spread: float | None = None,
    context: Context = "none",
) -> Windows:
    """Labelled residual windows of one sensor over every recording of a residual frame.

    `spread` is the healthy training spread (`healthy_spread` on the training split); without it,
    drift windows are not checked for measurability. The injected deviation is read from the frame's
    reading and truth columns where present, else estimated from the residual (see `drift_deviation`).
    Each window holds the sensor's residual and its `context` (`input_series`); which windows there are
    and their labels depend on the sensor's own residual and labels alone.
    """
    series = input_series(frame, sensor, context)
    residual = series[0]
    labels = frame[fault_column(sensor)].to_numpy().astype(object)
    unknown = set(np.unique(labels)) - set(CLASSES)
    if unknown:
        raise ValueError(f"{fault_column(sensor)}: unknown labels {sorted(unknown)}")
    deviation = injected_deviation(frame, sensor)
    times = frame["time"].to_numpy(float)
    recordings = frame["recording"].to_numpy()
    X, rows_out, excluded = [], [], {"straddling": 0, "drift_unmeasurable": 0, "nonfinite": 0}
    for rows in _recordings(frame):
        r, lab = residual[rows], labels[rows]
        measurable = (
            None
            if spread is None
            else drift_measurable(r, lab, spread, params, None if deviation is None else deviation[rows])
        )
        starts, names, dropped = label_windows(
            lab, params.window, params.stride, params.normal_stride, measurable, np.isfinite(r)
        )
        for key, count in dropped.items():
            excluded[key] += count
        if len(starts):
            X.append(sliding_window_view(series[:, rows], params.window, axis=1)[:, starts].swapaxes(0, 1))
            rows_out.append(
                pd.DataFrame(
                    {
                        "recording": recordings[rows[0]],
                        "start": starts,
                        "time": times[rows][starts],
                        "label": names,
                    }
                )
            )
    if not X:
        return Windows(
            np.empty((0, len(series), params.window), np.float32),
            np.empty(0, np.int64),
            pd.DataFrame(columns=["recording", "start", "time", "label"]),
            excluded,
        )
    table = pd.concat(rows_out, ignore_index=True)
    y = table["label"].map(CLASS_INDEX).to_numpy(np.int64)
    return Windows(np.concatenate(X).astype(np.float32), y, table, excluded)


def diagnosis_starts(samples: int, window: int, stride: int, cover_end: bool = False) -> np.ndarray:
    """Every window start on the stride grid of one recording of `samples` samples, unlabelled: what
    diagnosis classifies. `cover_end` adds the window that ends at the last sample, so that every sample
    is covered."""
    if samples < window:
        return np.empty(0, np.int64)
    starts = np.arange(0, samples - window + 1, stride)
    return np.r_[starts, samples - window] if cover_end and starts[-1] != samples - window else starts


def finite_windows(finite: np.ndarray, starts: np.ndarray, window: int) -> np.ndarray:
    """Whether each window that begins at a row of `starts` holds finite samples only (`finite`: per sample)."""
    bad = np.r_[0, np.cumsum(~finite)]
    return bad[starts + window] == bad[starts]


def class_counts(y: np.ndarray) -> dict[str, int]:
    """Windows per class, in CLASSES order (absent classes count 0)."""
    counts = np.bincount(np.asarray(y, int), minlength=len(CLASSES))
    return {name: int(c) for name, c in zip(CLASSES, counts)}
