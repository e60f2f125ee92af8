"""The day correction: the nominal engine's prediction moved to the recording's fan-inlet conditions.

The physics model is the nominal engine on the standard day. On another day the engine runs at other
corrected speeds and pressures (N/sqrt(theta), P/delta), so every sensor departs from the model by an
amount that is nearly a linear function of T2 and P2 and, because corrected quantities scale, of their
products with the predicted reading. Per sensor, in normalised units:

    day = c0 + c1 T2 + c2 P2 + (c3 T2 + c4 P2) * phys

fitted by ridge least squares on the healthy training samples before the network trains, so that the
residual PGNN starts from the physics prediction on the recording's day and its network learns what
remains (scatter, ageing, dynamics). c0 also takes the unit's constant offset from the nominal engine.
Measured on the default rig's validation split (healthy samples, against the truth), before this
existed: physics alone 0.282 normalised RMSE, the trained PGNN 0.123, physics with this fit 0.047.
A rig without T2 and P2 (the standard day throughout) normalises them to 0: only c0 remains.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from aerofdi.channels import AMBIENT, SENSORS
from aerofdi.predictor.data import FEATURES, PHYSICS_SLICE

AMBIENT_INDEX = [FEATURES.index(name) for name in AMBIENT]  # T2, P2 in a feature row
TERMS = ("offset", "T2", "P2", "T2 x physics", "P2 x physics")
RIDGE = 1e-3  # per sample, on every term but the offset: a few days of data cannot make it large


class DayCorrection(nn.Module):
    """The fitted term (B, T, 6) of the full hybrid features (B, T, 12); zero until `fit`."""

    def __init__(self):
        super().__init__()
        self.register_buffer("coef", torch.zeros(len(SENSORS), len(TERMS)))

    def forward(self, x: Tensor) -> Tensor:
        return (_design(x, x[..., PHYSICS_SLICE]) * self.coef).sum(-1)

    def fit(self, x: np.ndarray, y: np.ndarray, healthy: np.ndarray) -> None:
        """Fit on feature rows `x` (N, 12) and normalised readings `y` (N, 6) where `healthy`."""
        coef = fit_day(x[healthy].astype(np.float64), y[healthy].astype(np.float64))
        self.coef.copy_(torch.as_tensor(coef, dtype=self.coef.dtype))

    def clear(self) -> None:
        self.coef.zero_()


def _design(x, phys):
    """(..., 6, 5): per sample and sensor the terms the coefficients multiply; torch or numpy alike."""
    t2, p2 = x[..., AMBIENT_INDEX[0], None], x[..., AMBIENT_INDEX[1], None]
    ones = phys * 0 + 1
    return _stack([ones, t2 * ones, p2 * ones, t2 * phys, p2 * phys])


def _stack(terms):
    return torch.stack(terms, -1) if isinstance(terms[0], Tensor) else np.stack(terms, -1)


def fit_day(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(6, 5) ridge least-squares coefficients of y - physics on the day's terms, sensor by sensor."""
    if not len(x):
        raise ValueError("the day correction needs healthy training samples")
    design = _design(x, x[:, PHYSICS_SLICE])  # (N, 6, 5)
    target = y - x[:, PHYSICS_SLICE]
    penalty = RIDGE * len(x) * np.diag([0.0, *([1.0] * (len(TERMS) - 1))])
    coef = np.empty((len(SENSORS), len(TERMS)))
    for i in range(len(SENSORS)):
        a = design[:, i, :]
        coef[i] = np.linalg.solve(a.T @ a + penalty + 1e-12 * np.eye(len(TERMS)), a.T @ target[:, i])
    return coef
