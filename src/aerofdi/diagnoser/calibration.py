"""The monitor fitted on validation recordings, for the `calibrate` stage and for every diagnoser the
benchmark compares (its reference rows are calibrated exactly as the registered diagnoser was).

The diagnoser diagnoses each validation recording whole, as `aerofdi diagnose` would; per sensor the
monitor takes the lowest threshold whose false alarms in healthy time keep within
`diagnoser.monitor.false_alarm_budget` (`aerofdi.diagnoser.monitor.calibrate`). Then the alarms it
raises on validation, each right or not (`benchmark.scoring.alarm_right`), fit the maps from raw to
calibrated confidence (`fit_confidence`), never to certainty from a finite count (`isotonic_map`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from aerofdi.benchmark.scoring import (
    alarm_right,
    false_alarms,
    healthy_hours,
    labelled_truth,
    match_events,
    pava,
)
from aerofdi.channels import SENSORS, fault_column
from aerofdi.config import ContractParams
from aerofdi.diagnoser.core import Diagnoser
from aerofdi.diagnoser.monitor import ConfidenceMap, calibrate, confidence_group, with_confidence
from aerofdi.diagnoser.params import MonitorParams

MIN_CONFIDENCE_ALARMS = 10  # validation alarms a group's own map needs; fewer: the map over all alarms


def split_recordings(frame: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """A split's recordings by name, each with its clock from 0, as a rig file of it would start."""
    return {
        str(name): recording.assign(time=recording["time"] - recording["time"].iat[0]).reset_index(drop=True)
        for name, recording in frame.groupby("recording", sort=True)
    }


def calibrated(
    diagnoser: Diagnoser,
    recordings: dict[str, pd.DataFrame],
    contract: ContractParams,
    params: MonitorParams,
) -> tuple[Diagnoser, pd.DataFrame]:
    """The diagnoser with its monitor fitted on the labelled `recordings`, and the intervals it then
    reports on them (a `recording` column added, confidence calibrated)."""
    scored = {name: diagnoser.scored(recording, name) for name, recording in recordings.items()}
    monitor = calibrate(
        [diagnoser.tracks_of(parts) for parts in scored.values()],
        [{s: r[fault_column(s)].to_numpy() for s in SENSORS} for r in recordings.values()],
        contract.sensor_range,
        params,
        contract.sample_rate_hz,
    )
    monitored = replace(diagnoser, monitor=monitor)
    intervals = pd.concat(
        [monitored.assemble(*parts).intervals.assign(recording=name) for name, parts in scored.items()],
        ignore_index=True,
    )
    truth, _ = labelled_truth(recordings)
    maps = fit_confidence(intervals, alarm_right(truth, intervals, params.grace_s), monitor.spike is not None)
    monitored = replace(monitored, monitor=monitor.model_copy(update={"confidence": maps}))
    intervals = with_confidence(intervals, monitored.monitor)
    return monitored, intervals


def isotonic_map(raw: np.ndarray, right: np.ndarray) -> ConfidenceMap:
    """The isotonic (monotone, least-squares) fit of outcomes on raw confidence, each of its steps then
    estimated by the rule of succession, (right + 1) / (alarms + 2), as knots.

    Validation holds tens of alarms per group: a step whose every alarm was right is evidence of a high
    rate, not of certainty, and stating 1.0 makes every wrong alarm of a new campaign the full error.
    """
    frame = pd.DataFrame({"raw": np.asarray(raw, float), "right": np.asarray(right, float)})
    tried = frame.groupby("raw")["right"].agg(["mean", "size"])
    size = tried["size"].to_numpy(float)
    fit = pava(tried["mean"].to_numpy(), size)
    block = np.cumsum(np.r_[True, fit[1:] != fit[:-1]])  # the fit's steps, numbered
    alarms = np.bincount(block, weights=size)[block]
    # Larger steps move less, so the estimates can cross: pooled again where they do.
    fit = np.clip(pava((fit * alarms + 1) / (alarms + 2), size), 0.0, 1.0)
    # The fit is flat between its steps: each step's first and last raw value are knots enough.
    step = np.r_[True, fit[1:] != fit[:-1]]
    keep = step | np.r_[step[1:], True]
    return ConfidenceMap(raw=tried.index[keep].tolist(), probability=fit[keep].tolist(), alarms=len(frame))


def fit_confidence(
    intervals: pd.DataFrame, right: np.ndarray, spike_path: bool = False
) -> dict[str, ConfidenceMap]:
    """Per confidence group (`confidence_group`) with `MIN_CONFIDENCE_ALARMS` validation alarms or more,
    the map of its raw confidence to the share of its alarms that were right, and over all alarms
    ("all"); none without any."""
    if intervals.empty:
        return {}
    raw, right = intervals["confidence"].to_numpy(float), np.asarray(right, bool)
    groups = intervals["kind"].map(lambda kind: confidence_group(kind, spike_path)).to_numpy(object)
    maps = {"all": isotonic_map(raw, right)}
    for group in np.unique(groups):
        inside = groups == group
        if inside.sum() >= MIN_CONFIDENCE_ALARMS:
            maps[str(group)] = isotonic_map(raw[inside], right[inside])
    return maps


def validation_scores(recordings: dict[str, pd.DataFrame], intervals: pd.DataFrame, grace_s: float) -> dict:
    """What the calibrated monitor does on validation, event by event: every labelled event counts."""
    truth, durations = labelled_truth(recordings)
    events = match_events(truth, intervals, grace_s)
    alarms = len(false_alarms(truth, intervals, grace_s))
    hours = float(healthy_hours(truth, durations, grace_s)["hours"].sum())
    return {
        "calibrate/val/events": float(len(events)),
        "calibrate/val/detection": float(events["detected"].mean()) if len(events) else float("nan"),
        "calibrate/val/isolation": float(events["isolated"].mean()) if len(events) else float("nan"),
        "calibrate/val/delay_median_s": float(events["delay_s"].median()) if len(events) else float("nan"),
        "calibrate/val/false_alarms": float(alarms),
        "calibrate/val/healthy_sensor_hours": hours,
        "calibrate/val/false_alarms_per_sensor_hour": alarms / hours if hours else float("nan"),
    }
