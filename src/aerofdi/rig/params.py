"""Typed `rig.plant`, `rig.ambient` and `rig.transducers` sections: the engine on the rig, its days and
its sensors. The physics model never reads them: it is the nominal engine on the standard day.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from aerofdi.channels import SENSORS
from aerofdi.schema import Interval, Strict

COMPONENTS: tuple[str, ...] = ("fan", "hpc", "hpt", "lpt")


class ScatterParams(Strict):
    """Production scatter, relative to nominal, drawn uniformly once per rig."""

    efficiency: Interval = Interval(min=-0.03, max=0.01)  # of each component (fan, HPC, HPT, LPT)
    flow: Interval = Interval(min=-0.03, max=0.01)  # flow capacity of each component
    inertia: Interval = Interval(min=-0.1, max=0.1)  # LP and HP spool inertias
    volume: Interval = Interval(min=-0.1, max=0.1)  # the P31 and P6 plenums' filling time constants


class DeteriorationParams(Strict):
    """Losses per 1000 running hours, on every component (fouling, erosion, tip clearances)."""

    efficiency: float = Field(default=-0.02, le=0)
    flow: float = Field(default=-0.015, le=0)


class PlantParams(Strict):
    """The production unit on the rig: a nominal engine off by its scatter and its running hours."""

    nominal: bool = False  # true: the nominal engine on the standard day, the physics model's own plant
    seed: int = 5171  # the unit's scatter: one draw per rig
    scatter: ScatterParams = ScatterParams()
    deterioration: DeteriorationParams = DeteriorationParams()
    campaign_hours: Interval = Interval(min=0.0, max=200.0)  # running hours a recording starts at, uniform


class WanderParams(Strict):
    """Slow ambient change within one recording: Ornstein-Uhlenbeck processes around its start."""

    t2_k: float = Field(default=1.0, ge=0)  # standard deviation
    p2_kpa: float = Field(default=0.2, ge=0)
    tau_s: float = Field(default=120.0, gt=0)


class AmbientParams(Strict):
    """Fan-inlet conditions of each recording, off the ISA standard day (288.15 K, 101.325 kPa)."""

    t2_k: Interval = Interval(min=-15.0, max=15.0)
    p2_kpa: Interval = Interval(min=-5.0, max=5.0)
    wander: WanderParams = WanderParams()


class TransducerParams(Strict):
    """The sensors and their acquisition: noise relative to the reading, ADC, sensing-element lags."""

    # White noise: N1 as the paper's 0.25 %, the others typical of rig-grade transducers.
    white: dict[str, float] = {
        "N1": 0.0025,
        "N2": 0.0025,
        "P31": 0.003,
        "P6": 0.003,
        "T25": 0.002,
        "PH": 0.003,
    }
    # A low-frequency component (first order, coloured_tau_s): flow unsteadiness, thermal and supply drift.
    coloured: dict[str, float] = {
        "N1": 0.0005,
        "N2": 0.0005,
        "P31": 0.001,
        "P6": 0.001,
        "T25": 0.0015,
        "PH": 0.001,
    }
    coloured_tau_s: float = Field(default=5.0, gt=0)
    adc_bits: int = Field(default=14, ge=4, le=32)  # quantisation over each sensor's measuring range
    lag_s: dict[str, float] = {"T25": 0.6}  # first-order lags: only the sheathed T25 thermocouple matters
    inputs_white: float = Field(default=0.0005, ge=0)  # actuator position transducers (LVDTs, angles)

    @model_validator(mode="after")
    def _every_sensor(self) -> TransducerParams:
        for name in ("white", "coloured"):
            if set(getattr(self, name)) != set(SENSORS):
                raise ValueError(f"rig.transducers.{name} needs exactly the sensors {list(SENSORS)}")
        if set(self.lag_s) - set(SENSORS):
            raise ValueError(
                f"rig.transducers.lag_s: unknown sensors {sorted(set(self.lag_s) - set(SENSORS))}"
            )
        return self
