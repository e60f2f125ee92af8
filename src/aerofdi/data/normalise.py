"""Z-score normalisation per channel (the paper's Eq. 5), fitted on healthy training samples only.

A channel that does not vary (T2 and P2 of a rig whose files all lack them: the standard day throughout)
gets scale 1, as scikit-learn's StandardScaler does, so it normalises to 0 and never to NaN or inf.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi.channels import AMBIENT, INPUTS, SENSORS, physics_column, prediction_column, true_column
from aerofdi.frames import with_columns

CHANNELS = (*INPUTS, *AMBIENT, *SENSORS)


@dataclass(frozen=True)
class Scaler:
    """Mean and standard deviation of each input (ambient ones too) and sensor channel, in physical units."""

    mean: dict[str, float]
    std: dict[str, float]

    def transform(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Z-score the channels; a sensor's truth and its physics and predictor estimates share its scale."""
        return with_columns(
            frame, {c: self.normalise(name, frame[c].to_numpy()) for c, name in self.scaled(frame.columns)}
        )

    def to_physical(self, frame: pd.DataFrame) -> pd.DataFrame:
        """The inverse of `transform`: the same columns back in physical units."""
        return with_columns(
            frame,
            {
                c: frame[c].to_numpy().astype(np.float64) * self.std[name] + self.mean[name]
                for c, name in self.scaled(frame.columns)
            },
        )

    def normalise(self, channel: str, values: np.ndarray) -> np.ndarray:
        """Values on `channel`'s scale (the reading, its truth, or its physics or predictor estimate),
        z-scored: `transform` of one column, for a stream that carries arrays."""
        return (values - self.mean[channel]) / self.std[channel]

    @staticmethod
    def scaled(columns) -> list[tuple[str, str]]:
        """(column, channel) of every one of `columns` that is on a channel's scale."""
        families = (lambda c: c, true_column, physics_column, prediction_column)
        return [(f(name), name) for name in CHANNELS for f in families if f(name) in columns]

    def to_json(self) -> str:
        return json.dumps({"mean": self.mean, "std": self.std}, indent=2) + "\n"

    @classmethod
    def from_json(cls, path: Path) -> Scaler:
        raw = json.loads(Path(path).read_text())
        missing = set(CHANNELS) - set(raw.get("mean", {})) | set(CHANNELS) - set(raw.get("std", {}))
        if missing:
            raise ValueError(f"{path}: scaler lacks channels {sorted(missing)}")
        return cls(mean=raw["mean"], std=raw["std"])


def fit_scaler(train: pd.DataFrame, healthy: np.ndarray) -> Scaler:
    """Fit on the training split's healthy samples: a pinned short circuit must not set the scale."""
    rows = train.loc[healthy]
    if len(rows) < 2:
        raise ValueError("the training split has fewer than 2 healthy samples to fit the scaler on")
    mean = {c: float(rows[c].mean()) for c in CHANNELS}
    std = {c: _scale(float(rows[c].std(ddof=0)), mean[c], len(rows)) for c in CHANNELS}
    return Scaler(mean=mean, std=std)


def _scale(std: float, mean: float, n: int) -> float:
    """`std`, or 1 for a constant channel.

    Rounding leaves a constant column of 288.15 a std of about 6e-14, not 0: the bound is scikit-learn's
    (`_is_constant_feature`), the variance rounding alone gives n samples of that mean.
    """
    eps = np.finfo(np.float64).eps
    return 1.0 if std**2 <= n * eps * std**2 + (n * mean * eps) ** 2 else std
