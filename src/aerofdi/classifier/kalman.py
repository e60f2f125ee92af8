"""A bank of steady-state Kalman filters on the linear engine model: the reference sensor fault detector.

After Kobayashi & Simon (2005, J. Eng. Gas Turbines Power 127): filter 0 reads all six sensors, filter i
leaves sensor i out. A fault in sensor i shows in the prediction error of sensor i by the filter that
never reads it (its left-out innovation), and every filter but filter i turns inconsistent.

Design choices:
- The model: one operating point (the middle one of a scheduled model: a steady-state gain needs one LTI
  system), discretised with zero-order hold at the rig's rate, in normalised units (`Scaler`) so that the
  sensors are comparable. Its states are scaled by their steady-state response to a unit step of each
  normalised input (row norms of (I - A)^-1 B), so that Q = q_scale I treats every state alike.
- R: per sensor, half the variance of the first difference of the healthy residual (reading minus the
  linear model's open-loop prediction), over training samples before any fault: differencing removes the
  slow model mismatch, and for white noise var(w[k] - w[k-1]) = 2 var(w).
- Per sample and sensor i, the squared normalised left-out innovation: filter i's posterior prediction
  error of sensor i over its steady-state std; ~chi2(1) when healthy. Per filter, its consistency: the
  normalised innovation squared over the sensors it reads, divided by their count.
- Per window, the mean of each per-sample statistic; thresholds are their `threshold_quantile` over the
  training windows that end before the first fault of any sensor in their recording (after a speed
  sensor fault the controller winds up and the engine leaves the envelope the model was made for).
- Isolation: the sensor whose leave-out filter is the most consistent, relative to its threshold; a
  sensor's window is flagged only when its left-out statistic passes its threshold and it is isolated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.linalg

from aerofdi.channels import (
    INPUTS,
    SAMPLE_RATE_HZ,
    SENSORS,
    healthy_mask,
    physics_column,
)
from aerofdi.classifier.params import KalmanParams
from aerofdi.data.normalise import Scaler
from aerofdi.physics.linear_model import (
    LinearEngineModel,
    discretise,
    schedule_values,
    solve_steady,
)
from aerofdi.physics.predict import predict_recordings

N_FILTERS = len(SENSORS) + 1  # filter 0 reads every sensor; filter i + 1 leaves sensor i out
# Columns of the per-sample statistics: the six left-out innovations (in SENSORS order), then the seven
# filters' consistencies.
CONSISTENCY = slice(len(SENSORS), len(SENSORS) + N_FILTERS)
SCORED = ("val", "test", "holdout")
_BATCH = 16  # recordings per run: bounds the (R, T, 7, 6) innovation array


@dataclass(frozen=True)
class NormalisedModel:
    """x[k+1] = A x + B (v - v0), z = C x + D (v - v0) + z0, with v and z the normalised inputs and sensors."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    v0: np.ndarray
    z0: np.ndarray


def normalised_model(
    model: LinearEngineModel, scaler: Scaler, dt: float = 1 / SAMPLE_RATE_HZ
) -> NormalisedModel:
    """The model's middle operating point, discretised and in normalised units with scaled states."""
    points = discretise(model, dt).points
    middle = 0
    if len(points) > 1:
        values = schedule_values(model)
        middle = int(np.argmin(np.abs(values - (values[0] + values[-1]) / 2)))
    p = points[middle]
    u_std = np.array([scaler.std[c] for c in INPUTS])
    y_std = np.array([scaler.std[s] for s in SENSORS])
    b = p.B * u_std
    x_std = np.linalg.norm(solve_steady(np.eye(p.n_states) - p.A, b), axis=1)
    x_std = np.where(x_std > 0, x_std, 1.0)
    return NormalisedModel(
        A=p.A * x_std[None, :] / x_std[:, None],
        B=b / x_std[:, None],
        C=p.C * x_std[None, :] / y_std[:, None],
        D=p.D * u_std[None, :] / y_std[:, None],
        v0=(p.u0 - np.array([scaler.mean[c] for c in INPUTS])) / u_std,
        z0=(p.y0 - np.array([scaler.mean[s] for s in SENSORS])) / y_std,
    )


@dataclass(frozen=True)
class KalmanBank:
    """Steady-state gains of the seven filters; a left-out sensor's gain column is 0."""

    model: NormalisedModel
    r: np.ndarray  # (6,) measurement noise variances
    gains: np.ndarray  # (7, n, 6)
    innovation_inv: np.ndarray  # (7, 6, 6) inverse innovation covariance over the sensors read, 0 elsewhere
    left_out_std: np.ndarray  # (6,) steady-state std of sensor i's posterior prediction error by filter i + 1


def build_bank(model: NormalisedModel, r: np.ndarray, q_scale: float) -> KalmanBank:
    """Solve the seven discrete algebraic Riccati equations (process noise Q = q_scale I)."""
    n, p = model.A.shape[0], len(SENSORS)
    r = np.asarray(r, float)
    gains = np.zeros((N_FILTERS, n, p))
    inv = np.zeros((N_FILTERS, p, p))
    left_std = np.empty(p)
    for f in range(N_FILTERS):
        read = [s for s in range(p) if s != f - 1]
        c, rr = model.C[read], np.diag(r[read])
        prior = scipy.linalg.solve_discrete_are(model.A.T, c.T, q_scale * np.eye(n), rr)
        s_inv = np.linalg.inv(c @ prior @ c.T + rr)
        k = prior @ c.T @ s_inv
        gains[f][:, read] = k
        inv[f][np.ix_(read, read)] = s_inv
        if f > 0:
            posterior = prior - k @ c @ prior
            left_std[f - 1] = np.sqrt(model.C[f - 1] @ posterior @ model.C[f - 1] + r[f - 1])
    return KalmanBank(model, r, gains, inv, left_std)


def run_bank(bank: KalmanBank, v: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Per-sample statistics (R, T, 13) of recordings v (R, T, 4), z (R, T, 6), from the equilibrium of v[:, 0].

    Each filter is x-[k+1] = A (I - K C) x-[k] + A K e[k] + B dv[k] with e = z - D dv - z0: a Python loop
    over samples of one product of the seven stacked states, vectorised across recordings.
    """
    m, (n_rec, t, _) = bank.model, z.shape
    n = m.A.shape[0]
    dv = v - m.v0
    e = z - dv @ m.D.T - m.z0
    closed = np.einsum("ij,fjk->fik", m.A, np.eye(n) - bank.gains @ m.C)
    big = scipy.linalg.block_diag(*closed).T
    drive = (np.einsum("ij,fjs,rts->rtfi", m.A, bank.gains, e) + (dv @ m.B.T)[:, :, None]).reshape(
        n_rec, t, -1
    )
    x = np.tile(solve_steady(np.eye(n) - m.A, m.B @ dv[:, 0].T).T, N_FILTERS)
    prior = np.empty_like(drive)
    for k in range(t):
        prior[:, k] = x
        x = x @ big + drive[:, k]
    innovation = e[:, :, None] - prior.reshape(n_rec, t, N_FILTERS, n) @ m.C.T  # (R, T, 7, 6)
    # Filter i + 1's posterior error of sensor i: row i of its (I - C K) applied to its prior innovation.
    p = len(SENSORS)
    rows = (np.eye(p) - np.einsum("sj,fjq->fsq", m.C, bank.gains[1:]))[np.arange(p), np.arange(p)]
    left = np.einsum("rtfs,fs->rtf", innovation[:, :, 1:], rows) / bank.left_out_std
    dof = np.array([p] + [p - 1] * p)
    nis = np.einsum("rtfs,fsq,rtfq->rtf", innovation, bank.innovation_inv, innovation) / dof
    return np.concatenate([left**2, nis], axis=-1)


def _recording_rows(frame: pd.DataFrame) -> list[np.ndarray]:
    return list(frame.groupby("recording", sort=False).indices.values())


def bank_statistics(bank: KalmanBank, frame: pd.DataFrame) -> np.ndarray:
    """`run_bank` over every recording of a normalised frame (inputs and readings), row-aligned (N, 13)."""
    v, z = frame[list(INPUTS)].to_numpy(float), frame[list(SENSORS)].to_numpy(float)
    out = np.empty((len(frame), len(SENSORS) + N_FILTERS))
    by_length: dict[int, list[np.ndarray]] = {}
    for rows in _recording_rows(frame):
        by_length.setdefault(len(rows), []).append(rows)
    for group in by_length.values():
        for i in range(0, len(group), _BATCH):
            rows = np.stack(group[i : i + _BATCH])
            out[rows] = run_bank(bank, v[rows], z[rows])
    return out


def pre_fault_mask(frame: pd.DataFrame) -> np.ndarray:
    """Samples before the first non-normal label of any sensor in their recording."""
    faulty = ~healthy_mask(frame)
    mask = np.zeros(len(frame), bool)
    for rows in _recording_rows(frame):
        mask[rows] = np.cumsum(faulty[rows]) == 0
    return mask


def measurement_noise(frame: pd.DataFrame, model: LinearEngineModel, scaler: Scaler) -> np.ndarray:
    """R per sensor (normalised units): half the variance of the differenced pre-fault physics residual."""
    physical = scaler.to_physical(frame[["recording", "time", *INPUTS]])
    predicted = scaler.transform(predict_recordings(model, physical))
    residual = (
        frame[list(SENSORS)].to_numpy(float) - predicted[[physics_column(s) for s in SENSORS]].to_numpy()
    )
    keep = pre_fault_mask(frame)
    same = frame["recording"].to_numpy()
    pairs = keep[1:] & keep[:-1] & (same[1:] == same[:-1])
    if pairs.sum() < 2:
        raise ValueError("no pre-fault samples to estimate the sensor noise on")
    return np.var(np.diff(residual, axis=0)[pairs], axis=0) / 2


def window_means(stats: np.ndarray, frame: pd.DataFrame, table: pd.DataFrame, window: int) -> np.ndarray:
    """Mean of each per-sample statistic over windows given by (recording, start within it) rows of `table`.

    Cumulative sums restart with each recording, so that a fault's huge statistics cannot cost the digits
    of another recording's windows.
    """
    rows_of = frame.groupby("recording", sort=False).indices
    starts = table["start"].to_numpy(np.int64)
    out = np.empty((len(table), stats.shape[1]))
    for name, picks in table.groupby("recording", sort=False).indices.items():
        total = np.vstack([np.zeros(stats.shape[1]), np.cumsum(stats[rows_of[name]], axis=0)])
        at = starts[picks]
        out[picks] = (total[at + window] - total[at]) / window
    return out


def pre_fault_windows(frame: pd.DataFrame, window: int, stride: int) -> pd.DataFrame:
    """(recording, start) of the windows every `stride` samples that end before their recording's first fault."""
    keep = pre_fault_mask(frame)
    parts = []
    for rows in _recording_rows(frame):
        starts = np.arange(0, int(keep[rows].sum()) - window + 1, stride)
        parts.append(pd.DataFrame({"recording": frame["recording"].iat[rows[0]], "start": starts}))
    return pd.concat(parts, ignore_index=True)


def calibrate(
    stats: np.ndarray, frame: pd.DataFrame, window: int, stride: int, quantile: float
) -> np.ndarray:
    """Threshold of each statistic: its `quantile` over the pre-fault windows of a training frame."""
    table = pre_fault_windows(frame, window, stride)
    if table.empty:
        raise ValueError(f"no pre-fault window of {window} samples to calibrate the thresholds on")
    return np.quantile(window_means(stats, frame, table, window), quantile, axis=0)


def consistency_ratios(window_stats: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """(n, 6): each leave-out filter's window consistency over its threshold; below 1 it is consistent."""
    return window_stats[:, CONSISTENCY][:, 1:] / thresholds[CONSISTENCY][1:]


@dataclass(frozen=True)
class FittedBank:
    bank: KalmanBank
    thresholds: np.ndarray  # (13,) per statistic column


def fit_bank(
    train: pd.DataFrame,
    model: LinearEngineModel,
    scaler: Scaler,
    window: int,
    stride: int,
    params: KalmanParams,
) -> FittedBank:
    """Noise from the training split's pre-fault samples, the bank, and its thresholds."""
    bank = build_bank(
        normalised_model(model, scaler), measurement_noise(train, model, scaler), params.q_scale
    )
    stats = bank_statistics(bank, train)
    return FittedBank(bank, calibrate(stats, train, window, stride, params.threshold_quantile))


def score_windows(
    fitted: FittedBank, stats: np.ndarray, frame: pd.DataFrame, table: pd.DataFrame, sensor: str, window: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per window of `sensor`: flagged (score > 1), score and the isolated sensor's name.

    score = min(left-out statistic / its threshold, isolation margin), the margin being how much more
    consistent sensor i's leave-out filter is than the next most consistent one: above 1 exactly when the
    bank isolates sensor i. A fault on another sensor corrupts filter i's estimate and so raises sensor i's
    left-out innovation too, but then filter i is not the consistent one; on the validation split the gate
    cut the false alarms from 13-26 % to about 1 % at nearly the same detection rates.
    """
    means = window_means(stats, frame, table, window)
    i = SENSORS.index(sensor)
    ratios = consistency_ratios(means, fitted.thresholds)
    margin = np.delete(ratios, i, axis=1).min(axis=1) / ratios[:, i]
    score = np.minimum(means[:, i] / fitted.thresholds[i], margin)
    return score > 1, score, np.array(SENSORS)[np.argmin(ratios, axis=1)]


def join_inputs(residuals: pd.DataFrame, processed: pd.DataFrame) -> pd.DataFrame:
    """A residual frame (data/residuals) with its split's normalised inputs: what the bank reads."""
    aligned = len(residuals) == len(processed) and np.array_equal(
        residuals["recording"].to_numpy(str), processed["recording"].to_numpy(str)
    )
    if not aligned or not np.allclose(residuals["time"].to_numpy(), processed["time"].to_numpy()):
        raise ValueError("residual and processed frames are not row-aligned")
    return residuals.assign(**{c: processed[c].to_numpy() for c in INPUTS})
