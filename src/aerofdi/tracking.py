"""MLflow tracking: one experiment, one parent run per pipeline execution, one child run per stage.

The default store is `mlflow.db` (SQLite) with artifacts in `mlruns/`, both at the repository root and
addressed by absolute paths, so `dvc exp run`, `--temp` and the queue (which run in copies under
`.dvc/tmp/exps/`) log to the same place. `MLFLOW_TRACKING_URI` points it at a team's server instead.
An execution is named after the DVC experiment (`DVC_EXP_NAME`) or the git short sha; its id also
hashes params.yaml, so two `dvc repro` runs with different params are two executions in the UI.
Its parent run spans the stages that ran, with their params and headline metrics: one row per execution.
Each stage run lists the data it read as MLflow datasets (DVC path, DVC md5) and its trained network as
an MLflow 3 logged model, so the runs table's Dataset and Models columns say what trained on what.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from pydantic import BaseModel

from aerofdi.atomic import file_md5

# The registered diagnoser's aliases: the version in service and the one that waits for the gate.
CHALLENGER, CHAMPION = "challenger", "champion"

KIND_TAG = "aerofdi.kind"
EXECUTION_TAG = "aerofdi.execution"
MD5_TAG = "aerofdi.md5"  # a logged model's folder, as dvc.lock has it: `register` finds the model by it
PARENT_TAG = "mlflow.parentRunId"
# MLflow 3 keeps an experiment's kind here; its UI reads this one as model training, not GenAI traces
# (3.18's UI lets its own GenAI / Model training switch, `?workflowType=machine_learning`, decide first).
EXPERIMENT_KIND = ("mlflow.experimentKind", "custom_model_development")
# What an execution is compared by: the predictor's error against the truth, the CNNs' balanced accuracy.
HEADLINE = ("rmse_true_norm", "balanced_accuracy")


class TrackingError(RuntimeError):
    """The tracking store is unreachable or refused: named so the user can fix the URI."""


def repo_root(cwd: Path | None = None) -> Path:
    """The repository root, also from inside a DVC experiment's temporary copy."""
    cwd = (cwd or Path.cwd()).resolve()
    parts = cwd.parts
    for i in range(len(parts) - 2):
        if parts[i : i + 3] == (".dvc", "tmp", "exps"):
            return Path(*parts[:i])
    return cwd


def tracking_uri(root: Path | None = None) -> str:
    return os.environ.get("MLFLOW_TRACKING_URI") or f"sqlite:///{(root or repo_root()) / 'mlflow.db'}"


def _git(*args: str) -> str:
    try:
        out = subprocess.run(["git", *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def git_state() -> dict[str, str]:
    """Commit and dirty flag of the working tree the stage runs in."""
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    return {"git.commit": _git("rev-parse", "HEAD") or "none", "git.dirty": str(bool(dirty)).lower()}


def execution(params_file: Path = Path("params.yaml")) -> tuple[str, str]:
    """(id, display name) of the pipeline execution this stage belongs to."""
    name = os.environ.get("DVC_EXP_NAME") or _git("rev-parse", "--short", "HEAD") or "no-commit"
    digest = hashlib.md5(params_file.read_bytes()).hexdigest()[:8] if params_file.exists() else "none"
    return f"{name}-{digest}", name


def flatten(tree: Mapping, prefix: str = "") -> dict[str, object]:
    """Nested params as flat `section.key` entries, the keys users see in params.yaml."""
    flat: dict[str, object] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat |= flatten(value, f"{name}.")
        else:
            flat[name] = value
    return flat


def connect(experiment: str):
    """Point MLflow at the store and fail within seconds, naming the URI, if it cannot be reached."""
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", "5")
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # a tqdm bar garbles a DVC log
    import mlflow
    from mlflow.tracking import MlflowClient

    uri = tracking_uri()
    mlflow.set_tracking_uri(uri)
    client = MlflowClient(uri)
    try:
        found = client.get_experiment_by_name(experiment)
        if found is None:
            location = None
            if uri.startswith("sqlite:"):
                location = (repo_root() / "mlruns").as_uri()
            experiment_id = client.create_experiment(
                experiment, artifact_location=location, tags=dict([EXPERIMENT_KIND])
            )
        else:
            experiment_id = found.experiment_id
            if EXPERIMENT_KIND[0] not in found.tags:  # a store made before the kind was set
                client.set_experiment_tag(experiment_id, *EXPERIMENT_KIND)
    except Exception as error:  # every client failure means the same thing to the user
        raise TrackingError(f"MLflow tracking store {uri} is unreachable or refused: {error}") from error
    return client, experiment_id


def _parent_run(client, experiment_id: str) -> str:
    run_key, name = execution()
    found = client.search_runs(
        [experiment_id],
        filter_string=f"tags.`{EXECUTION_TAG}` = '{run_key}' and tags.`{KIND_TAG}` = 'execution'",
        max_results=1,
    )
    if found:
        return found[0].info.run_id
    tags = {EXECUTION_TAG: run_key, KIND_TAG: "execution", "mlflow.runName": name} | git_state()
    tags |= {"mlflow.source.name": "dvc.yaml", "mlflow.source.type": "LOCAL"}  # the runs table's Source
    tags |= {
        "dvc.exp_name": os.environ.get("DVC_EXP_NAME", ""),
        "dvc.baseline_rev": os.environ.get("DVC_EXP_BASELINE_REV", ""),
    }
    return client.create_run(experiment_id, tags=tags, run_name=name).info.run_id


def log_sections(sections: Mapping[str, BaseModel], run_id: str | None = None) -> None:
    """Typed params sections as a run's params (the active run's by default), flat `section.key`: the
    values that ran, defaults filled in, not the text of params.yaml.

    Keys the run has already are left as they are (MLflow refuses to change a param): a parent run keeps
    the value of the stage that logged it first, which differs only after an uncommitted code change.
    """
    import mlflow

    run_id = run_id or mlflow.active_run().info.run_id
    logged = mlflow.MlflowClient().get_run(run_id).data.params
    dumped = {name: section.model_dump(mode="json") for name, section in sections.items()}
    items = [(k, "" if v is None else v) for k, v in flatten(dumped).items() if k not in logged]
    for i in range(0, len(items), 100):  # MLflow caps a batch at 100 params
        mlflow.log_params(dict(items[i : i + 100]), run_id=run_id)


def log_datasets(run_id: str, inputs: Mapping[str, str]) -> None:
    """Each input path as an MLflow dataset of the run: the path as name and local source, its DVC md5
    as digest. The runs table's Dataset column then tells runs on other data apart."""
    from mlflow import MlflowClient
    from mlflow.entities import Dataset, DatasetInput

    datasets = [
        DatasetInput(Dataset(path, md5, source_type="local", source=json.dumps({"uri": path})))
        for path, md5 in inputs.items()
    ]
    MlflowClient().log_inputs(run_id, datasets=datasets)


@contextmanager
def stage_run(
    stage: str, sections: Mapping[str, BaseModel], inputs: Mapping[str, str], experiment: str
) -> Iterator[object]:
    """An MLflow run for one stage under its execution's parent, with the sections it ran and the data
    it read (`inputs`: path -> DVC md5); yields the run.

    Each stage is a process of its own, so the parent is open-ended: the first stage makes it (its start
    time), each one marks it running, adds its sections and datasets to it, and on ending sets its end
    time to now and its status to the stage's, so the parent spans every stage that ran.
    """
    import mlflow

    client, experiment_id = connect(experiment)
    parent = _parent_run(client, experiment_id)
    client.update_run(parent, status="RUNNING")
    run_key, name = execution()
    tags = {EXECUTION_TAG: run_key, KIND_TAG: "stage", "aerofdi.stage": stage} | git_state()
    tags |= {f"input_md5.{k}": v for k, v in inputs.items()}
    status = "FAILED"
    try:
        with mlflow.start_run(
            experiment_id=experiment_id, run_name=f"{stage} · {name}", parent_run_id=parent, tags=tags
        ) as run:
            for run_id in (run.info.run_id, parent):
                log_sections(sections, run_id)
                log_datasets(run_id, inputs)
            yield run
        status = "FINISHED"
    finally:
        client.set_terminated(parent, status)


def input_md5(*paths: Path) -> dict[str, str]:
    """The md5 of each stage input as DVC 3 computes it (a folder's ends in `.dir`), so an MLflow run and
    `dvc.lock` name the same data by the same digest."""
    out = {}
    for path in map(Path, paths):
        if path.is_dir():
            files = sorted((p.relative_to(path).as_posix(), p) for p in path.rglob("*") if p.is_file())
            listing = [{"md5": file_md5(p), "relpath": name} for name, p in files]
            digest = hashlib.md5(json.dumps(listing, sort_keys=True).encode()).hexdigest() + ".dir"
        else:
            digest = file_md5(path)
        out[path.as_posix()] = digest
    return out


def log_model_folder(folder: Path, name: str, model_type: str) -> str:
    """A trained network's folder (state_dict + JSON, as DVC keeps it) as an MLflow 3 logged model of the
    active run, tagged with its DVC md5 and given the run's params; returns its id, for `log_metrics`.

    It fills the runs table's Models column and the model view. No pickle, no MLmodel file: the
    servable model is the diagnoser `register` logs, which holds these folders.
    """
    import mlflow
    from mlflow.entities import LoggedModelOutput, LoggedModelStatus

    client, run = mlflow.MlflowClient(), mlflow.active_run()
    run_id = run.info.run_id
    ((path, md5),) = input_md5(folder).items()
    model = client.create_logged_model(
        run.info.experiment_id,
        name=name,
        source_run_id=run_id,
        tags={MD5_TAG: md5, "aerofdi.path": path},
        params=client.get_run(run_id).data.params,
        model_type=model_type,
    )
    client.log_outputs(run_id, [LoggedModelOutput(model.model_id, step=0)])
    client.log_model_artifacts(model.model_id, str(folder))
    client.finalize_logged_model(model.model_id, LoggedModelStatus.READY)
    return model.model_id


def headline(metrics: Mapping[str, float], splits: Iterable[str] = ("val", "test")) -> dict[str, float]:
    """The metrics `<model>/<split>/<quantity>` of these splits whose quantity is a HEADLINE one."""
    keep = {f"{split}/{quantity}" for split in splits for quantity in HEADLINE}
    return {k: v for k, v in metrics.items() if k.partition("/")[2] in keep}


def sensor_means(metrics: Mapping[str, float]) -> dict[str, float]:
    """`cnn/<split>/<quantity>_mean`: the mean of `cnn_<sensor>/<split>/<quantity>` over the sensors there."""
    values = defaultdict(list)
    for key, value in metrics.items():
        model, _, rest = key.partition("/")
        if model.startswith("cnn_"):
            values[f"cnn/{rest}_mean"].append(value)
    return {k: sum(v) / len(v) for k, v in values.items()}


def log_headline(metrics: Mapping[str, float]) -> None:
    """The active stage run's headline metrics onto its execution's parent run, with the means over the
    sensors of the CNNs' that the parent has now: comparing two executions is comparing two rows."""
    import mlflow

    parent = mlflow.active_run().data.tags[PARENT_TAG]
    mlflow.log_metrics(headline(metrics), run_id=parent)
    means = sensor_means(headline(mlflow.MlflowClient().get_run(parent).data.metrics))
    if means:
        mlflow.log_metrics(means, run_id=parent)


def lineage(run_id: str) -> tuple[dict[str, str], dict[str, float]]:
    """What made the data a run read: the DVC md5 of its inputs and of the inputs of the runs whose logged
    models are those inputs, and those models' metrics. Empty where no logged model has the md5."""
    from mlflow import MlflowClient

    client = MlflowClient()
    run = client.get_run(run_id)
    digests = {d.dataset.name: d.dataset.digest for d in run.inputs.dataset_inputs}
    listed = ", ".join(f"'{md5}'" for md5 in digests.values())
    models = client.search_logged_models(
        [run.info.experiment_id],
        filter_string=f"tags.`{MD5_TAG}` IN ({listed})",
        order_by=[{"field_name": "creation_timestamp", "ascending": False}],
    )
    newest: dict[str, object] = {}
    for model in models:  # of identical retrainings, the last one
        newest.setdefault(model.tags[MD5_TAG], model)
    metrics: dict[str, float] = {}
    for model in newest.values():
        metrics |= {m.key: m.value for m in model.metrics or []}
        source = client.get_run(model.source_run_id)
        digests |= {d.dataset.name: d.dataset.digest for d in source.inputs.dataset_inputs}
    return digests, metrics


def lightning_metrics_callback(prefix: str):
    """A Lightning callback that logs the trainer's metrics to the active MLflow run at each validation.

    The step is the optimiser step: with windowed training that is the paper's "epoch" (one update).
    """
    import lightning as L
    import mlflow

    class _Log(L.Callback):
        def on_validation_end(self, trainer, module):
            if trainer.sanity_checking or not trainer.is_global_zero:
                return
            values = {
                f"{prefix}/{k}": float(v) for k, v in trainer.callback_metrics.items() if v.numel() == 1
            }
            mlflow.log_metrics(values, step=trainer.global_step)

    return _Log()
