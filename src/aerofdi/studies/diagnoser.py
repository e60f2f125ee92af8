"""Stage `diagnoser`: the pipeline's diagnoser (models/) as an operator meets it, on whole labelled recordings.

The window study scores windows that lie wholly inside or outside a fault; here the trained diagnoser
runs over whole recordings as `aerofdi diagnose` and its streaming form do (window every
`diagnoser.stride`, soft vote per sample), and is scored by what an operator sees:
- detection delay per fault type: fault onset to the end of the first window that overlaps the fault
  and is called its type (the moment a streaming run has that decision); a fault never called its type
  is missed;
- false alarms per hour: fault intervals the diagnoser reports on a sensor of a recording in which
  that sensor is never faulty, per hour of such recording (healthy recordings and spill-over apart);
- fault reconstruction (§3.5): RMSE against the noise-free truth on faulty samples, of the raw reading
  and of the reconstructed signal (the PGNN prediction where the sensor is judged faulty).
The recordings are those of `studies.diagnoser.split` (data/interim); writes diagnoser_evaluation.{json,md}.
An empty split (a rig folder without holdout/) gives no rows: no fault types, false alarms or sensors.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.benchmark.scoring import fault_events
from aerofdi.channels import (
    FAULT_TYPES,
    NORMAL,
    SAMPLE_RATE_HZ,
    SENSORS,
    fault_column,
    prediction_column,
    true_column,
)
from aerofdi.classifier.reconstruction import reconstruction_rmse
from aerofdi.config import load_params
from aerofdi.diagnoser.files import load_diagnoser, settings_from_params

REPORT = paths.REPORTS / "diagnoser_evaluation"  # .json and .md


def detection_delays(windows: pd.DataFrame, events, time: np.ndarray) -> list[tuple[str, float]]:
    """(type, delay in s, NaN if missed) of each fault event, from one sensor's classified windows."""
    out = []
    for kind, start, end in events:
        hit = windows[(windows["class"] == kind) & (windows["end"] > start) & (windows["start"] < end)]
        out.append((kind, float(hit["end_time"].min() - time[start]) if len(hit) else float("nan")))
    return out


def evaluate_recording(diagnoser, frame: pd.DataFrame, name: str) -> dict:
    """Delays, false alarms and reconstruction of one labelled recording (physical units)."""
    diagnosis = diagnoser.diagnose(frame, name)
    time = frame["time"].to_numpy(float)
    hours = len(frame) / SAMPLE_RATE_HZ / 3600
    faulty_any = any(fault_events(frame, s) for s in SENSORS)
    samples = diagnosis.samples
    result: dict = {"delays": [], "alarms": [], "reconstruction": []}
    for sensor in SENSORS:
        events = fault_events(frame, sensor)
        mine = diagnosis.windows[diagnosis.windows["sensor"] == sensor]
        result["delays"] += [(sensor, *d) for d in detection_delays(mine, events, time)]
        if not events:
            reported = int((diagnosis.intervals["sensor"] == sensor).sum())
            result["alarms"].append((sensor, "spillover" if faulty_any else "healthy", reported, hours))
            continue
        if true_column(sensor) in frame:
            called = samples[f"class_{sensor}"].to_numpy(str)
            diagnosed = called != NORMAL
            faulty = frame[fault_column(sensor)].to_numpy(str) != NORMAL
            _, rmse = reconstruction_rmse(
                samples[sensor],
                samples[prediction_column(sensor)],
                frame[true_column(sensor)],
                diagnosed,
                faulty,
            )
            result["reconstruction"].append((sensor, rmse["rmse_raw"], rmse["rmse_reconstructed"]))
    return result


def summarise(results: list[dict]) -> dict:
    """Delay median and 90th percentile per fault type, misses, false alarms per hour, reconstruction RMSE."""
    if not results:  # nothing diagnosed: no row, rather than a fault type with 0 faults and a NaN delay
        return {"detection": {}, "false_alarms_per_hour": {}, "reconstruction": {}}
    delays = pd.DataFrame([d for r in results for d in r["delays"]], columns=["sensor", "kind", "delay_s"])
    alarms = pd.DataFrame(
        [a for r in results for a in r["alarms"]], columns=["sensor", "context", "alarms", "hours"]
    )
    rebuilt = pd.DataFrame(
        [x for r in results for x in r["reconstruction"]], columns=["sensor", "raw", "rebuilt"]
    )
    by_kind = {}
    for kind in FAULT_TYPES:
        d = delays.loc[delays["kind"] == kind, "delay_s"]
        found = d.dropna()
        by_kind[kind] = {
            "faults": len(d),
            "detected": len(found),
            "delay_median_s": float(found.median()) if len(found) else float("nan"),
            "delay_p90_s": float(found.quantile(0.9)) if len(found) else float("nan"),
        }
    per_hour = {}
    for context, rows in alarms.groupby("context"):
        per_hour[context] = {
            s: float(g["alarms"].sum() / g["hours"].sum()) for s, g in rows.groupby("sensor")
        }
        per_hour[context]["all"] = float(rows["alarms"].sum() / rows.groupby("sensor")["hours"].sum().sum())
    # RMSE over faults is a mean of squares: recombine per sensor from the per-fault values
    reconstruction = {
        s: {
            "rmse_raw": float(np.sqrt((g["raw"] ** 2).mean())),
            "rmse_reconstructed": float(np.sqrt((g["rebuilt"] ** 2).mean())),
            "faults": len(g),
        }
        for s, g in rebuilt.groupby("sensor")
    }
    return {"detection": by_kind, "false_alarms_per_hour": per_hour, "reconstruction": reconstruction}


def markdown(summary: dict) -> str:
    title = f"# The diagnoser on whole {summary['split']} recordings (`dvc repro studies/dvc.yaml:diagnoser`)"
    if not summary["recordings"]:
        return f"{title}\n\nThe {summary['split']} split has no recordings: nothing to score.\n"
    lines = [
        title,
        "",
        f"{summary['recordings']} recordings, windows every `diagnoser.stride` samples, as `aerofdi diagnose` "
        "runs. Delay: fault onset to the end of the first window over the fault called its type.",
        "",
        "| fault type | faults | detected | delay median (s) | delay p90 (s) |",
        "|---|---|---|---|---|",
    ]
    for kind, d in summary["detection"].items():
        lines.append(
            f"| {kind} | {d['faults']} | {d['detected']} | {d['delay_median_s']:.1f} | {d['delay_p90_s']:.1f} |"
        )
    lines += [
        "",
        "False alarms per hour (fault intervals reported on a sensor that is never faulty in the "
        "recording; `all`: per sensor-hour):",
        "",
        "| recordings | " + " | ".join(SENSORS) + " | all sensors |",
        "|---" * (len(SENSORS) + 2) + "|",
    ]
    for context, row in summary["false_alarms_per_hour"].items():
        lines.append(
            f"| {context} | "
            + " | ".join(f"{row.get(s, float('nan')):.1f}" for s in (*SENSORS, "all"))
            + " |"
        )
    lines += [
        "",
        "Reconstruction on faulty samples, RMSE against the noise-free truth (physical units):",
        "",
        "| sensor | faults | raw reading | reconstructed |",
        "|---|---|---|---|",
    ]
    for s, r in summary["reconstruction"].items():
        lines.append(f"| {s} | {r['faults']} | {r['rmse_raw']:.4g} | {r['rmse_reconstructed']:.4g} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    params = load_params(paths.PARAMS)
    split = params.studies.diagnoser.split
    settings = settings_from_params(
        params.residuals, params.diagnoser, params.predictor.predict, params.contract
    )
    diagnoser = load_diagnoser(paths.MODELS, settings)
    frame = pd.read_parquet(paths.split_file(paths.INTERIM, split))
    results = [
        evaluate_recording(diagnoser, recording.reset_index(drop=True), str(name))
        for name, recording in frame.groupby("recording", sort=True)
    ]
    summary = {"split": split, "recordings": len(results)} | summarise(results)
    atomic_write_text(REPORT.with_suffix(".json"), json.dumps(summary, indent=1) + "\n")
    atomic_write_text(REPORT.with_suffix(".md"), markdown(summary))
    print(markdown(summary))


if __name__ == "__main__":
    main()
