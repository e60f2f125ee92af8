"""Typed `predictor:` section of params.yaml, and what each variant makes of it."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from aerofdi.channels import INPUTS, SENSORS
from aerofdi.schema import Strict

Variant = Literal["lstm_data", "lstm_hybrid", "pgnn_dnn", "pgnn_lstm", "pgnn_lstm_paper"]
VARIANTS: tuple[str, ...] = Variant.__args__


class Prior(Strict):
    """`output` does not decrease (sign 1) or does not increase (sign -1) as `input` increases."""

    output: str
    input: str
    sign: Literal[1, -1]

    @model_validator(mode="after")
    def _known(self) -> Prior:
        if self.output not in SENSORS or self.input not in INPUTS:
            raise ValueError(
                f"prior {self.output}/{self.input}: output one of {SENSORS}, input one of {INPUTS}"
            )
        return self


def _prior(output: str, input: str, sign: int) -> Prior:
    return Prior(output=output, input=input, sign=sign)


# The priors that hold on the rig: more fuel raises N1, P6, T25; a wider nozzle lowers P6.
DEFAULT_PRIORS: tuple[Prior, ...] = (
    _prior("N1", "LM", 1),
    _prior("P6", "LM", 1),
    _prior("T25", "LM", 1),
    _prior("P6", "D8", -1),
)
# The paper's Eq. 10 also has N1 and T25 fall as the nozzle opens; the rig's linear model disagrees.
PAPER_PRIORS: tuple[Prior, ...] = DEFAULT_PRIORS + (_prior("N1", "D8", -1), _prior("T25", "D8", -1))


class NetworkParams(Strict):
    """Table 3: LSTM 128 -> dropout 0.2 -> LSTM 64 -> dropout 0.1 -> FC 50 -> 6; pgnn_dnn uses the same widths."""

    hidden: list[int] = Field(default=[128, 64], min_length=1)
    dropout: list[float] = [0.2, 0.1]  # after each hidden layer
    fc: int = Field(default=50, ge=1)

    @model_validator(mode="after")
    def _paired(self) -> NetworkParams:
        if len(self.dropout) != len(self.hidden) or not all(0 <= p < 1 for p in self.dropout):
            raise ValueError("network.dropout needs one rate in [0, 1) per hidden layer")
        if min(self.hidden) < 1:
            raise ValueError("network.hidden sizes must be >= 1")
        return self


class OptimiserParams(Strict):
    """Adam; the rate is multiplied by `decay` every `period` optimiser steps."""

    lr: float = Field(default=0.005, gt=0)
    decay: float = Field(default=0.2, gt=0, le=1)
    period: int = Field(default=250, ge=1)  # Table 3's 125 of 400, scaled to the 800-step budget


class WindowParams(Strict):
    """Training windows cut from the recordings; the first `burn_in` samples of a window are not scored."""

    length: int = Field(default=240, ge=2)
    stride: int = Field(default=120, ge=1)
    burn_in: int = Field(default=40, ge=0)  # the LSTM starts each window from a zero state
    batch_size: int = Field(default=32, ge=1)
    val_batch_size: int = Field(default=256, ge=1)

    @model_validator(mode="after")
    def _scored(self) -> WindowParams:
        if self.burn_in >= self.length:
            raise ValueError("window.burn_in must be shorter than window.length")
        if self.stride > self.length - self.burn_in:
            raise ValueError("window.stride must be <= length - burn_in, or some samples are never scored")
        return self


class LossParams(Strict):
    """MSE + w_phy * mean (Y_hat - Y_phy)^2 + lam * R_mono; lam "auto" is std(Y)/std(Y_hat) per batch."""

    w_phy: float = Field(default=1.0, ge=0)
    # Where a reading is a label of the MSE: "sensor", wherever its own sensor is normal (a fault on another
    # sensor moves the engine, and the healthy sensors measure that response), "healthy", only where every
    # sensor is (the paper's healthy training data).
    labels: Literal["sensor", "healthy"] = "healthy"
    # Where the residual PGNNs' physics deviation counts (see Setup.consistency).
    consistency: Literal["unlabelled", "envelope"] = "envelope"
    lam: Literal["auto"] | float = "auto"
    # The unit of each sensor's error in the MSE, between its training spread (0: z, every sensor alike,
    # the paper's) and its mean reading (1: a share of the reading, the unit faults are sized in); see
    # `loss.sensor_weights`.
    reading_units: float = Field(default=0.0, ge=0, le=1)
    # Cap of the auto lambda: an untrained network's outputs barely vary, so std(Y)/std(Y_hat) starts
    # near 200 (see mono.start).
    lam_max: float = Field(default=2.0, gt=0)

    @model_validator(mode="after")
    def _lam(self) -> LossParams:
        if self.lam != "auto" and self.lam < 0:
            raise ValueError("loss.lam must be 'auto' or a number >= 0")
        return self


class MonoParams(Strict):
    """R_mono's probe levels: `levels` values of an input spread over +-`span` (its std) around the measured one."""

    levels: int = Field(default=3, ge=2)  # n_d
    span: float = Field(default=0.5, gt=0)  # half-width, in standard deviations of the input
    share: float = Field(default=0.25, gt=0, le=1)  # of each training batch's windows
    every: int = Field(default=4, ge=1)  # optimiser steps between evaluations
    # First step it is evaluated at. From step 0 (auto lambda near 200 there, 2 with the cap) R_mono set
    # the direction of Adam's first steps, and N2 and T25 stayed at the physics model's error all through
    # training (measured on the default profile); from step 50 the fit matched lstm_hybrid's.
    start: int = Field(default=50, ge=0)
    probe_windows: int = Field(default=256, ge=1)  # val/test windows of the inconsistency metric
    # The independent check reported beside it: a probe the training never used, other level spacing and
    # span, on windows offset from the metric's.
    check_levels: int = Field(default=7, ge=2)
    check_span: float = Field(default=1.0, gt=0)


class TrainerParams(Strict):
    """Handed to lightning.Trainer as they are, so the same code trains with DDP on several devices."""

    accelerator: str = "cpu"
    devices: int | str = 1
    strategy: str = "auto"
    precision: int | str = 32
    num_nodes: int = Field(default=1, ge=1)
    progress_bar: bool = False  # costs a few % per step on 2 cores
    default_logger: bool = False  # Lightning's own logger; tracking loggers are passed in
    log_every_n_steps: int = Field(default=10, ge=1)
    # torch's CPU threads (None: torch's default, one per core). Measured on 2 idle cores with the
    # 128/64 LSTM: 0.115 s a step on two against 0.176 on one (a fit of 800 steps 162-179 s against 287);
    # with another process keeping the cores busy, two ran 10-100x slower (OpenMP barriers): use 1 there.
    threads: int | None = Field(default=2, ge=1)


class PredictParams(Strict):
    """Whole-recording prediction in chunks, each run from `warmup` samples before it (see predictor.predict)."""

    chunk: int = Field(default=2000, ge=1)
    warmup: int = Field(default=200, ge=0)
    batch_chunks: int = Field(default=64, ge=1)


class PredictorParams(Strict):
    variant: Variant = "pgnn_lstm"
    seed: int = 0
    steps: int = Field(default=800, ge=1)  # optimiser steps (the paper's "iterations" are 400 full passes)
    val_every: int = Field(default=100, ge=1)  # optimiser steps between validations (and best checkpoints)
    # Cap on healthy training samples (None: the whole training split), taken as `train_segments`
    # contiguous stretches from different recordings: the study's small training set (the paper's 5,300).
    train_samples: int | None = Field(default=None, ge=1)
    train_segments: int = Field(default=4, ge=1)
    network: NetworkParams = NetworkParams()
    optimiser: OptimiserParams = OptimiserParams()
    window: WindowParams = WindowParams()
    loss: LossParams = LossParams()
    mono: MonoParams = MonoParams()
    priors: list[Prior] = list(DEFAULT_PRIORS)
    force_priors: bool = False  # train with priors that contradict the physics model's gains
    trainer: TrainerParams = TrainerParams()
    predict: PredictParams = PredictParams()

    @model_validator(mode="after")
    def _distinct(self) -> PredictorParams:
        keys = [(p.output, p.input) for p in self.priors]
        if len(set(keys)) != len(keys):
            raise ValueError("priors: one prior per (output, input) pair")
        return self


class Setup(Strict):
    """What a variant trains: network kind, its input, and the loss terms it uses (logged with the section)."""

    network: Literal["lstm", "mlp"]
    hybrid: bool  # physics predictions in the input (Eq. 7), else the measured inputs only
    # Y_hat = Y_phy + correction, the correction's head zero at the start (the method), else the network's
    # output alone (the paper's form and the baselines).
    residual: bool
    # Where the physics deviation counts, per sensor: "unlabelled", the readings the supervised loss does not
    # score (`loss.labels`), so it does not cap the correction on labelled ones; "envelope", those of them
    # whose inputs leave that sensor's labelled samples' range: a fault the inputs do not show has the same
    # correction as a healthy sample, and keeping it at zero there shrinks the correction everywhere;
    # "all" every sample (the paper's Eq. 8, which halves the physics error at best).
    consistency: Literal["unlabelled", "envelope", "all"]
    w_phy: float
    mono: bool
    priors: tuple[Prior, ...]  # R_mono's priors; none when not `mono`
    force_priors: bool


def resolve(params: PredictorParams) -> Setup:
    """The variant's setup: the PGNNs correct the physics prediction, the paper's variant predicts it whole
    with its own loss and priors, the baselines drop the physics loss."""
    v = params.variant
    paper = dict(residual=False, consistency="all")
    baseline = dict(network="lstm", w_phy=0.0, mono=False, priors=(), force_priors=False, **paper)
    if v == "lstm_data":
        return Setup(hybrid=False, **baseline)
    if v == "lstm_hybrid":
        return Setup(hybrid=True, **baseline)
    if v == "pgnn_lstm_paper":
        return Setup(
            network="lstm", hybrid=True, w_phy=1.0, mono=True, priors=PAPER_PRIORS, force_priors=True, **paper
        )
    return Setup(
        network="mlp" if v == "pgnn_dnn" else "lstm",
        hybrid=True,
        residual=True,
        consistency=params.loss.consistency,
        w_phy=params.loss.w_phy,
        mono=True,
        priors=tuple(params.priors),
        force_priors=params.force_priors,
    )


def trained_sections(params: PredictorParams) -> dict[str, Strict]:
    """What a training ran, as MLflow logs it: the section, and its variant's setup as `predictor.setup`
    (a lstm_data run shows `predictor.setup.w_phy` 0 whatever `predictor.loss.w_phy` says)."""
    return {"predictor": params, "predictor.setup": resolve(params)}
