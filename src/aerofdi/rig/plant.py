"""The engine on the rig: a production unit (the nominal engine off by its scatter), ageing with its
running hours, on days that are not the standard day.

The unit's scatter is drawn once per rig from `rig.plant.seed`, so every recording of the rig, and every
later campaign of it, runs the same unit; deterioration and ambient belong to each recording.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aerofdi.channels import AMBIENT, STANDARD_DAY
from aerofdi.rig.engine import NOMINAL, Health
from aerofdi.rig.params import COMPONENTS, AmbientParams, PlantParams
from aerofdi.rig.sensors import gauss_markov


@dataclass(frozen=True)
class ProductionUnit:
    """Relative offsets from nominal: efficiency and flow capacity per component, inertias, volumes."""

    efficiency: dict[str, float]
    flow: dict[str, float]
    inertia: dict[str, float]  # "lp", "hp"
    volume: dict[str, float]  # "p31", "p6"


def production_unit(plant: PlantParams) -> ProductionUnit | None:
    """The rig's unit, drawn from its own seed; None for the nominal engine."""
    if plant.nominal:
        return None
    rng = np.random.default_rng(plant.seed)
    scatter = plant.scatter
    return ProductionUnit(
        efficiency={c: scatter.efficiency.draw(rng) for c in COMPONENTS},
        flow={c: scatter.flow.draw(rng) for c in COMPONENTS},
        inertia={s: scatter.inertia.draw(rng) for s in ("lp", "hp")},
        volume={v: scatter.volume.draw(rng) for v in ("p31", "p6")},
    )


def health(unit: ProductionUnit | None, plant: PlantParams, hours: np.ndarray) -> Health:
    """The unit's multipliers at each recording's running hours (R,): scatter times deterioration."""
    if unit is None:
        return NOMINAL
    hours = np.asarray(hours, dtype=float)
    eff_age = 1.0 + plant.deterioration.efficiency * hours / 1000.0
    flow_age = 1.0 + plant.deterioration.flow * hours / 1000.0
    multipliers = {}
    for c in COMPONENTS:
        multipliers[f"{c}_eff"] = (1.0 + unit.efficiency[c]) * eff_age
        multipliers[f"{c}_flow"] = (1.0 + unit.flow[c]) * flow_age
    ones = np.ones_like(hours)
    return Health(
        **multipliers,
        inertia_lp=(1.0 + unit.inertia["lp"]) * ones,
        inertia_hp=(1.0 + unit.inertia["hp"]) * ones,
        tau_p31=(1.0 + unit.volume["p31"]) * ones,
        tau_p6=(1.0 + unit.volume["p6"]) * ones,
    )


def ambient_history(
    ambient: AmbientParams | None, n_samples: int, dt: float, rng: np.random.Generator
) -> np.ndarray:
    """One recording's fan-inlet T2 (K) and P2 (kPa), (T, 2): an offset from the standard day drawn per
    recording, wandering slowly (Ornstein-Uhlenbeck, started stationary). None: the standard day."""
    day = np.array([STANDARD_DAY[name] for name in AMBIENT])
    if ambient is None:
        return np.tile(day, (n_samples, 1))
    offset = np.array([ambient.t2_k.draw(rng), ambient.p2_kpa.draw(rng)])
    spread = np.array([ambient.wander.t2_k, ambient.wander.p2_kpa])
    return day + offset + spread * gauss_markov(rng, n_samples, len(AMBIENT), dt, ambient.wander.tau_s)
