"""The physics-guided loss (Eq. 8-14): supervised MSE, physics deviation, and the monotonicity penalty R_mono.

R_mono probes the network at `n_d` levels of one input around its measured value. The physics
predictions in the hybrid input move with the level by the linear model's steady-state gain: for a
perturbation held over the whole recording from an equilibrium start this is exact for a linear model,
dy_phy = G[:, input] * delta. A violation is the ReLU of the wrong-signed slope between adjacent levels,
in normalised output per normalised input, so it does not depend on how many levels span the range.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from aerofdi.channels import INPUTS, SAMPLE_RATE_HZ, SENSORS
from aerofdi.data.normalise import Scaler
from aerofdi.physics.linear_model import LinearEngineModel, discretise, steady_state_gain
from aerofdi.predictor.data import INPUT_OFFSET, PHYSICS_SLICE

PriorLike = tuple[str, str, int]  # (output, input, sign): a Prior or its fields


class PriorError(ValueError):
    """A prior contradicts the physics model's steady-state gain."""


def _fields(prior) -> PriorLike:
    return (prior.output, prior.input, prior.sign) if hasattr(prior, "output") else tuple(prior)


def _name(prior) -> str:
    o, i, sign = _fields(prior)
    return f"{o} {'does not decrease' if sign > 0 else 'does not increase'} as {i} increases"


# ---------------------------------------------------------------- gains of the physics model


@dataclass(frozen=True)
class GainTable:
    """Steady-state gains per operating point in normalised units, (P, 6, 4), and how they are blended."""

    gains: np.ndarray
    schedule_input: int | None = None  # index in INPUTS of the scheduling input, if any
    schedule: tuple[float, ...] = ()  # its normalised value at each point

    def to_dict(self) -> dict:
        return {
            "gains": self.gains.tolist(),
            "schedule_input": self.schedule_input,
            "schedule": list(self.schedule),
        }

    @classmethod
    def from_dict(cls, raw: dict) -> GainTable:
        return cls(np.asarray(raw["gains"], dtype=float), raw["schedule_input"], tuple(raw["schedule"]))


def gain_table(model: LinearEngineModel, scaler: Scaler, dt: float = 1.0 / SAMPLE_RATE_HZ) -> GainTable:
    """G of every point of the discretised model, as g_norm = G * std_input / std_sensor."""
    discrete = discretise(model, dt) if model.dt == 0 else model
    std_in = np.array([scaler.std[c] for c in INPUTS])
    std_out = np.array([scaler.std[s] for s in SENSORS])
    gains = np.stack(
        [steady_state_gain(p, discrete.dt) * std_in[None] / std_out[:, None] for p in discrete.points]
    )
    if len(gains) == 1 or model.schedule not in INPUTS:
        # One point, or scheduled by a state: the points' mean gain stands for all (an approximation).
        return GainTable(gains.mean(axis=0, keepdims=True))
    k = INPUTS.index(model.schedule)
    values = tuple(
        float((p.u0[k] - scaler.mean[model.schedule]) / scaler.std[model.schedule]) for p in discrete.points
    )  # plain floats: the checkpoint's hyperparameters must load with weights_only=True
    return GainTable(gains, k, values)


def window_gains(table: GainTable, x: Tensor) -> Tensor:
    """The gain (B, 6, 4) for each window of x (B, T, 12), blended at the window's mean schedule input."""
    g = torch.as_tensor(table.gains, dtype=x.dtype, device=x.device)
    if table.schedule_input is None:
        return g[0].expand(x.shape[0], *g.shape[1:])
    sv = torch.as_tensor(table.schedule, dtype=x.dtype, device=x.device)
    s = x[..., INPUT_OFFSET + table.schedule_input].mean(dim=1)
    i = (torch.searchsorted(sv, s.contiguous(), right=True) - 1).clamp(0, len(sv) - 2)
    a = ((s - sv[i]) / (sv[i + 1] - sv[i])).clamp(0, 1)[:, None, None]
    return g[i] + a * (g[i + 1] - g[i])


def check_priors(priors: Sequence, table: GainTable, force: bool = False, tol: float = 1e-9) -> list[str]:
    """Each prior against sign(G[o, i]) at each operating point; a contradiction is refused unless forced.

    Returns the contradictions (when forced, they are warned about and kept).
    """
    bad = []
    for prior in priors:
        o, i, sign = _fields(prior)
        for p, g in enumerate(table.gains[:, SENSORS.index(o), INPUTS.index(i)]):
            if sign * g < -tol:
                bad.append(
                    f"'{_name(prior)}' contradicts the physics model (gain {g:+.4g} at operating point {p})"
                )
    if bad and not force:
        raise PriorError("; ".join(bad) + ". Remove the prior or set predictor.force_priors: true.")
    for line in bad:
        warnings.warn(f"forced prior: {line}", stacklevel=2)
    return bad


# ---------------------------------------------------------------- the loss terms


def _per_output(weight: Tensor, like: Tensor) -> Tensor:
    """A weight (B, T) of every output, or (B, T, O) of each, as (B, T, O) like `like`."""
    return (weight if weight.ndim == like.ndim else weight[..., None]).expand_as(like)


def masked_mse(y_hat: Tensor, y: Tensor, weight: Tensor, outputs: Tensor | None = None) -> Tensor:
    """Mean squared error over the values of weight 1: weight (B, T) weighs a sample's outputs alike,
    (B, T, O) each output on its own; `outputs` (O, mean 1) weighs each output's squared error."""
    w = _per_output(weight, y)
    squared = (y_hat - y) ** 2
    if outputs is not None:
        squared = squared * outputs
    return (squared * w).sum() / w.sum().clamp_min(1.0)


def sensor_weights(scaler: Scaler, reading_units: float) -> list[float] | None:
    """Each sensor's weight in the supervised MSE (SENSORS order, mean 1): (std / mean)^(2 reading_units)
    of its training readings; None at 0 (every z-scored error alike).

    The loss sees z-scored errors, but faults are sized in shares of the reading, and the sensors' spreads
    are not alike shares of their readings: on the virtual rig's throttle range P31 spans 40 % of its
    mean, T25 4 %, so an error of 0.01 z is 0.4 % of P31's reading and 0.04 % of T25's. At 1 the loss
    weighs each error as a share of the sensor's mean reading."""
    if reading_units == 0:
        return None
    spread = np.array([scaler.std[s] / abs(scaler.mean[s]) for s in SENSORS]) ** (2 * reading_units)
    return (spread / spread.mean()).tolist()


def physics_deviation(y_hat: Tensor, y_phy: Tensor, weight: Tensor) -> Tensor:
    """mean ||Y_hat - Y_phy||^2, averaged over outputs too so that it is on the MSE's scale."""
    return masked_mse(y_hat, y_phy, weight)


@dataclass(frozen=True)
class Envelope:
    """The range of each feature over each sensor's labelled training samples: where its correction was learnt."""

    low: Tensor  # (O, F)
    high: Tensor  # (O, F)

    @classmethod
    def of(cls, x: np.ndarray, labelled: np.ndarray) -> Envelope:
        """The envelopes of the rows of `x` (N, F) where each column of `labelled` (N, O) is true."""
        bounds = []
        for o, column in enumerate(np.asarray(labelled, bool).T):
            if not column.any():
                raise ValueError(f"no labelled sample of {SENSORS[o]} to take the envelope of")
            inside = torch.from_numpy(np.ascontiguousarray(x[column]))
            bounds.append((inside.amin(dim=0), inside.amax(dim=0)))
        return cls(*(torch.stack(side) for side in zip(*bounds)))

    def outside(self, x: Tensor) -> Tensor:
        """(..., O) 1.0 where any feature of x (..., F) lies outside that output's envelope, else 0.0."""
        low, high = self.low.to(x), self.high.to(x)
        x = x[..., None, :]
        return ((x < low) | (x > high)).any(dim=-1).to(x.dtype)


def _weighted_std(v: Tensor, weight: Tensor) -> Tensor:
    """Per output, the std of v (B, T, O) over the values of weight 1 (weight (B, T) or (B, T, O))."""
    w = _per_output(weight, v)
    n = w.sum(dim=(0, 1)).clamp_min(1.0)
    mean = (v * w).sum(dim=(0, 1)) / n
    return (((v - mean) ** 2) * w).sum(dim=(0, 1)).div(n).sqrt()


def balance_weight(
    y: Tensor, y_hat: Tensor, weight: Tensor, lam: str | float = "auto", lam_max: float = math.inf
) -> Tensor:
    """lambda of Eq. 9: a fixed number, or ("auto") std(Y)/std(Y_hat) per output, averaged, capped, detached.

    The paper sums the ratio over the n outputs; the mean keeps lambda near 1 whatever n is.
    """
    if lam != "auto":
        return torch.tensor(float(lam), dtype=y_hat.dtype, device=y_hat.device)
    with torch.no_grad():
        ratio = _weighted_std(y, weight) / _weighted_std(y_hat, weight).clamp_min(1e-6)
        return ratio.mean().clamp_max(lam_max)


# ---------------------------------------------------------------- levels and R_mono


def level_offsets(levels: int, span: float, dtype=torch.float32) -> Tensor:
    """n_d offsets of an input, evenly from -span to +span (normalised units)."""
    return torch.linspace(-span, span, levels, dtype=dtype)


def perturb(x: Tensor, gains: Tensor, input_index: int, offsets: Tensor) -> Tensor:
    """x (B, T, 12) at each level of one actuator input -> (B, n_d, T, 12); physics columns move by the gain.

    The ambient inputs stay: the linear model has no gain for them, and a probe holds the day fixed.
    """
    xp = x[:, None].repeat(1, len(offsets), 1, 1)
    xp[..., INPUT_OFFSET + input_index] += offsets.view(1, -1, 1)
    xp[..., PHYSICS_SLICE] += offsets.view(1, -1, 1, 1) * gains[:, None, None, :, input_index]
    return xp


def level_slopes(
    f: Callable[[Tensor], Tensor], x: Tensor, gains: Tensor, inputs: Sequence[int], offsets: Tensor
) -> Tensor:
    """Slopes between adjacent levels of f's outputs, (B, n_inputs, n_d - 1, T, 6), in one batched call."""
    b, t, c = x.shape
    offsets = offsets.to(dtype=x.dtype, device=x.device)
    xs = torch.stack([perturb(x, gains, i, offsets) for i in inputs], dim=1)
    y = f(xs.reshape(-1, t, c)).reshape(b, len(inputs), len(offsets), t, -1)
    return (y[:, :, 1:] - y[:, :, :-1]) / (offsets[1] - offsets[0])


def probed_inputs(priors: Sequence) -> list[int]:
    """The INPUTS indices the priors speak about, in INPUTS order."""
    return sorted({INPUTS.index(_fields(p)[1]) for p in priors})


def prior_violations(slopes: Tensor, priors: Sequence, inputs: Sequence[int]) -> Tensor:
    """ReLU of each prior's wrong-signed slope, (n_priors, B, n_d - 1, T)."""
    out = []
    for prior in priors:
        o, i, sign = _fields(prior)
        out.append(torch.relu(-sign * slopes[:, list(inputs).index(INPUTS.index(i)), :, :, SENSORS.index(o)]))
    return torch.stack(out)


def monotonicity_penalty(
    f: Callable[[Tensor], Tensor], x: Tensor, gains: Tensor, priors: Sequence, offsets: Tensor, weight: Tensor
) -> Tensor:
    """R_mono (Eq. 13): per prior the mean violation over time steps and adjacent level pairs, summed over priors.

    weight (B, T) marks the time steps that count.
    """
    inputs = probed_inputs(priors)
    v = prior_violations(level_slopes(f, x, gains, inputs, offsets), priors, inputs)
    w = weight[None, :, None, :]
    per_prior = (v * w).sum(dim=(1, 2, 3)) / (w.sum() * v.shape[2]).clamp_min(1.0)
    return per_prior.sum()


def inconsistency(
    f: Callable[[Tensor], Tensor], x: Tensor, gains: Tensor, priors: Sequence, offsets: Tensor, weight: Tensor
) -> dict[str, float]:
    """Mean violation and % of probe pairs (prior, window, level pair, time step) that violate, without grad."""
    with torch.no_grad():
        inputs = probed_inputs(priors)
        v = prior_violations(level_slopes(f, x, gains, inputs, offsets), priors, inputs)
        w = weight[None, :, None, :].expand_as(v)
        n = float(w.sum())
        mean = float((v * w).sum()) / n if n else math.nan
        pct = 100.0 * float(((v > 0).float() * w).sum()) / n if n else math.nan
    return {"mono_violation": mean, "mono_violation_pct": pct}
