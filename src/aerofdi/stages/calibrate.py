"""Stage `calibrate`: the monitor's thresholds and stuck length, fitted on the validation recordings
(`aerofdi.diagnoser.calibration`). Validation, never test or holdout: the benchmark and the gate score
what this chose.
"""

from __future__ import annotations

import pandas as pd

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.channels import SENSORS
from aerofdi.config import load_params
from aerofdi.diagnoser.calibration import calibrated, split_recordings, validation_scores
from aerofdi.diagnoser.files import DiagnoserFileError, load_diagnoser, settings_from_params
from aerofdi.diagnoser.monitor import Monitor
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
        recordings = split_recordings(frame)
        monitored, intervals = calibrated(diagnoser, recordings, params.contract, params.diagnoser.monitor)
        monitor = monitored.monitor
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


def summary(monitor: Monitor) -> dict[str, float]:
    """Per sensor: the threshold, the stuck length, the unknown share, the departure floors (one metric
    per level type), the spike path's scale and threshold, and the validation hours and false alarms
    behind them. The spike scale along the operating point is a curve: monitor.json holds it."""
    metrics = {}
    for sensor, calibration in monitor.sensors.items():
        for key, value in calibration.model_dump(exclude={"spike_levels", "spike_scales"}).items():
            named = value.items() if isinstance(value, dict) else [(None, value)]
            for kind, number in named:
                metrics[f"calibrate/{sensor}/{key}" + (f"/{kind}" if kind else "")] = float(number)
    return metrics


if __name__ == "__main__":
    run("calibrate", main, (DiagnoserFileError, CalibrationError))
