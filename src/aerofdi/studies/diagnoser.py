"""Stage `diagnoser`: the pipeline's diagnoser (models/) as an operator meets it, on whole labelled recordings.

The window study scores windows that lie wholly inside or outside a fault; here the trained diagnoser
runs over whole recordings as `aerofdi diagnose` does, and its alarms (the monitor's intervals) are scored
by the benchmark's own functions (`aerofdi.benchmark.scoring`), so that the two figures mean the same:
- per fault type: events, detected, isolated (the first alarm on the sensor names the type), and the delay
  from the onset to the moment the operator is told (`detected_at`);
- false alarms: alarms that overlap no fault of their sensor, per sensor-hour of that sensor's healthy
  time, with the Poisson upper bound; in recordings without any fault (`healthy`) and in recordings with
  a fault (`spillover`: outside the sensor's own fault time, so mostly a fault on another sensor, which
  the closed loop carries) apart;
- the expected calibration error of the alarms' stated confidence;
- fault reconstruction (§3.5): RMSE against the noise-free truth on faulty samples, of the raw reading
  and of the reconstructed signal (the PGNN prediction where the sensor is judged faulty).
The recordings are those of `studies.diagnoser.split` (data/interim), whose amplitudes a rig's labels do
not carry, so every event counts (no amplitude band). Writes diagnoser_evaluation.{json,md}. An empty
split (a rig folder without holdout/) gives no rows.
"""

from __future__ import annotations

import json
from collections.abc import Mapping

import numpy as np
import pandas as pd

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.benchmark.scoring import (
    alarm_right,
    calibration_error,
    false_alarms,
    healthy_hours,
    labelled_truth,
    match_events,
    poisson_rate,
    rates,
)
from aerofdi.channels import NORMAL, SENSORS, fault_column, prediction_column, true_column
from aerofdi.classifier.reconstruction import reconstruction_rmse
from aerofdi.config import load_params
from aerofdi.diagnoser.files import load_diagnoser, settings_from_params
from aerofdi.studies.provenance import provenance

REPORT = paths.REPORTS / "diagnoser_evaluation"  # .json and .md
CONTEXTS = ("healthy", "spillover")  # a recording without any fault; one with a fault on another sensor


def evaluate_recording(diagnoser, frame: pd.DataFrame, name: str) -> tuple[pd.DataFrame, list[tuple]]:
    """The alarms of one labelled recording (its name in `recording`) and the reconstruction error of
    each of its faulty sensors (physical units)."""
    diagnosis = diagnoser.diagnose(frame, name)
    samples, rebuilt = diagnosis.samples, []
    for sensor in SENSORS:
        faulty = frame[fault_column(sensor)].to_numpy(str) != NORMAL
        if faulty.any() and true_column(sensor) in frame:
            _, rmse = reconstruction_rmse(
                samples[sensor],
                samples[prediction_column(sensor)],
                frame[true_column(sensor)],
                samples[f"class_{sensor}"].to_numpy(str) != NORMAL,
                faulty,
            )
            rebuilt.append((sensor, rmse["rmse_raw"], rmse["rmse_reconstructed"]))
    return diagnosis.intervals.assign(recording=name), rebuilt


def false_alarm_rates(truth: pd.DataFrame, alarms: pd.DataFrame, hours: pd.DataFrame) -> dict:
    """{context: {sensor | "all": {count, hours, value, upper95}}}: the false alarms over the healthy time."""
    faulty = set(truth["recording"])
    found: dict = {}
    for context in CONTEXTS:
        spillover = context == "spillover"
        mine = alarms[alarms["recording"].isin(faulty) == spillover]
        exposure = hours[hours["recording"].isin(faulty) == spillover]
        if exposure.empty:
            continue
        found[context] = {}
        for sensor in (*SENSORS, "all"):
            count = len(mine) if sensor == "all" else int((mine["sensor"] == sensor).sum())
            time = (
                exposure["hours"] if sensor == "all" else exposure.loc[exposure["sensor"] == sensor, "hours"]
            )
            rate = poisson_rate(count, float(time.sum()))
            found[context][sensor] = {
                "count": count,
                "hours": float(time.sum()),
                "value": float(rate["value"]),
                "upper95": float(rate["upper95"]),
            }
    return found


def summarise(
    recordings: Mapping[str, pd.DataFrame], intervals: pd.DataFrame, rebuilt: list[tuple], grace_s: float
) -> dict:
    """Events per fault type, false alarms per context and sensor, calibration, reconstruction RMSE."""
    if not recordings:  # nothing diagnosed: no row, rather than a fault type with 0 faults and a NaN delay
        return {"per_type": {}, "false_alarms": {}, "confidence": {}, "reconstruction": {}}
    truth, durations = labelled_truth(recordings)
    events = match_events(truth, intervals, grace_s)
    alarms = false_alarms(truth, intervals, grace_s)
    hours = healthy_hours(truth, durations, grace_s)
    table = pd.DataFrame(rebuilt, columns=["sensor", "raw", "rebuilt"])
    # RMSE over faults is a mean of squares: recombine per sensor from the per-fault values
    reconstruction = {
        s: {
            "rmse_raw": float(np.sqrt((g["raw"] ** 2).mean())),
            "rmse_reconstructed": float(np.sqrt((g["rebuilt"] ** 2).mean())),
            "faults": len(g),
        }
        for s, g in table.groupby("sensor")
    }
    right = alarm_right(truth, intervals, grace_s)
    return {
        "per_type": {kind: rates(group) for kind, group in events.groupby("kind")} | {"all": rates(events)},
        "false_alarms": false_alarm_rates(truth, alarms, hours),
        "confidence": calibration_error(intervals["confidence"].to_numpy(float), right),
        "reconstruction": reconstruction,
    }


def markdown(summary: dict) -> str:
    title = f"# The diagnoser on whole {summary['split']} recordings (`dvc repro studies/dvc.yaml:diagnoser`)"
    if not summary["recordings"]:
        return f"{title}\n\nThe {summary['split']} split has no recordings: nothing to score.\n"

    def pct(value) -> str:
        return "–" if value is None else f"{100 * value:.1f} %"

    def seconds(value) -> str:
        return "–" if value is None else f"{value:.2f}"

    lines = [
        title,
        "",
        summary["provenance"],
        "",
        f"{summary['recordings']} recordings, diagnosed whole as `aerofdi diagnose` does, scored as the "
        "benchmark scores a campaign (`aerofdi.benchmark.scoring`, grace "
        f"{summary['grace_s']:g} s after a fault's end). Isolated: the first alarm on the sensor names the "
        "type. Delay: onset to the moment that alarm was raised. Every event counts: a rig's labels carry "
        "no amplitude.",
        "",
        "| fault type | events | detected | isolated | delay median (s) | delay p90 (s) |",
        "|---|---|---|---|---|---|",
    ]
    for kind, r in summary["per_type"].items():
        lines.append(
            f"| {kind} | {r['events']} | {pct(r['detection_rate'])} | {pct(r['isolation_accuracy'])} "
            f"| {seconds(r['delay_s']['median'])} | {seconds(r['delay_s']['p90'])} |"
        )
    lines += [
        "",
        "False alarms per sensor-hour of healthy time (an alarm that overlaps no fault of its sensor), "
        "count in brackets, and the one-sided 95 % Poisson upper bound; `healthy`: recordings without any "
        "fault, `spillover`: recordings with a fault, outside the sensor's own fault time (mostly a fault "
        "on another sensor, which the closed loop carries):",
        "",
        "| recordings | hours per sensor | " + " | ".join(SENSORS) + " | all sensors |",
        "|---" * (len(SENSORS) + 3) + "|",
    ]
    for context, row in summary["false_alarms"].items():
        cells = [
            f"{r['value']:.3f} ({r['count']}), ≤ {r['upper95']:.3f}"
            for r in (row[s] for s in (*SENSORS, "all"))
        ]
        lines.append(f"| {context} | {row[SENSORS[0]]['hours']:.1f} | " + " | ".join(cells) + " |")
    confidence = summary["confidence"]
    ece = "–" if confidence["ece"] is None else f"{confidence['ece']:.3f}"
    lines += [
        "",
        f"Stated confidence: {confidence['alarms']} alarms, {confidence['right']} right; expected calibration "
        f"error {ece}.",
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
    recordings = {str(name): r.reset_index(drop=True) for name, r in frame.groupby("recording", sort=True)}
    scored = [evaluate_recording(diagnoser, recording, name) for name, recording in recordings.items()]
    intervals = pd.concat([alarms for alarms, _ in scored], ignore_index=True) if scored else pd.DataFrame()
    rebuilt = [row for _, rows in scored for row in rows]
    grace_s = params.diagnoser.monitor.grace_s
    written = provenance(paths.split_file(paths.INTERIM, split), paths.MODELS)
    summary = {"split": split, "recordings": len(recordings), "grace_s": grace_s, "provenance": written}
    summary |= summarise(recordings, intervals, rebuilt, grace_s)
    atomic_write_text(REPORT.with_suffix(".json"), json.dumps(summary, indent=1) + "\n")
    atomic_write_text(REPORT.with_suffix(".md"), markdown(summary))
    print(markdown(summary))


if __name__ == "__main__":
    main()
