"""Thin DVC stage entry points: read params, call the pipeline's functions, write outputs atomically."""

from __future__ import annotations

import json
import logging
import re
import sys
import warnings
from collections.abc import Callable, Mapping
from contextlib import contextmanager
from pathlib import Path

from pydantic import BaseModel

from aerofdi import paths
from aerofdi.atomic import atomic_dir
from aerofdi.tracking import TrackingError

# The way back to the last commit after a failed stage. DVC deleted the stage's outputs before it ran,
# and stages before it may have re-run and re-locked (`simulate` does when `ingest.source` changes).
# Git holds params.yaml, dvc.lock and the uncached outputs (metrics, plots, figures, registered.json),
# which DVC cannot restore; DVC's cache holds the rest, as the restored dvc.lock names it. `dvc.yaml` as
# the target: a bare `dvc checkout` also wants the studies' outputs, which this cache may never have held.
GIT_RESTORED = (paths.PARAMS, "dvc.lock", paths.METRICS, paths.PLOTS, paths.FIGURES, paths.REGISTERED)
RESTORE_COMMANDS = (
    f"git checkout HEAD -- {' '.join(str(p) for p in GIT_RESTORED)}",
    f"dvc checkout {paths.PIPELINE}",
)
RESTORE_HINT = (
    "Nothing was written, but DVC deleted this stage's previous outputs before running it, and the "
    "stages before it may have re-run. Fix what is reported above and run `dvc repro` again, or go back "
    "to the last commit's data, models and metrics (this discards uncommitted edits of these files):\n"
    + "\n".join(f"  {command}" for command in RESTORE_COMMANDS)
)
LITLOGGER_TIP = "💡 Tip: For seamless cloud logging"  # Lightning 2.6, on every Trainer without its LitLogger
# torch 2.13 deprecates LeafSpec; Lightning 2.6's CombinedLoader still makes one in every fit.
PYTREE_DEPRECATION = "`isinstance(treespec, LeafSpec)` is deprecated"


def _no_litlogger_tip(record: logging.LogRecord) -> bool:
    return not record.getMessage().startswith(LITLOGGER_TIP)


def quiet_frameworks() -> None:
    """Drop, from the stage's log, Lightning's advertisement for its cloud logger and the torch deprecation
    that Lightning triggers: lines that no setting of ours acts on. Every other warning stays.

    Here, in the entry point, not in the library: filters of logging and warnings are the process's.
    """
    logging.getLogger("lightning.pytorch.utilities.rank_zero").addFilter(_no_litlogger_tip)
    warnings.filterwarnings("ignore", message=re.escape(PYTREE_DEPRECATION), category=FutureWarning)


def run(stage: str, body: Callable[[], None], expected: tuple[type[Exception], ...]) -> None:
    """Run a stage; an expected failure (bad data, bad model) prints its report, not a traceback."""
    quiet_frameworks()
    try:
        body()
    except (*expected, TrackingError) as error:
        print(f"aerofdi {stage}: {error}\n{RESTORE_HINT}", file=sys.stderr)
        sys.exit(1)


def write_json(path: Path, payload: dict) -> None:
    from aerofdi.atomic import atomic_write_text

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(payload, indent=2, sort_keys=True) + "\n")


@contextmanager
def tracked(stage: str, sections: Mapping[str, BaseModel], inputs: list[Path], experiment: str):
    """An MLflow run for the stage, opened before any output is written (a dead store fails fast).

    It logs the typed params sections the stage runs with (defaults filled in), not params.yaml's text,
    and each input as a dataset with the md5 `dvc.lock` gives it.
    """
    from aerofdi.tracking import input_md5, stage_run

    with stage_run(stage, sections, input_md5(*inputs), experiment) as run:
        yield run


def log_metrics(metrics: dict[str, float], step: int | None = None, model_id: str | None = None) -> None:
    """Metrics of the active run; with `model_id`, also of that logged model (its view lists them)."""
    import mlflow

    # NaN too (a precision with no window called that class): every run of a stage has the same keys.
    mlflow.log_metrics({k: float(v) for k, v in metrics.items()}, step=step, model_id=model_id)


__all__ = [
    "GIT_RESTORED",
    "RESTORE_COMMANDS",
    "RESTORE_HINT",
    "atomic_dir",
    "log_metrics",
    "run",
    "tracked",
    "write_json",
]
