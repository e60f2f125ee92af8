"""Typed `residuals:` and `classifier:` sections of params.yaml (strict: a misspelt key is an error)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from aerofdi.schema import Strict

# What a sensor's CNN reads beside its own residual (`classifier.cnn.context`): nothing; the other five
# sensors' residuals, asinh-compressed (a circuit fault there is tens of spreads), so that the engine's
# response to another sensor's fault, which moves this residual too, can be told from a fault here; or
# the sensor's own prediction (reading - residual), the operating point the residual is taken at.
Context = Literal["none", "residuals", "prediction"]


class InjectionParams(Strict):
    """Open-loop injection: into recordings that carry no fault labels (real rig data, all normal), and to
    top up a labelled rig's missing (sensor, type) events."""

    mode: Literal["auto", "off"] = "auto"  # auto: inject only when no recording has a fault label
    per_recording: int = Field(default=2, ge=1)  # faults per recording, in disjoint time slots
    warmup_s: float = Field(default=20.0, ge=0)  # no fault before this, from each recording's start
    # Labelled rigs: a (sensor, type) with fewer events than this in train or val gets injected ones, in
    # copies of the split's healthy recordings (0: never).
    top_up: int = Field(default=2, ge=0)
    seed: int = 41


class BaselineParams(Strict):
    """Each recording's own healthy residual level, learnt over its first seconds and removed before the
    classifiers: an engine that has aged, or differs from the engines trained on, sits off zero from its
    first second, and that offset is its health state, not a sensor fault."""

    seconds: float = Field(default=15.0, ge=0)  # from each recording's start (0: off); taken as healthy
    limit: float = Field(default=0.2, ge=0)  # the most it removes (normalised units): a fault there from
    #                                          the start still shows beyond it; no larger residual teaches the gain
    # and the recording's own gain on its operating point, learnt as it runs (`windows.Baseline`); off:
    # it cost detection on validation and on the benchmark (docs/pipeline.md, "The recording's own gain")
    gain: bool = False
    gain_prior_s: float = Field(default=10.0, gt=0)  # its ridge towards none: seconds of unit departure

    def samples(self, rate_hz: float) -> int:
        """The baseline's length in samples at the recording's rate."""
        return round(self.seconds * rate_hz)


class ResidualParams(Strict):
    """How residuals become labelled windows."""

    window: int = Field(default=500, ge=8)  # samples per window (the paper's 1 x 500 input)
    stride: int = Field(default=50, ge=1)  # between fault windows
    normal_stride: int = Field(default=250, ge=1)  # between normal windows: healthy data is plentiful
    drift_k: float = Field(default=1.0, ge=0)  # a drift is labelled once its deviation > k x healthy spread
    drift_probe: int = Field(
        default=20, ge=1
    )  # samples at a window's start averaged to measure that deviation
    injection: InjectionParams = InjectionParams()
    baseline: BaselineParams = BaselineParams()

    @model_validator(mode="after")
    def _fits(self) -> ResidualParams:
        if self.drift_probe > self.window:
            raise ValueError(f"drift_probe ({self.drift_probe}) exceeds the window ({self.window})")
        if self.baseline.seconds > self.injection.warmup_s:
            raise ValueError(
                f"baseline.seconds ({self.baseline.seconds:g}) exceeds injection.warmup_s "
                f"({self.injection.warmup_s:g}): injected faults would fall inside the healthy baseline"
            )
        return self


class CNNParams(Strict):
    """LeNet-style 1-D CNN (the paper's Table 4 as we read it: 1-D kernels, two conv + pool blocks)."""

    filters: tuple[int, int] = (6, 16)
    kernel: int = Field(default=5, ge=1)
    pool: int = Field(default=2, ge=1)
    hidden: int = Field(default=120, ge=1)
    dropout: float = Field(default=0.5, ge=0, lt=1)
    # raw: the residual window as it is; window: each window standardised, its mean and log-std fed to
    # the fully connected layer, so that a bias (a level shift) stays visible
    scaling: Literal["raw", "window"] = "raw"
    # also feed the fully connected layer the handcrafted features of the window (classifier.features,
    # with classifier.outlier_k), standardised on the training windows
    features: bool = True
    context: Context = "none"  # what the convolutions read beside the residual (`Context`)


class TrainerParams(Strict):
    accelerator: str = "cpu"
    devices: int | str = 1
    deterministic: bool = True
    # torch CPU threads (None: torch's default): 9.8 ms a step on two idle cores against 12.1 on one; it
    # loses much under load (use 1 there)
    threads: int | None = Field(default=2, ge=1)


class SVMParams(Strict):
    """The PGNN-SVM baseline: RBF SVM on standardised (optionally block-averaged) residual windows."""

    C: float = Field(default=10.0, gt=0)
    gamma: float | Literal["scale", "auto"] = "scale"
    downsample: int = Field(default=1, ge=1)  # block mean over this many samples; 1 keeps the raw window
    compress: bool = (
        True  # robust scaling + asinh before standardising, so circuit faults do not set the scale
    )
    max_train: int = Field(default=20000, ge=1)  # SVM fit is O(n^2): a seeded, stratified cap


class RFParams(Strict):
    """The random-forest reference diagnoser on handcrafted window features (diagnosis.features)."""

    n_estimators: int = Field(default=300, ge=1)
    max_depth: int | None = Field(default=None, ge=1)  # None: grow until the leaves are pure
    min_samples_leaf: int = Field(default=1, ge=1)


class KalmanParams(Strict):
    """The Kalman filter bank, the reference detector; its window is `residuals.window`."""

    q_scale: float = Field(default=1e-3, gt=0)  # process noise per sample, in units of each state's spread
    threshold_quantile: float = Field(default=0.995, gt=0, lt=1)  # over pre-fault training windows


class ClassifierParams(Strict):
    """One CNN per sensor (PGNN-CNN): its network, its training, and the window features it shares with the forest."""

    cnn: CNNParams = CNNParams()
    # the window features' k (CNN head and the forest): share beyond k healthy spreads, outliers beyond k noise sds
    outlier_k: float = Field(default=3.0, gt=0)
    learning_rate: float = Field(default=0.001, gt=0)  # Adam
    max_steps: int = Field(default=2000, ge=1)  # optimiser steps (the paper's 2000 iterations)
    batch_size: int = Field(default=64, ge=1)
    val_every: int = Field(default=100, ge=1)  # steps between validation checks
    patience: int | None = Field(
        default=None, ge=1
    )  # validation checks without improvement; None: no early stop
    seed: int = 7
    class_weights: Literal["inverse", "none"] = "inverse"  # Eq. 16's w_i
    trainer: TrainerParams = TrainerParams()
    # Train on negated copies too, of every class but short/open circuit (which pin one end of the range)
    augment_signs: bool = False
