"""The benchmark's reports: `benchmark.md` (tables a reader takes in at a glance) and three figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi.benchmark.scoring import poisson_rate
from aerofdi.channels import SENSORS

FIGURE_FILES = ("benchmark_detection.png", "benchmark_delays.png", "benchmark_reliability.png")


def _pct(entry) -> str:
    if entry is None:
        return "–"
    value = entry.get("value") if isinstance(entry, dict) else entry
    if value is None:
        return "–"
    text = f"{100 * value:.1f} %"
    ci = entry.get("ci95") if isinstance(entry, dict) else None
    return f"{text} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]" if ci and None not in ci else text


def _num(value, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _made_by(campaign: dict) -> str:
    if campaign.get("source") is None:
        return "simulated by the virtual rig"
    return f"its events injected open-loop into the recordings of `{campaign['source']}` (no spill-over)"


def _least_bounds(per_sensor: dict) -> list[str]:
    """What the campaign's hours can show: the upper bound of a sensor that raised no false alarm at all,
    in each kind of running, at the fewest hours of the six sensors. A bar below it cannot be met on this
    campaign, however good the diagnoser (a larger campaign, `--events`, `--healthy-hours`, can)."""
    shown = []
    for key, label in (
        ("false_alarms_per_hour_healthy_running", "in healthy running"),
        ("false_alarms_per_hour_faults_elsewhere", "during faults elsewhere"),
    ):
        hours = [row[key]["healthy_hours"] for row in per_sensor.values() if key in row]
        if hours and min(hours) > 0:
            least = poisson_rate(0, min(hours))["upper95"]
            shown.append(f"{_num(least, 3)} per hour {label} ({_num(min(hours), 1)} h)")
    if not shown:
        return []
    return [
        "With no false alarm at all, a sensor's upper 95 % bound would still be "
        + " and ".join(shown)
        + ", at the fewest hours of the six sensors: no bar below these can be shown on this campaign.",
        "",
    ]


def _rows_table(summary: dict) -> list[str]:
    """The model's headline beside each reference row's, scored on the same campaign by the same code."""
    if not summary.get("rows"):
        return []
    lines = [
        "## Against the reference diagnosers",
        "",
        "A reference row is the model with the study's random forest as its window classifier (physics_rf: "
        "on the physics residual), its monitor calibrated on validation as the model's was; a row named "
        "by a model URI or folder is that model as it was registered or saved. The last two "
        "columns are the model's figure less the row's, with the 95 % interval of that difference over "
        "the same resamples (the events and hours are shared, so it is narrower than the two intervals "
        "side by side suggest): a difference is claimed where it excludes 0.",
        "",
        "| diagnoser | detection | isolation | kappa | false alarms / sensor-h (upper 95 %) | unknown reported "
        "| confidence ECE | model − row: isolation | model − row: false alarms / sensor-h |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, scored in [("model", summary)] + list(summary["rows"].items()):
        h = scored["headline"]
        fa = h["false_alarms_per_sensor_hour"]
        versus = scored.get("model_minus_row", {})
        lines.append(
            f"| {name} | {_pct(h['detection_rate'])} | {_pct(h['isolation_accuracy'])} | "
            f"{_num(h['kappa'].get('value'))} | {_num(fa.get('value'), 3)} ({_num(fa.get('upper95'), 3)}) | "
            f"{_pct(h.get('unknown_reported'))} | {_num(scored.get('confidence', {}).get('ece'), 3)} | "
            f"{_difference(versus.get('isolation_accuracy'), 1, 100.0)} | "
            f"{_difference(versus.get('false_alarms_per_sensor_hour'), 3)} |"
        )
    return [*lines, ""]


def _difference(entry: dict | None, digits: int, scale: float = 1.0) -> str:
    """A difference of two figures (times `scale`: 100 for rates in points), with its interval."""
    if not entry or entry.get("value") is None or None in entry["ci95"]:
        return "–"
    lo, hi = (scale * v for v in entry["ci95"])
    return f"{scale * entry['value']:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}]"


def _confidence(confidence: dict) -> str:
    """The ECE over every reported interval, and how many of them were right."""
    if confidence.get("ece") is None:
        return "–"
    return (
        f"{confidence['ece']:.3f} over {confidence['alarms']} alarms, {confidence['right']} right "
        f"(`{FIGURE_FILES[2]}`)"
    )


def markdown(summary: dict, provenance: dict) -> str:
    """The report: provenance, headline, per sensor, per type, detectable amplitude, reconstruction."""
    h = summary["headline"]
    fa = h["false_alarms_per_sensor_hour"]
    lines = [
        "# Benchmark: a blind campaign diagnosed whole",
        "",
        f"Model: `{summary['model'].get('uri')}` (version {summary['model'].get('version', '–')}). "
        f"Campaign seed {summary['seed']}, {_made_by(summary.get('campaign', {}))}; {summary['events']} events; "
        f"{summary['healthy_sensor_hours']:.1f} healthy sensor-hours. "
        f"Commit {provenance['git.commit'][:10]} (tree {'dirty' if provenance['git.dirty'] == 'true' else 'clean'}), "
        f"campaign md5 {provenance['campaign_md5']}.",
        "",
        "The headline counts events of amplitude ≥ 2 % and every circuit and stuck event; 95 % intervals "
        "resample whole recordings. The benchmark reports; no setting is chosen on it.",
        "",
        "| | value |",
        "|---|---|",
        f"| detection rate | {_pct(h['detection_rate'])} |",
        f"| isolation accuracy | {_pct(h['isolation_accuracy'])} |",
        f"| isolation at the raise (the type a live operator was told first) | {_pct(h['isolation_at_raise'])} |",
        f"| Cohen's kappa | {_num(h['kappa'].get('value'))} |",
        f"| false alarms per sensor-hour | {_num(fa.get('value'), 3)} (upper 95 % {_num(fa.get('upper95'), 3)}) |",
        f"| untrained kinds reported unknown | {_pct(h.get('unknown_reported'))} |",
        f"| expected calibration error of the confidence | {_confidence(summary.get('confidence', {}))} |",
        "",
        *_rows_table(summary),
        "## Per sensor",
        "",
        "| sensor | detection | isolation | false alarms / h (upper 95 %) | in healthy running | during "
        "faults elsewhere (hours) |",
        "|---|---|---|---|---|---|",
    ]

    def rate(alarms: dict, hours: bool = False) -> str:
        shown = f"{_num(alarms.get('value'), 3)} ({_num(alarms.get('upper95'), 3)})"
        return shown + (f" ({_num(alarms.get('healthy_hours'), 1)} h)" if hours else "")

    for s in SENSORS:
        row = summary["per_sensor"].get(s, {})
        lines.append(
            f"| {s} | {_pct(row.get('detection_rate'))} | {_pct(row.get('isolation_accuracy'))} | "
            f"{rate(row.get('false_alarms_per_hour', {}))} | "
            f"{rate(row.get('false_alarms_per_hour_healthy_running', {}))} | "
            f"{rate(row.get('false_alarms_per_hour_faults_elsewhere', {}), hours=True)} |"
        )
    lines += [
        "",
        *_least_bounds(summary["per_sensor"]),
        "Each false alarm, with the faults on other sensors it overlapped: `benchmark_false_alarms.csv`.",
        "",
        "## Per fault type",
        "",
        "| type | detection | isolation | delay median (s) | delay p90 (s) |",
    ]
    lines.append("|---|---|---|---|---|")
    for kind, row in summary["per_type"].items():
        delay = row.get("delay_s", {})
        lines.append(
            f"| {kind} | {_pct(row.get('detection_rate'))} | {_pct(row.get('isolation_accuracy'))} | "
            f"{_num(delay.get('median'), 1)} | {_num(delay.get('p90'), 1)} |"
        )
    lines += ["", "## Per amplitude band (sized faults)", "", "| band | events | detection | isolation |"]
    lines.append("|---|---|---|---|")
    for band, row in summary.get("per_band", {}).items():
        lines.append(
            f"| {band} | {row.get('events', 0)} | {_pct(row.get('detection_rate'))} | "
            f"{_pct(row.get('isolation_accuracy'))} |"
        )
    lines += ["", "## Amplitude detected in 50 % / 90 % of events", ""]
    kinds = sorted({k for per in summary["detectable_amplitude"].values() for k in per})
    lines += ["| sensor | " + " | ".join(kinds) + " |", "|---" * (len(kinds) + 1) + "|"]
    for s, per in summary["detectable_amplitude"].items():
        cells = [
            f"{_num(None if per.get(k, {}).get('p50') is None else 100 * per[k]['p50'], 2)} / "
            f"{_num(None if per.get(k, {}).get('p90') is None else 100 * per[k]['p90'], 2)} %"
            for k in kinds
        ]
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    lines += ["", "## Reconstruction on faulty samples (RMSE against the truth, physical units)", ""]
    lines += ["| sensor | reconstructed | physics only | faulty reading |", "|---|---|---|---|"]
    for s, row in summary.get("reconstruction", {}).items():
        lines.append(f"| {s} | {row['reconstructed']:.4g} | {row['physics']:.4g} | {row['reading']:.4g} |")
    return "\n".join(lines) + "\n"


def figures(events: pd.DataFrame, out_dir: Path, reliability: list[dict]) -> list[Path]:
    """Detection against amplitude per fault type, the distribution of delays, and the reliability of the
    reported confidence (`reliability`: the bins of `scoring.calibration_error`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    sized = events[events["amplitude"].abs() > 0]
    fig, ax = plt.subplots(figsize=(7, 4))
    edges = np.geomspace(max(sized["amplitude"].abs().min(), 1e-4), sized["amplitude"].abs().max() * 1.001, 8)
    for kind, part in sized.groupby("kind"):
        which = np.digitize(part["amplitude"].abs(), edges) - 1
        rate = [
            part["detected"][which == b].mean() if (which == b).any() else np.nan
            for b in range(len(edges) - 1)
        ]
        ax.plot(np.sqrt(edges[:-1] * edges[1:]) * 100, rate, marker="o", label=kind)
    ax.set(xscale="log", xlabel="amplitude (% of reading)", ylabel="detected", ylim=(-0.05, 1.05))
    ax.legend(fontsize=8)
    ax.set_title("Detection against amplitude")
    amplitude = out_dir / FIGURE_FILES[0]
    fig.tight_layout()
    fig.savefig(amplitude, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4))
    delays = events.dropna(subset=["delay_s"])
    kinds = sorted(delays["kind"].unique())
    if kinds:
        ax.boxplot([delays.loc[delays["kind"] == k, "delay_s"] for k in kinds], tick_labels=kinds, vert=True)
    ax.set(ylabel="delay (s)", title="Detection delay per fault type")
    ax.tick_params(axis="x", labelrotation=30)
    delay = out_dir / FIGURE_FILES[1]
    fig.tight_layout()
    fig.savefig(delay, dpi=110)
    plt.close(fig)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(5, 6), sharex=True, height_ratios=(3, 1))
    filled = [b for b in reliability if b["alarms"]]
    top.plot([0, 1], [0, 1], color="grey", linestyle="--", linewidth=1, label="calibrated")
    top.plot(
        [b["confidence"] for b in filled], [b["accuracy"] for b in filled], marker="o", label="diagnoser"
    )
    top.set(
        ylabel="share of alarms right", xlim=(0, 1), ylim=(-0.02, 1.02), title="Reliability of the confidence"
    )
    top.legend(fontsize=8)
    widths = [0.9 * (b["hi"] - b["lo"]) for b in reliability]
    bottom.bar(
        [(b["lo"] + b["hi"]) / 2 for b in reliability], [b["alarms"] for b in reliability], width=widths
    )
    bottom.set(xlabel="reported confidence", ylabel="alarms", yscale="log")
    curve = out_dir / FIGURE_FILES[2]
    fig.tight_layout()
    fig.savefig(curve, dpi=110)
    plt.close(fig)
    return [amplitude, delay, curve]
