"""Typed view of `params.yaml`: read once, checked strictly, so a misspelt key is an error."""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import Field, model_validator

from aerofdi.channels import FAULT_TYPES, INPUTS, SENSORS
from aerofdi.classifier.params import ClassifierParams, ResidualParams
from aerofdi.diagnoser.params import DiagnoserParams
from aerofdi.predictor.params import PredictorParams
from aerofdi.retrain.params import RetrainParams
from aerofdi.rig.params import AmbientParams, PlantParams, TransducerParams
from aerofdi.schema import Interval, Strict
from aerofdi.studies.params import StudiesParams

SPLITS: tuple[str, ...] = ("train", "val", "test", "holdout")


class PerSplit(Strict):
    train: int = Field(ge=0)
    val: int = Field(ge=0)
    test: int = Field(ge=0)
    holdout: int = Field(ge=0)


class FaultParams(Strict):
    """Amplitudes of the injector: relative deviations of the reading unless said otherwise."""

    bias: Interval
    drift: Interval  # deviation reached at the end of the fault interval
    spike: Interval
    spike_rate: float = Field(gt=0, le=1)  # share of the fault interval's samples that spike
    periodic: Interval  # relative amplitude of the sine
    periodic_hz: Interval
    duration_s: Interval


class RigParams(Strict):
    """The virtual rig's scenario: how many recordings, how long, which faults, and the seeds."""

    seed: int
    holdout_seed: int  # the frozen holdout set has its own seed
    duration_s: float = Field(gt=0)
    warmup_s: float = Field(ge=0)  # faults start after this, once the engine has settled
    pla: Interval  # throttle range the PLA profile moves in
    faults_per_recording: int = Field(ge=1, le=len(SENSORS))
    recordings_per_fault: PerSplit  # per (sensor, fault type)
    healthy_recordings: PerSplit
    sensors: list[str] = list(SENSORS)
    fault_types: list[str] = list(FAULT_TYPES)
    plant: PlantParams = PlantParams()  # the production unit, its scatter and deterioration
    ambient: AmbientParams = AmbientParams()  # the days it runs on (T2, P2)
    transducers: TransducerParams = TransducerParams()  # noise, ADC, lags

    @model_validator(mode="after")
    def _known(self) -> RigParams:
        unknown = set(self.sensors) - set(SENSORS) | set(self.fault_types) - set(FAULT_TYPES)
        if unknown:
            raise ValueError(f"unknown sensors or fault types: {sorted(unknown)}")
        return self


class ContractParams(Strict):
    """What a rig file must satisfy."""

    sample_rate_hz: float = Field(gt=0)
    rate_tolerance: float = Field(gt=0, lt=0.5)  # relative tolerance on each time step
    sensor_range: dict[str, Interval]  # measuring range: short/open circuit pin to its ends
    plausible: dict[str, Interval]  # readings outside these need a fault label

    @model_validator(mode="after")
    def _complete(self) -> ContractParams:
        missing = set(SENSORS) - set(self.sensor_range)
        missing |= (set(SENSORS) | set(INPUTS)) - set(self.plausible)
        if missing:
            raise ValueError(f"contract limits missing for: {sorted(missing)}")
        return self


class SplitParams(Strict):
    """Shares of recordings per split, assigned by a hash of the recording id (stable)."""

    val: float = Field(ge=0, lt=1)
    test: float = Field(ge=0, lt=1)
    holdout: float = Field(ge=0, lt=1)
    salt: str

    @model_validator(mode="after")
    def _leaves_training(self) -> SplitParams:
        if self.val + self.test + self.holdout >= 1:
            raise ValueError("val + test + holdout must leave a share for train")
        return self


class IngestParams(Strict):
    source: str  # "virtual" or a directory of rig files
    split: SplitParams


class PhysicsParams(Strict):
    model: str  # "virtual" or the path of an aerofdi-linear-model YAML
    operating_pla: list[float]  # PLA of the linearisation point(s) when model is "virtual"


class TrackingParams(Strict):
    experiment: str  # the MLflow experiment every run of the project goes to
    registered_model: str = "aerofdi-diagnoser"  # the registry name the `register` stage versions


class Params(Strict):
    rig: RigParams
    faults: FaultParams
    contract: ContractParams
    ingest: IngestParams
    physics: PhysicsParams
    predictor: PredictorParams
    residuals: ResidualParams
    classifier: ClassifierParams
    diagnoser: DiagnoserParams = DiagnoserParams()
    retrain: RetrainParams = RetrainParams()
    studies: StudiesParams = StudiesParams()
    tracking: TrackingParams

    @model_validator(mode="after")
    def _baseline_before_faults(self) -> Params:
        if self.ingest.source == "virtual" and self.residuals.baseline.seconds > self.rig.warmup_s:
            raise ValueError(
                f"residuals.baseline.seconds ({self.residuals.baseline.seconds:g}) exceeds rig.warmup_s "
                f"({self.rig.warmup_s:g}): the rig's faults would fall inside the healthy baseline"
            )
        return self


def load_params(path: str | Path = "params.yaml") -> Params:
    """Read and check `params.yaml` whole: an unknown or misspelt key anywhere is an error."""
    return Params.model_validate(yaml.safe_load(Path(path).read_text()))


def merge(base: dict, overrides: dict) -> dict:
    """`base` with `overrides` applied key by key (nested mappings merge, everything else replaces)."""
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def apply_profile(profile: str | Path, params_path: str | Path = "params.yaml") -> Params:
    """Rewrite params.yaml with a profile's overrides; the typed params refuse an unknown key."""
    base = yaml.safe_load(Path(params_path).read_text())
    merged = merge(base, yaml.safe_load(Path(profile).read_text()) or {})
    params = Params.model_validate(merged)
    Path(params_path).write_text(yaml.safe_dump(merged, sort_keys=False))
    return params
