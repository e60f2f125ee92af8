"""Stage `calibrate`: the monitor's thresholds and stuck length, fitted on the validation recordings.

The trained parts diagnose each validation recording whole, as `aerofdi diagnose` would; per sensor the
monitor takes the lowest threshold whose false alarms in healthy time keep within
`diagnoser.monitor.false_alarm_budget` (see `aerofdi.diagnoser.monitor.calibrate`). Validation, never
test or holdout: the benchmark and the gate score what this chose.
"""

from __future__ import annotations

from dataclasses import replace

import pandas as pd

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.benchmark.scoring import false_alarms, healthy_hours, labelled_truth, match_events
from aerofdi.channels import NORMAL, SENSORS, fault_column
from aerofdi.config import load_params
from aerofdi.diagnoser.files import DiagnoserFileError, load_diagnoser, settings_from_params
from aerofdi.diagnoser.monitor import Monitor, calibrate
from aerofdi.stages import log_metrics, run, tracked, write_json

SPLIT = "val"


class CalibrationError(ValueError):
    """Nothing to calibrate on."""


def main() -> None:
    params = load_params(paths.PARAMS)
    settings = settings_from_params(
        params.residuals, params.diagnoser, params.predictor.predict, params.contract
    )
    diagnoser = load_diagnoser(paths.MODELS, settings, monitor=False)
    source = paths.split_file(paths.INTERIM, SPLIT)
    frame = pd.read_parquet(source)
    if frame.empty:
        raise CalibrationError(f"{source}: no validation recordings to calibrate the monitor on")
    models = [paths.SCALER, paths.LINEAR_MODEL, paths.PREDICTOR, *(paths.cnn_dir(s) for s in SENSORS)]
    sections = {"diagnoser": params.diagnoser}
    with tracked("calibrate", sections, [paths.INTERIM, *models], params.tracking.experiment):
        recordings = {
            str(name): recording.assign(time=recording["time"] - recording["time"].iat[0]).reset_index(
                drop=True
            )
            for name, recording in frame.groupby("recording", sort=True)
        }
        scored = {name: diagnoser.scored(recording, name) for name, recording in recordings.items()}
        monitor = calibrate(
            [diagnoser.tracks_of(parts) for parts in scored.values()],
            [{s: (r[fault_column(s)] == NORMAL).to_numpy() for s in SENSORS} for r in recordings.values()],
            params.contract.sensor_range,
            params.diagnoser.monitor,
            params.contract.sample_rate_hz,
        )
        monitored = replace(diagnoser, monitor=monitor)
        intervals = pd.concat(
            [monitored.assemble(*parts).intervals.assign(recording=name) for name, parts in scored.items()],
            ignore_index=True,
        )
        metrics = summary(monitor) | validation_scores(
            recordings, intervals, params.diagnoser.monitor.grace_s
        )
        log_metrics(metrics)
    atomic_write_text(paths.MONITOR, monitor.model_dump_json(indent=2) + "\n")
    write_json(paths.METRICS / "calibrate.json", metrics)
    print(
        "calibrate: thresholds "
        + ", ".join(f"{s} {monitor.sensors[s].threshold:g}" for s in SENSORS)
        + f"; validation: detection {metrics['calibrate/val/detection']:.3f}, isolation "
        f"{metrics['calibrate/val/isolation']:.3f}, "
        f"{metrics['calibrate/val/false_alarms_per_sensor_hour']:.3f} false alarms per sensor-hour"
    )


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


def summary(monitor: Monitor) -> dict[str, float]:
    """Per sensor: the threshold, the stuck length, and the validation hours and false alarms behind them."""
    return {
        f"calibrate/{sensor}/{key}": float(value)
        for sensor, calibration in monitor.sensors.items()
        for key, value in calibration.model_dump().items()
    }


if __name__ == "__main__":
    run("calibrate", main, (DiagnoserFileError, CalibrationError))
