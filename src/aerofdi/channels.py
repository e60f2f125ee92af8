"""The rig's channels, units and fault classes: one spelling of each, used everywhere."""

from __future__ import annotations

import numpy as np
import pandas as pd

# Actuator inputs, in the order the physics model and the predictor take them.
INPUTS: tuple[str, ...] = ("LM", "D8", "A1", "A2")
# Optional inputs: fan-inlet total temperature and pressure (the field's station 2). A rig file without
# them is taken to run on the standard day, which is what the linear physics model assumes.
AMBIENT: tuple[str, ...] = ("T2", "P2")
STANDARD_DAY: dict[str, float] = {"T2": 288.15, "P2": 101.325}
# Sensors, in the order the physics model, the predictor and the classifiers emit them.
SENSORS: tuple[str, ...] = ("N1", "N2", "P31", "P6", "T25", "PH")

UNITS: dict[str, str] = {
    "time": "s",
    "PLA": "deg",
    "LM": "mm",  # main fuel valve displacement
    "D8": "mm",  # nozzle throat diameter
    "A1": "deg",  # fan inlet guide-vane angle
    "A2": "deg",  # HPC variable-stator angle
    "T2": "K",  # fan inlet total temperature
    "P2": "kPa",  # fan inlet total pressure
    "N1": "rpm",  # low-pressure spool speed
    "N2": "rpm",  # high-pressure spool speed
    "P31": "kPa",  # HPC outlet total pressure
    "P6": "kPa",  # LPT outlet total pressure
    "T25": "K",  # HPC inlet total temperature
    "PH": "kPa",  # internal (bypass duct) pressure
}

NORMAL = "normal"
# Fault classes in the paper's label order (Table 2), then the stuck reading (the commonest field failure
# of a transducer or its acquisition), normal last.
FAULT_TYPES: tuple[str, ...] = (
    "short_circuit",
    "open_circuit",
    "bias",
    "spike",
    "drift",
    "periodic",
    "stuck",
)
CLASSES: tuple[str, ...] = FAULT_TYPES + (NORMAL,)
UNKNOWN = "unknown"  # what the diagnoser reports of a fault like none of its classes

SAMPLE_RATE_HZ = 40.0


def fault_column(sensor: str) -> str:
    """Name of the label column that carries `sensor`'s fault state."""
    return f"fault_{sensor}"


def true_column(sensor: str) -> str:
    """Name of the virtual rig's noise-free, fault-free reading of `sensor`."""
    return f"true_{sensor}"


def physics_column(sensor: str) -> str:
    """Name of the linear physics model's prediction of `sensor`."""
    return f"phys_{sensor}"


def prediction_column(sensor: str) -> str:
    """Name of the predictor's estimate of `sensor`."""
    return f"pred_{sensor}"


def healthy_mask(frame: pd.DataFrame) -> np.ndarray:
    """Samples where every sensor is labelled normal."""
    return np.logical_and.reduce([frame[fault_column(s)].to_numpy() == NORMAL for s in SENSORS])
