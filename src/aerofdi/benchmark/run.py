"""`aerofdi benchmark`: a blind campaign diagnosed whole, recording by recording, as `aerofdi diagnose` does,
and scored as an operator meets it (`benchmark.scoring`).

The campaign is generated once per (seed, campaign settings) under `data/benchmark/seed-<N>/` and reused
when asked again with the same settings. The benchmark reports; it never chooses: no default in
params.yaml is picked on it.
"""

from __future__ import annotations

import itertools
import json
import re
import time
from collections.abc import Callable, Mapping
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi.atomic import atomic_write, atomic_write_text
from aerofdi.benchmark.campaign import RECORDINGS, CampaignParams, check_seed, write_campaign
from aerofdi.benchmark.injected import write_injected
from aerofdi.benchmark.report import FIGURE_FILES, figures, markdown
from aerofdi.benchmark.scoring import Scores, paired_difference, score
from aerofdi.channels import SENSORS, physics_column, true_column
from aerofdi.classifier.windows import residual_column
from aerofdi.config import Params
from aerofdi.diagnoser.core import Diagnoser, Diagnosis, Scored
from aerofdi.diagnoser.monitor import loop_masks, sensor_events
from aerofdi.physics.predict import predict_recordings as predict_physics
from aerofdi.tracking import input_md5
from aerofdi.workers import process_pool

REPORT_FILES = ("benchmark.json", "benchmark.md", "benchmark_events.csv", "benchmark_false_alarms.csv")
DRIFT_VISIBLE_K = 2.0  # drift delay also counted from when its deviation reaches k x the healthy spread


def campaign_folder(
    root: Path, campaign: CampaignParams, params: Params, progress=None, workers: int | None = None
) -> Path:
    """The campaign's folder, generated unless one with the same settings (and source files) is there:
    `seed-<N>` of the virtual rig (simulated in `workers` processes), `<source folder>-seed-<N>` of a
    rig's recordings."""
    check_seed(campaign.seed, params)
    if campaign.source is None:
        folder = Path(root) / f"seed-{campaign.seed}"
    else:
        source = Path(campaign.source)
        campaign = campaign.model_copy(update={"source_md5": input_md5(source)[source.as_posix()]})
        folder = Path(root) / f"{source.name}-seed-{campaign.seed}"
    saved = folder / "campaign.json"
    if not (saved.is_file() and CampaignParams.model_validate_json(saved.read_text()) == campaign):
        if campaign.source is None:
            write_campaign(params, campaign, folder, progress, workers)
        else:
            write_injected(params, campaign, Path(campaign.source), folder, progress)
    return folder


@dataclass
class CampaignDiagnosis:
    """What the scoring needs of the diagnosed campaign, gathered recording by recording (a campaign's
    samples would not fit in memory): intervals, healthy residual spread, levels and reconstruction."""

    intervals: pd.DataFrame  # what the diagnoser reported, with a recording column
    residual_spread: dict[str, float]  # per sensor, normalised, over the healthy recordings
    event_level: pd.Series  # per truth row: the mean true reading of its sensor during the event
    reconstruction: dict[str, dict[str, float]]  # per sensor: RMSE against the truth on faulty samples


ESTIMATES = ("reconstructed", "physics", "reading")  # scored against the truth on faulty samples


def diagnose_campaign(
    diagnoser: Diagnoser,
    folder: Path,
    truth: pd.DataFrame,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
) -> CampaignDiagnosis:
    """Every recording diagnosed whole, as `aerofdi diagnose` does, and the physics-only prediction beside.

    With `workers` > 1 the recordings are diagnosed in that many processes of one torch thread each (the
    LSTM's recurrence gains little from a second thread, a second process doubles the rest); the results
    are gathered in the recordings' order, so the sums are the serial run's up to float rounding (a
    worker's one torch thread against the serial run's several).
    """
    recordings = pd.read_csv(folder / "recordings.csv")
    healthy = set(recordings.loc[recordings["healthy"], "recording"])
    events = truth.groupby("recording").groups
    jobs = [
        (name, name in healthy, truth.loc[events[name]] if name in events else truth.iloc[:0])
        for name in recordings["recording"]
    ]
    intervals, level = [], pd.Series(np.nan, index=truth.index)
    moments = {s: np.zeros(3) for s in SENSORS}  # n, sum, sum of squares of healthy residuals
    squares = {s: dict.fromkeys((*ESTIMATES, "samples"), 0.0) for s in SENSORS}
    with ExitStack() as stack:
        if workers > 1:
            pool = stack.enter_context(process_pool(workers, _start_worker, (diagnoser,)))
            results = pool.map(_diagnosed_in_worker, itertools.repeat(folder), jobs, chunksize=4)
        else:
            results = (diagnose_recording(diagnoser, folder, *job) for job in jobs)
        for i, result in enumerate(results):
            intervals.append(result.intervals)
            for s, m in result.moments.items():
                moments[s] += m
            for row, sensor, true_level, errors in result.events:
                level[row] = true_level
                for estimate, value in errors.items():
                    squares[sensor][estimate] += value
            if progress:
                progress(i + 1, len(jobs))
    spread = {s: _std(*m) for s, m in moments.items()}
    rmse = {
        s: {e: float(np.sqrt(sq[e] / sq["samples"])) for e in ESTIMATES} | {"samples": int(sq["samples"])}
        for s, sq in squares.items()
        if sq["samples"]
    }
    return CampaignDiagnosis(pd.concat(intervals, ignore_index=True), spread, level, rmse)


@dataclass(frozen=True)
class RecordingResult:
    """What the campaign's scores keep of one diagnosed recording."""

    intervals: pd.DataFrame  # the diagnosis's, with a recording column
    moments: dict[str, np.ndarray]  # per sensor, healthy recordings only: n, sum, sum of squares of residuals
    events: list[tuple[int, str, float, dict[str, float]]]  # truth row, sensor, true level, squared errors


def diagnose_recording(
    diagnoser: Diagnoser, folder: Path, name: str, healthy: bool, events: pd.DataFrame
) -> RecordingResult:
    """One campaign recording diagnosed whole; its truth rows `events` scored against the truth."""
    from aerofdi.data.recordings import read_recording

    frame = read_recording(folder / RECORDINGS / f"{name}.parquet")
    scored = diagnoser.scored(frame, name)
    diagnosis = diagnoser.assemble(*scored)
    time, samples = diagnosis.samples["time"].to_numpy(), diagnosis.samples
    moments = {}
    if healthy:
        for s in SENSORS:
            r = samples[residual_column(s)].to_numpy(float)
            moments[s] = np.array([r.size, r.sum(), (r**2).sum()])
    scored_events = []
    if len(events):
        physics = predict_physics(diagnoser.linear_model, diagnoser.check(frame, name))
        for row, event in events.iterrows():
            s, inside = event["sensor"], (time >= event["onset_s"]) & (time < event["end_s"])
            true = frame[true_column(s)].to_numpy(float)[inside]
            estimates = {
                "reconstructed": samples[f"reconstructed_{s}"].to_numpy(float)[inside],
                "physics": physics[physics_column(s)].to_numpy(float)[inside],
                "reading": samples[s].to_numpy(float)[inside],
            }
            errors = {e: float(((values - true) ** 2).sum()) for e, values in estimates.items()}
            scored_events.append((row, s, true.mean(), errors | {"samples": float(inside.sum())}))
    intervals = diagnosis.intervals.assign(recording=name, raised_as=raised_as(diagnoser, scored, diagnosis))
    return RecordingResult(intervals, moments, scored_events)


def raised_as(diagnoser: Diagnoser, scored: Scored, diagnosis: Diagnosis) -> np.ndarray:
    """Per interval of `diagnosis`, the kind its alarm was raised as: the monitor's on the recording up to
    the sample it is known at (`SensorTrack.upto`; a stream reports the course up to the end of that
    sample's stride), or its kind where the monitor judges whole courses. One evaluation per alarm,
    where running the live monitor over the recording would evaluate at each look of every open span."""
    intervals, monitor = diagnosis.intervals, diagnoser.monitor
    kinds = intervals["kind"].to_numpy(object).copy()
    if intervals.empty or not monitor.causal:
        return kinds
    tracks, ranges = diagnoser.tracks_of(scored), diagnoser.settings.contract.sensor_range
    known = np.searchsorted(scored.checked["time"].to_numpy(float), intervals["detected_at"].to_numpy(float))
    for i, (sensor, start, at) in enumerate(zip(intervals["sensor"], intervals["start"], known, strict=True)):
        cut = {s: track.upto(int(at) + 1) for s, track in tracks.items()}
        mask = loop_masks(cut, ranges, monitor)[sensor]
        events = sensor_events(cut[sensor], ranges[sensor], monitor.sensors[sensor], monitor, mask)
        told = events.loc[events["start"] == start, "kind"]
        kinds[i] = told.iat[0] if len(told) else kinds[i]
    return kinds


_WORKER: dict = {}  # a worker process's diagnoser, set once when it starts


def _start_worker(diagnoser: Diagnoser) -> None:
    import torch

    torch.set_num_threads(1)
    _WORKER["diagnoser"] = diagnoser


def _diagnosed_in_worker(folder: Path, job: tuple) -> RecordingResult:
    return diagnose_recording(_WORKER["diagnoser"], folder, *job)


def _std(n: float, total: float, squares: float) -> float:
    return float(np.sqrt(max(squares / n - (total / n) ** 2, 0.0))) if n else float("nan")


def drift_visible(truth: pd.DataFrame, diagnosed: CampaignDiagnosis, scaler_std: dict) -> pd.Series:
    """For each drift event, when its deviation first reaches DRIFT_VISIBLE_K x the sensor's healthy
    residual spread (normalised, as the residuals are); NaN if it never does."""
    out = pd.Series(np.nan, index=truth.index)
    for i, event in truth[truth["kind"] == "drift"].iterrows():
        s = event["sensor"]
        deviation = abs(event["amplitude"]) * abs(diagnosed.event_level[i]) / scaler_std[s]  # at the end
        needed = DRIFT_VISIBLE_K * diagnosed.residual_spread[s] / max(deviation, 1e-12)
        if needed <= 1.0:
            out[i] = event["onset_s"] + needed * (event["end_s"] - event["onset_s"])
    return out


def benchmark(
    diagnoser: Diagnoser,
    folder: Path,
    model: dict,
    seed: int,
    progress=None,
    resamples: int = 1000,
    rows: Mapping[str, Diagnoser] | None = None,
    workers: int = 1,
) -> tuple[dict, Scores]:
    """The benchmark's summary (issue 14's JSON shape) and the model's scores; each reference row's
    diagnoser scored on the same campaign by the same code, under `rows`; `workers` processes diagnose."""
    started = time.perf_counter()
    summary, scores = _scored(diagnoser, folder, seed, progress, resamples, workers)
    seconds = {"model": time.perf_counter() - started}
    summary = {"model": model, "seed": seed, "campaign": _campaign(folder)} | summary
    for name, row in (rows or {}).items():
        started = time.perf_counter()
        scored, theirs = _scored(row, folder, seed, progress, resamples, workers)
        summary.setdefault("rows", {})[name] = {k: v for k, v in scored.items() if k in ROW_KEYS} | {
            MODEL_MINUS_ROW: paired_difference(scores.resampled, theirs.resampled)
        }
        seconds[name] = time.perf_counter() - started
    return summary | {"diagnosis_seconds": seconds}, scores


# what a reference row reports, and the model's headline less the row's (paired over the same resamples)
ROW_KEYS = ("headline", "confidence", "per_sensor", "per_type", "healthy_residual_spread")
MODEL_MINUS_ROW = "model_minus_row"


def _campaign(folder: Path) -> dict:
    """The campaign's settings (its `source` None where the virtual rig simulated it)."""
    return json.loads((folder / "campaign.json").read_text())


def _scored(
    diagnoser: Diagnoser, folder: Path, seed: int, progress, resamples: int, workers: int = 1
) -> tuple[dict, Scores]:
    truth = pd.read_csv(folder / "truth.csv")
    recordings = pd.read_csv(folder / "recordings.csv")
    diagnosed = diagnose_campaign(diagnoser, folder, truth, progress, workers)
    truth["drift_visible_s"] = drift_visible(truth, diagnosed, diagnoser.scaler.std)
    durations = dict(zip(recordings["recording"], recordings["duration_s"]))
    scores = score(truth, diagnosed.intervals, durations, resamples=resamples, seed=seed)
    summary = scores.summary | {
        "reconstruction": diagnosed.reconstruction,
        "healthy_residual_spread": diagnosed.residual_spread,
    }
    return summary, scores


def summary_json(summary: dict) -> str:
    return json.dumps(summary, indent=2, sort_keys=True, allow_nan=False) + "\n"


def registered_version(model: str) -> dict:
    """The registry entry behind `models:/name@alias` or `models:/name/version` (else just the URI)."""
    info: dict = {"uri": model}
    if not model.startswith("models:/"):
        return info
    from mlflow.tracking import MlflowClient

    from aerofdi.tracking import tracking_uri

    name, _, ref = model.removeprefix("models:/").partition("@")
    client = MlflowClient(tracking_uri())
    if ref:
        version = client.get_model_version_by_alias(name, ref)
    else:
        name, _, number = name.partition("/")
        version = client.get_model_version(name, number)
    return info | {"name": name, "version": int(version.version), "run_id": version.run_id}


def write_reports(summary: dict, scores: Scores, folder: Path, out_dir: Path, git: dict) -> dict:
    """benchmark.json, benchmark.md, the per-event and false-alarm CSVs and the figures, atomically;
    returns the provenance.

    `git` is `git_state()` as the run began: the code that ran is that commit's, whatever another run's
    reports have changed in the tree since."""
    provenance = git | {"campaign_md5": input_md5(folder)[folder.as_posix()]}
    summary = summary | {"provenance": provenance}
    out_dir.mkdir(parents=True, exist_ok=True)
    json_file, md_file, events_file, alarms_file = REPORT_FILES
    atomic_write_text(out_dir / json_file, summary_json(summary))
    atomic_write_text(out_dir / md_file, markdown(summary, provenance))
    for name, table in ((events_file, scores.events), (alarms_file, scores.alarms)):
        with atomic_write(out_dir / name) as temp:
            table.to_csv(temp, index=False)
    # beside the reports: reports/figures/ belongs to the pipeline
    figures(scores.events, out_dir, summary["confidence"]["bins"])
    return provenance


def _headline(scored: dict) -> dict[str, float | None]:
    """The headline (and the confidence's calibration error) as MLflow metrics."""
    h = scored["headline"]
    return {
        "benchmark/confidence_ece": scored.get("confidence", {}).get("ece"),
        "benchmark/detection_rate": h["detection_rate"].get("value"),
        "benchmark/isolation_accuracy": h["isolation_accuracy"].get("value"),
        "benchmark/isolation_at_raise": h["isolation_at_raise"].get("value"),
        "benchmark/kappa": h["kappa"].get("value"),
        "benchmark/false_alarms_per_sensor_hour": h["false_alarms_per_sensor_hour"].get("value"),
        "benchmark/false_alarms_per_sensor_hour_upper95": h["false_alarms_per_sensor_hour"].get("upper95"),
    }


def metric_names(rows) -> list[str]:
    """Each row's name as one segment of an MLflow metric key: a reference row's as it is, a model's
    ("models:/aerofdi-diagnoser/9", "../v9/") with each run of other characters than letters, digits, "-"
    and "." as one "_", numbered where two would read the same."""
    names = []
    for row in rows:
        name = re.sub(r"[^\w\-.]+", "_", row).strip("_")
        name = name if name.strip(".") else "row"
        names.append(name if name not in names else f"{name}_{len(names)}")
    return names


def track(summary: dict, provenance: dict, out_dir: Path, experiment: str) -> str:
    """An MLflow run with the headline and the reports, linked to the model version, whose tags get the
    headline too; returns the run id."""
    from aerofdi.tracking import KIND_TAG, connect

    client, experiment_id = connect(experiment)
    model = summary["model"]
    tags = {
        KIND_TAG: "benchmark",
        "mlflow.runName": f"benchmark-seed-{summary['seed']}",
        "benchmark.source": summary["campaign"].get("source") or "virtual",
        "model.uri": model["uri"],
    }
    tags |= {k: v for k, v in provenance.items() if k.startswith("git.")}
    if "version" in model:
        tags |= {"model.name": model["name"], "model.version": str(model["version"])}
    run = client.create_run(experiment_id, tags=tags)
    run_id = run.info.run_id
    headline = _headline(summary)
    metrics = dict(headline)  # and each reference row's, as benchmark/<row>/<metric>
    for name, row in zip(metric_names(summary.get("rows", {})), summary.get("rows", {}).values()):
        metrics |= {k.replace("benchmark/", f"benchmark/{name}/"): v for k, v in _headline(row).items()}
        metrics |= {
            f"benchmark/{name}/{MODEL_MINUS_ROW}/{k}": v["value"] for k, v in row[MODEL_MINUS_ROW].items()
        }
    for key, value in metrics.items():
        if value is not None:
            client.log_metric(run_id, key, float(value))
    client.log_param(run_id, "benchmark.seed", summary["seed"])
    client.log_param(run_id, "benchmark.campaign_md5", provenance["campaign_md5"])
    for name in (*REPORT_FILES, *FIGURE_FILES):
        client.log_artifact(run_id, str(out_dir / name))
    client.set_terminated(run_id)
    if "version" in model:
        for key, value in headline.items():
            if value is not None:
                client.set_model_version_tag(model["name"], str(model["version"]), key, f"{value:.4g}")
        client.set_model_version_tag(model["name"], str(model["version"]), "benchmark/run_id", run_id)
    return run_id
