"""Typed `diagnoser:` section of params.yaml: how the registered diagnoser windows a new recording and
how its monitor raises and clears alarms (`diagnoser.monitor`)."""

from __future__ import annotations

from pydantic import Field

from aerofdi.schema import Strict


class SpikeParams(Strict):
    """The spike fast path (`diagnoser.monitor.spike`): lone samples of the residual far beyond healthy
    running's, where the samples around them are as quiet as healthy running."""

    budget: float = Field(
        default=0.01, ge=0.0
    )  # false spike alarms per sensor-hour the threshold allows (0: off)
    tail: float = Field(default=0.01, gt=0.0, lt=1.0)  # share of healthy deviations the tail's fit starts at
    median_samples: int = Field(default=7, ge=3)  # the running median a sample deviates from (odd)
    guard_samples: int = Field(default=10, ge=1)  # either side of a sample, the neighbours that must be quiet
    guard: float = Field(default=2.0, gt=1.0)  # how quiet: their median deviation, in healthy running's
    lone: float = Field(
        default=0.4, gt=0.0, le=1.0
    )  # the samples beside it deviate less than this share of it
    gap_s: float = Field(default=10.0, gt=0.0)  # spikes closer than this are one event
    # equal-count bins of the sensor's prediction (its operating point) over which healthy running's
    # deviation scale is taken, interpolated between them: a transducer's noise grows with its reading
    # (1: one scale throughout, as before session 33)
    levels: int = Field(default=8, ge=1)

    def model_post_init(self, _) -> None:
        if self.median_samples % 2 == 0:
            raise ValueError(f"spike.median_samples must be odd, not {self.median_samples}")
        if self.guard_samples < self.median_samples // 2:
            raise ValueError("spike.guard_samples must reach at least as far as the running median")


class MonitorParams(Strict):
    """The event rules, and what calibration on validation may choose from (`diagnoser.monitor`)."""

    raise_windows: int = Field(default=3, ge=1)  # windows over the threshold in a row that raise an alarm
    clear_windows: int = Field(default=5, ge=1)  # windows under it in a row that clear it
    pinned_samples: int = Field(default=3, ge=1)  # samples at an end of the measuring range: a circuit fault
    range_margin: float = Field(default=0.002, ge=0.0, lt=0.5)  # of the span: how near an end counts as at it
    false_alarm_budget: float = Field(default=0.1, gt=0.0)  # per sensor-hour of healthy validation time
    thresholds: list[float] = Field(default=[0.5, 0.9, 0.99, 0.999, 0.9999, 0.99999], min_length=1)
    frozen_margin: float = Field(default=2.0, ge=1.0)  # x the longest run of equal healthy readings
    min_frozen_samples: int = Field(default=8, ge=2)
    grace_s: float = Field(default=2.0, ge=0.0)  # after a labelled fault, an alarm is still that fault's
    unknown_rate: float = Field(default=0.05, ge=0.0, lt=1.0)  # of validation's fault events, called unknown
    signature_events: int = Field(
        default=5, ge=1
    )  # correctly typed validation events a signature floor needs
    loop_sensors: list[str] = ["N1", "N2"]  # what the rig's controller reads: its pinned/frozen faults mask
    settle_s: float = Field(default=10.0, ge=0.0)  # after such a fault, how long the masking lasts
    gain_prior: float = Field(default=0.5, ge=0.0)  # prior std of the predictor's gain error (`departure`)
    level_by_shape: bool = True  # bias or drift: the shape that fits the onset (False: the windows' vote)
    operating_point_first: bool = True  # the departure's fit: the operating point first, then the shape
    departure_per_sensor: bool = True  # a sensor's own healthy running may raise its departure floors
    unknown_spread: bool = True  # an unknown must move the residual more than healthy running does
    causal: bool = True  # a window event raises its alarm when its course so far passes the rules
    spike: SpikeParams = SpikeParams()


class DiagnoserParams(Strict):
    """Windows start every `stride` samples (the window length is the classifiers' `residuals.window`)."""

    stride: int = Field(default=40, ge=1)  # 1 s at 40 Hz: a fed second completes one window
    monitor: MonitorParams = MonitorParams()
