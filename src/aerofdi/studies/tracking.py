"""A study's MLflow runs: one study run per execution, with a child run per training or diagnosis row.

The stages of a study run as separate processes, possibly at once (several `dvc repro` processes, a SLURM
array); the first one to ask makes the study run, keyed like the pipeline's execution (commit or DVC
experiment, and params.yaml). Two that ask at the same moment make one each: both then keep the older,
and the younger one's maker deletes it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager

from aerofdi.tracking import EXECUTION_TAG, KIND_TAG, connect, execution, git_state

STUDY_TAG = "aerofdi.study"


def study_run(study: str, experiment: str) -> tuple[str, str]:
    """(experiment id, run id) of this execution's run of `study`, made if no stage has made it yet."""
    client, experiment_id = connect(experiment)
    key, name = execution()
    query = (
        f"tags.`{KIND_TAG}` = 'study' and tags.`{STUDY_TAG}` = '{study}' and tags.`{EXECUTION_TAG}` = '{key}'"
    )

    def oldest():
        found = client.search_runs([experiment_id], filter_string=query)
        return min(found, key=lambda r: (r.info.start_time, r.info.run_id)) if found else None

    run = oldest()
    if run is None:
        tags = {KIND_TAG: "study", STUDY_TAG: study, EXECUTION_TAG: key} | git_state()
        mine = client.create_run(experiment_id, tags=tags, run_name=f"study {study} · {name}").info.run_id
        client.set_terminated(mine)
        run = oldest()
        if run.info.run_id != mine:
            client.delete_run(mine)
    return experiment_id, run.info.run_id


@contextmanager
def resumed_study_run(study: str, experiment: str) -> Iterator[object]:
    """The study run as MLflow's active run, for a report stage to log its files to."""
    import mlflow

    experiment_id, run_id = study_run(study, experiment)
    with mlflow.start_run(run_id=run_id, experiment_id=experiment_id) as run:
        yield run


@contextmanager
def child_run(study: str, experiment: str, name: str, tags: Mapping[str, str]) -> Iterator[object]:
    """An MLflow run under the study run (one training, one diagnosis row); yields the active run."""
    import mlflow

    experiment_id, parent = study_run(study, experiment)
    tags = {KIND_TAG: "study_run", STUDY_TAG: study, **tags}
    with mlflow.start_run(experiment_id=experiment_id, run_name=name, parent_run_id=parent, tags=tags) as run:
        yield run
