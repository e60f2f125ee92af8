"""MLflow tracking: one experiment, one parent run per pipeline execution, one child run per stage.

The default store is `mlflow.db` (SQLite) with artifacts in `mlruns/`, both at the repository root and
addressed by absolute paths, so `dvc exp run`, `--temp` and the queue (which run in copies under
`.dvc/tmp/exps/`) log to the same place. `MLFLOW_TRACKING_URI` points it at a team's server instead.
An execution is named after the DVC experiment (`DVC_EXP_NAME`) or the git short sha; its id also
hashes params.yaml, so two `dvc repro` runs with different params are two executions in the UI.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from pydantic import BaseModel

from aerofdi.atomic import file_md5

KIND_TAG = "aerofdi.kind"
EXECUTION_TAG = "aerofdi.execution"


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
            experiment_id = client.create_experiment(experiment, artifact_location=location)
        else:
            experiment_id = found.experiment_id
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
    tags |= {
        "dvc.exp_name": os.environ.get("DVC_EXP_NAME", ""),
        "dvc.baseline_rev": os.environ.get("DVC_EXP_BASELINE_REV", ""),
    }
    run = client.create_run(experiment_id, tags=tags, run_name=name)
    client.set_terminated(run.info.run_id)
    return run.info.run_id


def log_sections(sections: Mapping[str, BaseModel]) -> None:
    """Typed params sections as the active run's params, flat `section.key`: the values that ran,
    defaults filled in, not the text of params.yaml."""
    import mlflow

    dumped = {name: section.model_dump(mode="json") for name, section in sections.items()}
    items = [(k, "" if v is None else v) for k, v in flatten(dumped).items()]
    for i in range(0, len(items), 100):  # MLflow caps a batch at 100 params
        mlflow.log_params(dict(items[i : i + 100]))


@contextmanager
def stage_run(
    stage: str, sections: Mapping[str, BaseModel], inputs: Mapping[str, str], experiment: str
) -> Iterator[object]:
    """An MLflow run for one stage under its execution's parent, with the sections it ran; yields the run."""
    import mlflow

    client, experiment_id = connect(experiment)
    parent = _parent_run(client, experiment_id)
    run_key, name = execution()
    tags = {EXECUTION_TAG: run_key, KIND_TAG: "stage", "aerofdi.stage": stage} | git_state()
    tags |= {f"input_md5.{k}": v for k, v in inputs.items()}
    with mlflow.start_run(
        experiment_id=experiment_id, run_name=f"{stage} · {name}", parent_run_id=parent, tags=tags
    ) as run:
        log_sections(sections)
        yield run


def input_md5(*paths: Path) -> dict[str, str]:
    """md5 of each stage input (a file, or a folder's files in order), for the run's tags."""
    out = {}
    for path in paths:
        digest = hashlib.md5()
        root = Path(path)
        files = sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else [root]
        for f in files:
            digest.update(str(f.relative_to(root) if root.is_dir() else f.name).encode())
            digest.update(file_md5(f).encode())
        out[Path(path).as_posix()] = digest.hexdigest()
    return out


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
