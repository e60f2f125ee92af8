"""Stage `register`: the trained models as one MLflow pyfunc diagnoser, a new registered version.

Every run adds a version with alias `challenger`; the name's first version also becomes `champion`.
`models/registered.json` records what was registered, for `aerofdi diagnose` and the retraining gate.
"""

from __future__ import annotations

from aerofdi import paths
from aerofdi.channels import SENSORS
from aerofdi.config import load_params
from aerofdi.diagnoser.files import DiagnoserFileError, load_diagnoser, settings_from_params
from aerofdi.diagnoser.pyfunc import log_diagnoser
from aerofdi.stages import run, tracked, write_json


def main() -> None:
    params = load_params(paths.PARAMS)
    settings = settings_from_params(
        params.residuals, params.diagnoser, params.predictor.predict, params.contract
    )
    diagnoser = load_diagnoser(paths.MODELS, settings)
    models = [paths.SCALER, paths.LINEAR_MODEL, paths.PREDICTOR, *(paths.cnn_dir(s) for s in SENSORS)]
    sections = {"diagnoser": params.diagnoser, "tracking": params.tracking}
    with tracked("register", sections, models, params.tracking.experiment):
        registered = log_diagnoser(diagnoser, params.tracking.registered_model)
    write_json(paths.REGISTERED, registered)
    print(
        f"register: {registered['name']} version {registered['version']} ({', '.join(registered['aliases'])})"
    )


if __name__ == "__main__":
    run("register", main, (DiagnoserFileError,))
