"""Stage `register`: the trained models as one MLflow pyfunc diagnoser, a new registered version.

Every run adds a version with alias `challenger`; the name's first version also becomes `champion`.
The version says what it is: its commit, the DVC md5 of its models and of the data they trained on, and
their validation headline, from the runs whose logged models have those md5s.
`models/registered.json` records what was registered, for `aerofdi diagnose` and the retraining gate.
"""

from __future__ import annotations

from aerofdi import paths
from aerofdi.channels import SENSORS
from aerofdi.config import load_params
from aerofdi.diagnoser.files import DiagnoserFileError, load_diagnoser, settings_from_params
from aerofdi.diagnoser.pyfunc import log_diagnoser
from aerofdi.stages import run, tracked, write_json
from aerofdi.tracking import git_state, headline, lineage, sensor_means


def main() -> None:
    params = load_params(paths.PARAMS)
    settings = settings_from_params(
        params.residuals, params.diagnoser, params.predictor.predict, params.contract
    )
    diagnoser = load_diagnoser(paths.MODELS, settings)
    models = [
        paths.SCALER,
        paths.LINEAR_MODEL,
        paths.PREDICTOR,
        *(paths.cnn_dir(s) for s in SENSORS),
        paths.MONITOR,
    ]
    sections = {"diagnoser": params.diagnoser, "tracking": params.tracking}
    with tracked("register", sections, models, params.tracking.experiment) as mlflow_run:
        description, tags = version_metadata(mlflow_run.info.run_id, [p.as_posix() for p in models])
        registered = log_diagnoser(diagnoser, params.tracking.registered_model, description, tags)
    write_json(paths.REGISTERED, registered)
    print(
        f"register: {registered['name']} version {registered['version']} ({', '.join(registered['aliases'])})"
    )


def version_metadata(run_id: str, models: list[str]) -> tuple[str, dict[str, str]]:
    """The version's description and tags: commit, md5 of what the run read and of what trained it, and
    the validation headline (the CNNs' means over sensors too) of the logged models among `models`."""
    digests, metrics = lineage(run_id)
    scores = headline(metrics, splits=("val",))
    scores |= sensor_means(scores)
    git = git_state()
    tags = git | {f"md5.{path}": md5 for path, md5 in digests.items()}
    tags |= {name: f"{value:.6g}" for name, value in scores.items()}
    commit = git["git.commit"][:10] + (" with uncommitted changes" if git["git.dirty"] == "true" else "")
    data = [f"{path} ({md5[:8]})" for path, md5 in digests.items() if path not in models]
    if not data:
        return f"Diagnoser of commit {commit}; no run in this store trained its models.", tags
    summary = ", ".join(
        f"{name} {value:.3g}" for name, value in scores.items() if not name.startswith("cnn_")
    )
    return f"Diagnoser of commit {commit}. Validation: {summary}. Trained on {', '.join(data)}.", tags


if __name__ == "__main__":
    run("register", main, (DiagnoserFileError,))
