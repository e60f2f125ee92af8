"""Typed `studies:` section of params.yaml: the grids of studies/dvc.yaml and the study-only references.

studies/dvc.yaml reads the grids as `vars` to expand its `matrix` stages (one stage per training or per
(row, sensor)); its report stages read them here, typed, to collect exactly the grid's outcomes.
"""

from __future__ import annotations

import re
from typing import Literal

from pydantic import Field, model_validator

from aerofdi.channels import SENSORS
from aerofdi.classifier.params import KalmanParams, RFParams, SVMParams
from aerofdi.predictor.params import VARIANTS, Variant
from aerofdi.schema import Strict

Size = int | Literal["full"]  # healthy training samples (predictor.train_samples); full: the whole split
Source = Literal[
    "pgnn", "lstm_data", "physics"
]  # residuals: the pipeline's, a data-only LSTM's, physics alone
REFERENCE: Source = "pgnn"  # the source whose windows every row is scored on
METHODS = ("cnn", "svm", "rf")  # classifiers a row can put on a source; the filter bank is a row of its own
DETECTOR = "kf_bank"


class PredictorStudy(Strict):
    """Every variant x seed x training-set size, trained as the pipeline's `train_predictor` is."""

    variants: list[Variant] = Field(default=list(VARIANTS), min_length=1)
    seeds: list[int] = Field(default=[0, 1, 2, 3, 4], min_length=1)
    # 5300: the paper's training set
    sizes: list[Size] = Field(default=[5300, 20000, 100000, "full"], min_length=1)


class PhysicsModel(Strict):
    """A linear model of the physics study: the nominal engine linearised at n points, made to err if asked."""

    points: int = Field(ge=1)  # n: the centres of n equal slices of rig.pla
    gain: float = Field(gt=0)  # its steady-state gains times this (1: as linearised)
    lag: float = Field(gt=0)  # its time constants times this (1: as linearised)


class PhysicsStudy(Strict):
    """Named linear models of the virtual rig, and the predictor variants trained on each."""

    models: dict[str, PhysicsModel] = Field(
        default={
            "1pt": PhysicsModel(points=1, gain=1.0, lag=1.0),
            "3pt": PhysicsModel(points=3, gain=1.0, lag=1.0),
            "5pt": PhysicsModel(points=5, gain=1.0, lag=1.0),
            "poorer": PhysicsModel(points=1, gain=0.5, lag=2.0),  # 2.1 x 3pt's val error
        },
        min_length=1,
    )
    variants: list[Variant] = Field(default=["pgnn_lstm", "pgnn_lstm_paper", "lstm_hybrid"], min_length=1)
    seeds: list[int] = Field(default=[0, 1, 2], min_length=1)

    @model_validator(mode="after")
    def _names(self) -> PhysicsStudy:
        bad = [n for n in self.models if not re.fullmatch(r"[A-Za-z0-9_]+", n)]
        if bad:  # a name is a folder and part of a stage name, where `-` separates the matrix axes
            raise ValueError(f"physics.models: names may hold letters, digits and _ only, not {bad}")
        return self


class DiagnosisStudy(Strict):
    """The rows of the diagnosis comparison: each method on its residual sources, plus the filter bank."""

    sensors: list[str] = Field(default=list(SENSORS), min_length=1)
    sources: list[Source] = ["pgnn", "lstm_data", "physics"]  # whose windows are cut (and drawn)
    cnn: list[Source] = ["pgnn", "lstm_data", "physics"]  # the sources each method is scored on
    svm: list[Source] = ["pgnn"]
    rf: list[Source] = ["pgnn", "physics"]

    @model_validator(mode="after")
    def _known(self) -> DiagnosisStudy:
        if set(self.sensors) - set(SENSORS):
            raise ValueError(f"diagnosis.sensors: unknown {sorted(set(self.sensors) - set(SENSORS))}")
        missing = ({s for m in METHODS for s in getattr(self, m)} | {REFERENCE}) - set(self.sources)
        if missing:
            raise ValueError(
                f"diagnosis.sources must list {sorted(missing)}: rows are scored on their windows"
            )
        return self

    def rows(self) -> list[str]:
        """Row names in report order: `<source>_<method>` by source, then method, then the filter bank."""
        return [f"{s}_{m}" for s in self.sources for m in METHODS if s in getattr(self, m)] + [DETECTOR]


class DiagnoserStudy(Strict):
    split: Literal["train", "val", "test", "holdout"] = "holdout"  # whose whole recordings are diagnosed


class StudiesParams(Strict):
    """The studies' grids, and the diagnosis study's reference diagnosers (SVM, random forest, filter bank)."""

    predictors: PredictorStudy = PredictorStudy()
    physics: PhysicsStudy = PhysicsStudy()
    diagnosis: DiagnosisStudy = DiagnosisStudy()
    diagnoser: DiagnoserStudy = DiagnoserStudy()
    svm: SVMParams = SVMParams()
    rf: RFParams = RFParams()
    kalman: KalmanParams = KalmanParams()
