"""The champion/challenger gate: promote the new model only if it is not worse on the frozen holdout.

Both models diagnose the holdout recordings (`data/interim/holdout.parquet`, which neither trained on)
and the new batch whole, as an operator runs them. Only the holdout decides: the challenger trained on
part of the batch, so its batch score flatters it; the batch scores show how the champion copes with the
new data. The decision is `decide`, a pure function of the two holdout scores (isolation and false alarms
per sensor-hour); the first model of the name is promoted. Beside it, the change's 95 % interval from
resampling the same whole recordings for both (`paired_interval`) says whether the holdout is large
enough to resolve a change of the tolerance's size.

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

import numpy as np
import pandas as pd

from aerofdi import paths
from aerofdi.retrain.params import RetrainParams
from aerofdi.retrain.score import FALSE_ALARMS, ISOLATION, operator_metric, score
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
    """Promote unless isolation drops more than `isolation_tolerance` or false alarms per sensor-hour rise
    more than `false_alarm_tolerance`.

    A score the champion lacks (no events, no healthy hours) is not compared; one the challenger lacks
    where the champion has it counts as a failure.
    """
    if champion is None:
        return Decision(True, "first model: there is no champion to compare with")
    isolation, alarms = operator_metric(ISOLATION, DECIDING), operator_metric(FALSE_ALARMS, DECIDING)
    checks = [
        (isolation, "isolation", champion[isolation] - challenger[isolation], params.isolation_tolerance),
        (
            alarms,
            "false alarms per sensor-hour",
            challenger[alarms] - champion[alarms],
            params.false_alarm_tolerance,
        ),
    ]
    failures, kept = [], []
    for key, label, worse, tolerance in checks:
        text = f"{label} {champion[key]:.3f} -> {challenger[key]:.3f}"
        if math.isfinite(champion[key]) and not worse <= tolerance + 1e-12:
            failures.append(f"{text}, worse by more than {tolerance:g}")
        else:
            kept.append(f"{text} within {tolerance:g}")
    return Decision(not failures, f"{DECIDING}: " + "; ".join(failures or kept))


def paired_interval(
    champion: pd.DataFrame, challenger: pd.DataFrame, resamples: int = 1000, seed: int = 0
) -> dict[str, list[float]]:
    """The 95 % bootstrap interval of challenger - champion in isolation and false alarms per sensor-hour,
    both models' counts summed over the same resampled whole recordings (`score.COUNTS` per recording)."""
    challenger = challenger.loc[champion.index]
    n = len(champion)
    draws = (
        np.random.default_rng(seed).multinomial(n, np.full(n, 1 / n), resamples) if n else np.zeros((0, 0))
    )
    ratio = {ISOLATION: ("isolated", "events"), FALSE_ALARMS: ("alarms", "hours")}
    out = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        for metric, (top, bottom) in ratio.items():
            change = [
                (draws @ t[top].to_numpy()) / (draws @ t[bottom].to_numpy()) for t in (challenger, champion)
            ]
            finite = (change[0] - change[1])[np.isfinite(change[0] - change[1])]
            out[metric] = (
                [float(v) for v in np.percentile(finite, [2.5, 97.5])] if finite.size else [math.nan] * 2
            )
    return out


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
    counts: dict[tuple[str, str], pd.DataFrame] = {}
    for role, version in (("challenger", challenger), ("champion", champion)):
        if version is None:
            continue
        progress(f"gate: loading the {role}, {name} version {version}")
        diagnoser = open_diagnoser(f"models:/{name}/{version}")
        for set_name, recordings in sets.items():

            def step(done: int, n=len(recordings), set_name=set_name) -> None:
                if done == n or done % 10 == 0:
                    progress(f"gate: {role} v{version} on the {set_name}: {done}/{n} recordings")  # noqa: B023 (called inside the loop)

            scored = score(diagnoser, recordings, set_name, step)
            scores[set_name][role], counts[set_name, role] = scored.metrics, scored.counts
    decision = decide(scores[DECIDING]["challenger"], scores[DECIDING].get("champion"), params)
    report = {
        "model": name,
        "challenger": challenger,
        "champion": champion,
        "scores": scores,
        "recordings": {set_name: len(r) for set_name, r in sets.items()},
        "decision": decision.outcome,
        "reason": decision.reason,
        "tolerance": {ISOLATION: params.isolation_tolerance, FALSE_ALARMS: params.false_alarm_tolerance},
        "decided_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    if champion is not None:
        change = paired_interval(
            counts[DECIDING, "champion"], counts[DECIDING, "challenger"], params.resamples
        )
        report["change_ci95"] = change
        for metric, (lo, hi) in change.items():
            if not (hi - lo) / 2 < report["tolerance"][metric]:
                progress(
                    f"gate: the holdout cannot resolve a change of {metric} the size of its tolerance "
                    f"({report['tolerance'][metric]:g}): the change's 95 % interval is [{lo:.3f}, {hi:.3f}]; "
                    "a larger holdout (rig.recordings_per_fault.holdout, rig.healthy_recordings.holdout, or "
                    "more recordings in holdout/) narrows it"
                )
    return report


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
        mlflow.log_params({f"retrain.tolerance.{k}": v for k, v in report["tolerance"].items()})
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
