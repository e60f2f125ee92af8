"""The champion/challenger gate: promote the new model only if it is not worse on the frozen holdout.

Both models are scored on the holdout recordings (`data/interim/holdout.parquet`, which neither trained
on) and on the new batch. Only the holdout decides: the challenger trained on part of the batch, so its
batch score flatters it; the batch scores show how the champion copes with the new data. The decision
is `decide`, a pure function of the two holdout scores; the first model of the name is promoted.

A decision is recorded, in this order, in `reports/retrain.json`, in an MLflow run (tag
`aerofdi.kind=retrain`), by moving the `champion` alias, and as tags of the challenger's version, the
`aerofdi.gate.decision` tag last: a version without it is gated (again) by the next retrain, which
compares it with the champion fixed at its first attempt (`aerofdi.gate.champion`) and, scoring being
deterministic, reaches the same decision.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import datetime, timezone

import pandas as pd

from aerofdi import paths
from aerofdi.channels import SENSORS
from aerofdi.retrain.params import RetrainParams
from aerofdi.retrain.score import headline, score, sensor_metric
from aerofdi.tracking import CHAMPION

GATE = "aerofdi.gate"
DECISION, REASON, AGAINST, BATCH, RUN = (
    f"{GATE}.{k}" for k in ("decision", "reason", "champion", "batch", "run_id")
)
PROMOTED, REJECTED = "promoted", "rejected"
NO_CHAMPION = "none"
DECIDING = "holdout"  # the scored set whose metrics decide
Recordings = list[tuple[str, pd.DataFrame]]


@dataclass(frozen=True)
class Decision:
    promote: bool
    reason: str

    @property
    def outcome(self) -> str:
        return PROMOTED if self.promote else REJECTED


def decide(
    challenger: Mapping[str, float], champion: Mapping[str, float] | None, params: RetrainParams
) -> Decision:
    """Promote unless the headline drops more than `tolerance` or a sensor more than `sensor_tolerance`.

    A drop is champion - challenger; a metric the champion lacks (no windows) is not compared, one the
    challenger lacks where the champion has it counts as a failure.
    """
    if champion is None:
        return Decision(True, "first model: there is no champion to compare with")
    limits = [(headline(DECIDING), "headline", params.tolerance)]
    limits += [(sensor_metric(s, DECIDING), s, params.sensor_tolerance) for s in SENSORS]
    failures = []
    for key, label, tolerance in limits:
        before, after = champion[key], challenger[key]
        if math.isfinite(before) and not before - after <= tolerance + 1e-12:
            failures.append(f"{label} {before:.3f} -> {after:.3f} drops more than {tolerance:g}")
    if failures:
        return Decision(False, f"{DECIDING}: " + "; ".join(failures))
    return Decision(
        True,
        f"{DECIDING}: headline {champion[headline(DECIDING)]:.3f} -> {challenger[headline(DECIDING)]:.3f} within "
        f"{params.tolerance:g}, no sensor drops more than {params.sensor_tolerance:g}",
    )


def decided(client, name: str, version: str) -> str | None:
    """The recorded decision of a version, None while it has none."""
    return client.get_model_version(name, version).tags.get(DECISION)


def compared_version(client, name: str, version: str) -> str | None:
    """The champion a challenger is compared with (None for the first model), fixed at its first attempt.

    Fixed so that a retrain killed after moving the alias, before its last tag, is completed by one
    that compares with the same champion rather than with the challenger itself.
    """
    from mlflow.exceptions import MlflowException

    against = client.get_model_version(name, version).tags.get(AGAINST)
    if against is None:
        try:
            against = str(client.get_model_version_by_alias(name, CHAMPION).version)
        except MlflowException:  # no champion alias yet
            against = NO_CHAMPION
        client.set_model_version_tag(name, version, AGAINST, against)
    return None if against in (NO_CHAMPION, version) else against


def run_gate(
    name: str,
    challenger: str,
    champion: str | None,
    sets: Mapping[str, Recordings],
    params: RetrainParams,
    progress: Callable[[str], None] = print,
) -> dict:
    """Score both versions on every set, then decide on the holdout; the gate's part of the report."""
    import torch

    from aerofdi.diagnoser.files import open_diagnoser

    torch.set_num_threads(1)  # the small networks gain nothing from more threads, and lose much under load
    scores: dict[str, dict] = {set_name: {} for set_name in sets}
    for role, version in (("challenger", challenger), ("champion", champion)):
        if version is None:
            continue
        progress(f"gate: loading the {role}, {name} version {version}")
        diagnoser = open_diagnoser(f"models:/{name}/{version}")
        for set_name, recordings in sets.items():

            def step(done: int, n=len(recordings), set_name=set_name) -> None:
                if done == n or done % 10 == 0:
                    progress(f"gate: {role} v{version} on the {set_name}: {done}/{n} recordings")  # noqa: B023 (called inside the loop)

            scores[set_name][role] = score(diagnoser, recordings, set_name, step)
    decision = decide(scores[DECIDING]["challenger"], scores[DECIDING].get("champion"), params)
    return {
        "model": name,
        "challenger": challenger,
        "champion": champion,
        "scores": scores,
        "recordings": {set_name: len(r) for set_name, r in sets.items()},
        "decision": decision.outcome,
        "reason": decision.reason,
        "tolerance": params.tolerance,
        "sensor_tolerance": params.sensor_tolerance,
        "decided_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }


def record(report: dict, client, experiment: str) -> str:
    """Write the decision everywhere it is kept, the decision tag last; the MLflow run's id."""
    import mlflow

    from aerofdi.stages import log_metrics, write_json
    from aerofdi.tracking import KIND_TAG, connect, git_state

    write_json(paths.RETRAIN_REPORT, report)
    name, version, batch = report["model"], report["challenger"], report.get("batch") or ""
    _, experiment_id = connect(experiment)
    tags = {
        KIND_TAG: "retrain",
        DECISION: report["decision"],
        "aerofdi.model_version": version,
        AGAINST: report["champion"] or NO_CHAMPION,
        BATCH: batch,
    } | git_state()
    with mlflow.start_run(
        experiment_id=experiment_id, run_name=f"retrain · {batch or 'no new batch'}", tags=tags
    ) as run:
        mlflow.log_params(
            {"retrain.tolerance": report["tolerance"], "retrain.sensor_tolerance": report["sensor_tolerance"]}
        )
        log_metrics(  # the pipeline's names, qualified by the model that scored them
            {
                f"{role}/{key}": value
                for roles in report["scores"].values()
                for role, values in roles.items()
                for key, value in values.items()
            }
        )
        mlflow.log_dict(report, "retrain.json")
    if report["decision"] == PROMOTED:
        client.set_registered_model_alias(name, CHAMPION, version)
    for key, value in (
        (REASON, report["reason"]),
        (BATCH, batch),
        (RUN, run.info.run_id),
        (DECISION, report["decision"]),
    ):
        client.set_model_version_tag(name, version, key, value)
    return run.info.run_id
