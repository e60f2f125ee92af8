"""Typed `retrain:` section of params.yaml: how much worse a challenger may score and still be promoted."""

from __future__ import annotations

from pydantic import Field

from aerofdi.schema import Strict


class RetrainParams(Strict):
    """Tolerances of the champion/challenger gate, in balanced accuracy on the frozen holdout recordings.

    The headline is the mean over sensors of each sensor's holdout balanced accuracy (its classes
    weighted equally, so a rare fault type counts as much as healthy windows).
    """

    tolerance: float = Field(default=0.02, ge=0, le=1)  # the headline may drop at most this
    sensor_tolerance: float = Field(default=0.05, ge=0, le=1)  # no sensor may drop more than this
