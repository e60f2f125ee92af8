"""The diagnoser's folder: the models/ layout the pipeline writes (`aerofdi.paths`), plus `diagnoser.json`.

    diagnoser.json          {"format": "aerofdi-diagnoser/1", "classes": [...], "sensors": [...], "settings": {...}}
    scaler.json             normalise.Scaler
    linear_model.yaml       aerofdi-linear-model/1
    predictor/              predictor.pt (state_dict) + predictor.json
    cnn/<sensor>/           cnn.pt (state_dict) + cnn.json
    monitor.json            aerofdi-monitor/1: the event rules calibrated on validation (stage `calibrate`)

The pipeline's models/ folder has no diagnoser.json: its settings come from params.yaml
(`settings_from_params`). Weights load with `torch.load(weights_only=True)`, so a folder cannot run
code; a missing, corrupt or incompatible file is a DiagnoserFileError that names it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from aerofdi.channels import CLASSES, SENSORS
from aerofdi.classifier.cnn import HPARAMS_FILE, load_cnn, save_cnn
from aerofdi.classifier.params import ResidualParams
from aerofdi.config import ContractParams
from aerofdi.data.normalise import Scaler
from aerofdi.diagnoser.core import Diagnoser, DiagnoserSettings
from aerofdi.diagnoser.monitor import Monitor
from aerofdi.diagnoser.params import DiagnoserParams
from aerofdi.paths import LINEAR_MODEL_FILE, MONITOR_FILE, PREDICTOR_DIR, SCALER_FILE, cnn_dir
from aerofdi.physics.model_file import load_linear_model, save_linear_model
from aerofdi.predictor.model import HPARAMS, WEIGHTS, load_predictor, save_predictor
from aerofdi.predictor.params import PredictParams

FORMAT = "aerofdi-diagnoser/1"
SETTINGS_FILE = "diagnoser.json"


class DiagnoserFileError(ValueError):
    """A diagnoser folder that is incomplete, corrupt or from an incompatible version; names the file."""


def settings_from_params(
    residuals: ResidualParams, diagnoser: DiagnoserParams, predict: PredictParams, contract: ContractParams
) -> DiagnoserSettings:
    """The settings of the pipeline's own models/ folder, from the params sections it was trained with."""
    return DiagnoserSettings(
        window=residuals.window,
        stride=diagnoser.stride,
        predict=predict,
        contract=contract,
        baseline=residuals.baseline,
    )


def save_diagnoser(diagnoser: Diagnoser, folder: Path) -> Path:
    """Write every part and the versioned settings file into `folder` (created)."""
    folder = Path(folder)
    (folder / PREDICTOR_DIR).mkdir(parents=True, exist_ok=True)
    (folder / SCALER_FILE).write_text(diagnoser.scaler.to_json())
    save_linear_model(diagnoser.linear_model, folder / LINEAR_MODEL_FILE)
    save_predictor(diagnoser.predictor, folder / PREDICTOR_DIR / WEIGHTS, folder / PREDICTOR_DIR / HPARAMS)
    for sensor in SENSORS:
        save_cnn(diagnoser.cnns[sensor], cnn_dir(sensor, folder))
    if diagnoser.monitor is not None:
        (folder / MONITOR_FILE).write_text(diagnoser.monitor.model_dump_json(indent=2) + "\n")
    manifest = {
        "format": FORMAT,
        "classes": list(CLASSES),
        "sensors": list(SENSORS),
        "settings": diagnoser.settings.model_dump(mode="json"),
    }
    (folder / SETTINGS_FILE).write_text(json.dumps(manifest, indent=2) + "\n")
    return folder


def load_diagnoser(
    folder: Path, settings: DiagnoserSettings | None = None, monitor: bool = True
) -> Diagnoser:
    """Load a diagnoser folder; `settings` are needed (and used) only where it has no diagnoser.json.

    `monitor=False` loads it without its monitor, for the stage that calibrates one: windows only."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DiagnoserFileError(f"{folder}: no such model folder")
    manifest = folder / SETTINGS_FILE
    if manifest.exists():
        settings = _guarded(manifest, _read_settings, manifest)
    elif settings is None:
        raise DiagnoserFileError(f"{manifest}: no such file, and no params to take the settings from")
    scaler = _guarded(folder / SCALER_FILE, Scaler.from_json, folder / SCALER_FILE)
    linear_model = _guarded(folder / LINEAR_MODEL_FILE, load_linear_model, folder / LINEAR_MODEL_FILE)
    predictor = _guarded(
        folder / PREDICTOR_DIR,
        load_predictor,
        folder / PREDICTOR_DIR / WEIGHTS,
        folder / PREDICTOR_DIR / HPARAMS,
    )
    cnns = {s: _guarded(cnn_dir(s, folder), load_cnn, cnn_dir(s, folder)) for s in SENSORS}
    for sensor, net in cnns.items():
        arch = net.arch
        if arch["window"] != settings.window or arch["n_classes"] != len(CLASSES):
            raise DiagnoserFileError(
                f"{cnn_dir(sensor, folder) / HPARAMS_FILE}: a CNN for windows of {arch['window']} samples and "
                f"{arch['n_classes']} classes; the diagnoser needs {settings.window} and {len(CLASSES)}"
            )
    calibrated = _guarded(folder / MONITOR_FILE, _read_monitor, folder / MONITOR_FILE) if monitor else None
    return Diagnoser(scaler, linear_model, predictor, cnns, settings, calibrated)


def open_diagnoser(model: str, settings: DiagnoserSettings | None = None) -> Diagnoser:
    """The diagnoser behind `model`: a diagnoser or models/ folder, an MLflow model folder, or a model URI.

    A registered model (`models:/name@alias`) is read from the project's tracking store
    (`aerofdi.tracking.tracking_uri`). Whatever fails is a DiagnoserFileError naming the model. MLflow is
    imported only for an MLflow model: a plain folder opens in torch's import time alone.
    """
    from aerofdi.tracking import tracking_uri

    folder = Path(model)
    if folder.is_dir() and not (folder / "MLmodel").is_file():
        return load_diagnoser(folder, settings)
    if not folder.is_dir() and ":/" not in model:
        raise DiagnoserFileError(f"{model}: no such model folder, nor a model URI (models:/name@alias)")
    import mlflow

    if not folder.is_dir():
        uri = tracking_uri()
        store = Path(uri.removeprefix("sqlite:///")) if uri.startswith("sqlite:///") else None
        if store is not None and not store.is_file():
            raise DiagnoserFileError(f"{model}: no MLflow store at {store} (the `register` stage makes one)")
        mlflow.set_tracking_uri(uri)
    try:
        # suppress_warnings skips MLflow's scan of every installed package against the model's
        # requirements (1.2 s); the diagnoser's own files check their format and classes.
        return mlflow.pyfunc.load_model(model, suppress_warnings=True).unwrap_python_model().diagnoser
    except DiagnoserFileError:
        raise
    except Exception as error:  # MLflow raises its own and the loaders' errors alike
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise DiagnoserFileError(f"{model}: cannot load the model: {reason}") from error


def _read_monitor(path: Path) -> Monitor:
    return Monitor.model_validate_json(path.read_text())


def _read_settings(path: Path) -> DiagnoserSettings:
    raw = json.loads(path.read_text())
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        found = raw.get("format") if isinstance(raw, dict) else None
        raise ValueError(f"format is {found!r}, expected {FORMAT!r} (saved by an incompatible aerofdi)")
    if raw.get("classes") != list(CLASSES) or raw.get("sensors") != list(SENSORS):
        raise ValueError(
            f"classes {raw.get('classes')} and sensors {raw.get('sensors')} differ from this "
            f"aerofdi's {list(CLASSES)} and {list(SENSORS)}"
        )
    return DiagnoserSettings.model_validate(raw.get("settings"))


def _guarded(path: Path, load: Callable, *args):
    """`load(*args)`, its failure a DiagnoserFileError that names `path` (the loaders' own errors name their file)."""
    try:
        return load(*args)
    except FileNotFoundError:
        raise DiagnoserFileError(f"{path}: no such file") from None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
        message = str(error)
        raise DiagnoserFileError(message if str(path) in message else f"{path}: {message}") from error
