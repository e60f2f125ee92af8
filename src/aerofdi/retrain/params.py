"""Typed `retrain:` section of params.yaml: how much worse a challenger may score and still be promoted."""

from __future__ import annotations

from pydantic import Field

from aerofdi.schema import Strict


class RetrainParams(Strict):
    """Tolerances of the champion/challenger gate, on operator-level scores of the frozen holdout
    recordings diagnosed whole: the share of labelled events isolated (right sensor and type), and
    false alarms per healthy sensor-hour, as the benchmark scores them."""

    isolation_tolerance: float = Field(default=0.05, ge=0, le=1)  # isolation may drop at most this
    false_alarm_tolerance: float = Field(
        default=0.5, ge=0
    )  # false alarms per sensor-hour may rise at most this
    resamples: int = Field(default=1000, ge=1)  # of whole recordings, for the change's 95 % interval
