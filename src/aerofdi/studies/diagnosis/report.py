"""Stage `diagnosis_report`: the diagnosis comparison (JSON, Markdown, MLflow) from its (row, sensor) outcomes.

Every row has the same shape: {metric: {split: {sensor: value, "mean": value}}} for the split metrics,
`recall` as {split: {sensor: {class: value}}}, and {sensor: seconds} for the times. A value that
cannot be computed (a class absent from a split) is null; means run over the sensors that have one.
A split without windows (a rig folder without holdout/) is absent from every row, and says so in the tables.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence

import mlflow
import numpy as np

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.channels import CLASSES
from aerofdi.classifier.metrics import balanced_accuracy, main_confusions, per_class, total_accuracy
from aerofdi.config import load_params
from aerofdi.studies import layout
from aerofdi.studies.diagnosis.evaluate import NORMAL_INDEX, SCORED
from aerofdi.studies.params import DETECTOR
from aerofdi.studies.provenance import provenance
from aerofdi.studies.tracking import child_run, resumed_study_run
from aerofdi.tracking import log_sections

STUDY = "diagnosis"
REPORT = paths.REPORTS / "diagnosis_comparison"  # .json and .md

SPLIT_METRICS = (
    "balanced_accuracy",
    "total_accuracy",
    "false_alarm_rate",
    "false_alarm_rate_healthy",
    "false_alarm_rate_spillover",
)
TABLE6 = ("precision", "recall", "f1", "accuracy", "specificity")
HEADLINE_SPLITS = ("test", "holdout")
NO_WINDOWS = "No windows: the split is empty (a rig folder without holdout/ has no holdout split)."


def _value(x: float) -> float | None:
    return None if x is None or np.isnan(x) else float(x)


def _rate(num: int, den: int) -> float | None:
    return num / den if den else None


def split_metrics(scored: Mapping) -> dict[str, float | None]:
    """The split metrics of one (row, sensor, split) from its confusion matrix and false-alarm counts."""
    cm = np.asarray(scored["confusion"])
    normal = cm[NORMAL_INDEX]
    normal_windows, alarms = scored["normal_windows"], scored["false_alarms"]
    return {
        "balanced_accuracy": _value(balanced_accuracy(cm)),
        "total_accuracy": _value(total_accuracy(cm)),
        "false_alarm_rate": _rate(int(normal.sum() - normal[NORMAL_INDEX]), int(normal.sum())),
        "false_alarm_rate_healthy": _rate(alarms["healthy"], normal_windows["healthy"]),
        "false_alarm_rate_spillover": _rate(alarms["spillover"], normal_windows["spillover"]),
    }


def _mean(values) -> float | None:
    finite = [v for v in values if v is not None]
    return float(np.mean(finite)) if finite else None


def scored_splits(outcomes: Mapping[str, Mapping]) -> list[str]:
    """The splits that some sensor's outcome scored: those with windows."""
    return [split for split in SCORED if any(split in o["splits"] for o in outcomes.values())]


def row_report(outcomes: Mapping[str, Mapping], sensors: Sequence[str]) -> dict:
    """One row of diagnosis_comparison.json from its per-sensor outcomes."""
    out: dict = {m: {} for m in SPLIT_METRICS}
    out["recall"] = {}
    for split in scored_splits(outcomes):
        scored = {s: outcomes[s]["splits"].get(split) for s in sensors}
        per_sensor = {s: split_metrics(scored[s]) if scored[s] else {} for s in sensors}
        for m in SPLIT_METRICS:
            out[m][split] = {s: per_sensor[s].get(m) for s in sensors}
            out[m][split]["mean"] = _mean(out[m][split].values())
        out["recall"][split] = {
            s: {c: _value(r) for c, r in per_class(scored[s]["confusion"])["recall"].items()}
            if scored[s]
            else None
            for s in sensors
        }
    ordered = {m: out[m] for m in ("balanced_accuracy", "total_accuracy", "recall", *SPLIT_METRICS[2:])}
    return ordered | {t: {s: outcomes[s][t] for s in sensors} for t in ("fit_time_s", "predict_time_s")}


def flat_metrics(name: str, row: Mapping) -> dict[str, float]:
    """A row's figures under the pipeline's metric names, for the row's own MLflow run: the pgnn_cnn row's
    `cnn_N1/test/balanced_accuracy` is the quantity the classify@N1 stage logs under that name."""
    method = DETECTOR if name == DETECTOR else name.rsplit("_", 1)[1]
    flat = {}
    for m in SPLIT_METRICS:
        for split, values in row[m].items():
            flat |= {f"{method}_{s}/{split}/{m}": v for s, v in values.items() if s != "mean"}
    for split, sensors in row["recall"].items():
        for s, classes in sensors.items():
            flat |= {f"{method}_{s}/{split}/recall_{c}": v for c, v in (classes or {}).items()}
    for t in ("fit_time_s", "predict_time_s"):
        flat |= {f"{method}_{s}/{t}": v for s, v in row[t].items()}
    return {k: v for k, v in flat.items() if v is not None}


def _cell(v: float | None, digits: int = 3) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def _table(head: Sequence[str], lines: Sequence[Sequence[str]]) -> list[str]:
    return [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(r) + " |" for r in lines),
    ]


def per_class_tables(outcomes: Mapping[str, Mapping], sensors: Sequence[str]) -> list[str]:
    """The analogue of Table 6: one row's per-class figures per sensor, on test and holdout."""
    lines = []
    for split in HEADLINE_SPLITS:
        if split not in scored_splits(outcomes):
            lines += [f"### {split}", "", NO_WINDOWS, ""]
            continue
        body = []
        for s in (s for s in sensors if split in outcomes[s]["splits"]):
            table = per_class(outcomes[s]["splits"][split]["confusion"])
            for c in CLASSES:
                r = table.loc[c]
                body.append([s, c, *(_cell(_value(r[m])) for m in TABLE6), str(int(r["support"]))])
        lines += [f"### {split}", "", *_table(["sensor", "class", *TABLE6, "windows"], body), ""]
    return lines


def totals_tables(report: Mapping[str, Mapping], sensors: Sequence[str]) -> list[str]:
    """The analogue of Table 7: balanced and total accuracy of every row per sensor and their mean."""
    lines = []
    for m in ("balanced_accuracy", "total_accuracy"):
        for split in HEADLINE_SPLITS:
            if not any(split in row[m] for row in report.values()):
                lines += [f"### {m.replace('_', ' ')}, {split}", "", NO_WINDOWS, ""]
                continue
            body = [
                [name, *(_cell(row[m][split][s]) for s in [*sensors, "mean"])] for name, row in report.items()
            ]
            lines += [f"### {m.replace('_', ' ')}, {split}", "", *_table(["row", *sensors, "mean"], body), ""]
    return lines


def alarm_table(report: Mapping[str, Mapping]) -> list[str]:
    """False-alarm rates (mean over sensors) per row and split, healthy vs spill-over recordings, and times."""
    body = []
    for name, row in report.items():
        cells = [
            _cell(row[m].get(split, {}).get("mean")) for split in HEADLINE_SPLITS for m in SPLIT_METRICS[2:]
        ]
        body.append(
            [
                name,
                *cells,
                _cell(sum(row["fit_time_s"].values()), 1),
                _cell(sum(row["predict_time_s"].values()), 2),
            ]
        )
    head = [
        "row",
        *(
            f"{split} {m.removeprefix('false_alarm_rate').strip('_') or 'all'}"
            for split in HEADLINE_SPLITS
            for m in SPLIT_METRICS[2:]
        ),
        "fit s",
        "predict s",
    ]
    return _table(head, body)


def confusion_lines(outcomes: Mapping[str, Mapping[str, Mapping]], sensors: Sequence[str]) -> list[str]:
    """The three largest confusions of every row and sensor on test and holdout."""

    def cells(scored: Mapping | None) -> str:
        if scored is None:
            return "no windows"
        return (
            ", ".join(f"{t}→{p} ({n})" for t, p, n in main_confusions(np.asarray(scored["confusion"])))
            or "none"
        )

    body = [
        [name, s, *(cells(rows[s]["splits"].get(split)) for split in HEADLINE_SPLITS)]
        for name, rows in outcomes.items()
        for s in sensors
    ]
    return _table(["row", "sensor", *HEADLINE_SPLITS], body)


def comparison_markdown(report: Mapping, outcomes: Mapping, sensors: Sequence[str], written: str) -> str:
    """diagnosis_comparison.md: where it was written (`written`), Table 6 of pgnn_cnn, Table 7 of every row,
    false alarms, main confusions."""
    about = (
        "Every row is scored on the same windows (the pipeline's windows of the PGNN residuals, cut at the "
        "same places from each residual). False alarms: normal windows called faulty; `healthy` counts those "
        "in recordings without any fault, `spillover` those in recordings with a fault on another sensor "
        "(the closed loop carries it). Fit and predict seconds are summed over the sensors; predict covers "
        "the val, test and holdout windows."
    )
    lines = [
        "# Diagnosis comparison (`dvc repro studies/dvc.yaml:diagnosis_report`)",
        "",
        written,
        "",
        about,
        "",
    ]
    if "pgnn_cnn" in outcomes:
        lines += [
            "## Per-class figures of pgnn_cnn (the analogue of Table 6)",
            "",
            *per_class_tables(outcomes["pgnn_cnn"], sensors),
        ]
    lines += [
        "## Totals of every row (the analogue of Table 7)",
        "",
        *totals_tables(report, sensors),
        "## False-alarm rates (mean over sensors) and cost",
        "",
        *alarm_table(report),
        "",
        "## Main confusions (true→predicted, windows)",
        "",
        *confusion_lines(outcomes, sensors),
        "",
    ]
    return "\n".join(lines)


def summary_table(report: Mapping[str, Mapping]) -> str:
    """The stage's closing table: mean balanced accuracy, normal recall and fit time of every row."""

    def normal_recall(row, split) -> float | None:
        return _mean(r["normal"] for r in row["recall"].get(split, {}).values() if r)

    def ba(row, split) -> float | None:
        return row["balanced_accuracy"].get(split, {}).get("mean")

    head = f"{'row':<16}{'test BA':>9}{'holdout BA':>12}{'holdout normal':>16}{'fit s':>8}"
    lines = [head] + [
        f"{name:<16}{_cell(ba(row, 'test')):>9}"
        f"{_cell(ba(row, 'holdout')):>12}{_cell(normal_recall(row, 'holdout')):>16}"
        f"{sum(row['fit_time_s'].values()):>8.0f}"
        for name, row in report.items()
    ]
    return "\n".join(lines)


def main() -> None:
    params = load_params(paths.PARAMS)
    grid = params.studies.diagnosis
    outcomes = {
        row: {s: json.loads(layout.outcome_file(row, s).read_text()) for s in grid.sensors}
        for row in grid.rows()
    }
    report = {row: row_report(by_sensor, grid.sensors) for row, by_sensor in outcomes.items()}
    atomic_write_text(REPORT.with_suffix(".json"), json.dumps(report, indent=1) + "\n")
    written = provenance(paths.RESIDUALS)
    atomic_write_text(REPORT.with_suffix(".md"), comparison_markdown(report, outcomes, grid.sensors, written))
    experiment = params.tracking.experiment
    with resumed_study_run(STUDY, experiment):
        log_sections({"classifier": params.classifier, "residuals": params.residuals})
        for suffix in (".json", ".md"):
            mlflow.log_artifact(str(REPORT.with_suffix(suffix)))
        mlflow.log_artifacts(str(layout.DIAGNOSIS_FIGURES), artifact_path="figures")
    for row, scores in report.items():
        with child_run(STUDY, experiment, row, {"aerofdi.row": row}):
            mlflow.log_metrics(flat_metrics(row, scores))
    print(summary_table(report))


if __name__ == "__main__":
    main()
