"""`aerofdi study diagnosis`: every diagnoser on the same windows of the same splits (Tables 6 and 7).

A row is a residual source (the predictor the readings are compared with) and a method (what calls
each window). Windows are chosen once per sensor on the reference source's residuals (the pipeline's
PGNN residuals, by its labelling rule) and cut at the same places from every source, so two rows
differ only in residual and method. Per (row, sensor) the outcome (confusion matrices, false-alarm
counts, times) is kept as JSON under `studies/diagnosis/`, keyed by a hash of the params it depends on
and the md5 of its data, so an interrupted study resumes and a changed input recomputes.

Extension point: a new row is a `Row` in ROWS, its source in the `sources` mapping and its method in
METHODS. A method's fit and predict see a sensor's windows (with each window's recording and start in
`Windows.table`) and the source's frames. The Kalman filter bank (`kf_bank`) is scored as a detector
(`Row(..., detector=True)`): a fault window called any fault counts as right (`detector_calls`).
"""

from __future__ import annotations

import hashlib
import json
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.channels import CLASSES, NORMAL, SENSORS, fault_column
from aerofdi.classifier.augment import augment_signs, sign_symmetric
from aerofdi.classifier.metrics import confusion_matrix
from aerofdi.classifier.windows import Windows, healthy_spread, residual_column, sensor_windows
from aerofdi.config import Params

STUDY = "diagnosis"
FORMAT = "aerofdi-diagnosis-study-1"  # of the cached outcomes: a change of their meaning recomputes
SCORED = ("val", "test", "holdout")
REFERENCE = "pgnn"  # the source whose windows every row is scored on
CONTEXTS = (
    "healthy",
    "spillover",
)  # a normal window's recording: no fault at all / a fault on another sensor
NORMAL_INDEX = CLASSES.index(NORMAL)
ANY_FAULT = next(i for i, c in enumerate(CLASSES) if c != NORMAL)  # a detector's call: some fault


@dataclass(frozen=True)
class Row:
    """One diagnoser of the comparison: residual source, method, and whether it only detects."""

    source: str
    method: str
    detector: bool = False


ROWS: dict[str, Row] = {
    "pgnn_cnn": Row("pgnn", "cnn"),
    "pgnn_svm": Row("pgnn", "svm"),
    "pgnn_rf": Row("pgnn", "rf"),
    "lstm_data_cnn": Row("lstm_data", "cnn"),
    "physics_cnn": Row("physics", "cnn"),
    "physics_rf": Row("physics", "rf"),
    "kf_bank": Row("kalman", "kf_bank", detector=True),
}


@dataclass(frozen=True)
class SensorData:
    """What a method sees of one sensor: its windows per split and the source's residual frames."""

    sensor: str
    windows: Mapping[str, Windows]
    frames: Mapping[str, pd.DataFrame]


@dataclass(frozen=True)
class Method:
    """fit(data, params) -> model; predict(model, data, split) -> class index per window of the split."""

    fit: Callable[[SensorData, Params], object]
    predict: Callable[[object, SensorData, str], np.ndarray]


@dataclass(frozen=True)
class Source:
    """Residual frames by split, loaded on first use, and a digest of what they are made from."""

    load: Callable[[], dict[str, pd.DataFrame]]
    key: str


def _fit_cnn(data: SensorData, params: Params):
    from aerofdi.classifier.cnn import train_cnn

    train, val = data.windows["train"], data.windows["val"]
    with tempfile.TemporaryDirectory(prefix="aerofdi-study-cnn-") as work:
        net, _ = train_cnn(train.X, train.y, val.X, val.y, params.classifier, work)
    return net


def _predict_cnn(net, data: SensorData, split: str) -> np.ndarray:
    from aerofdi.classifier.cnn import predict_cnn

    return predict_cnn(net, data.windows[split].X)[0]


def _fit_svm(data: SensorData, params: Params):
    from aerofdi.classifier.svm import fit_svm

    train = data.windows["train"]
    return fit_svm(train.X, train.y, params.studies.svm, params.classifier.seed)


def _fit_rf(data: SensorData, params: Params):
    from aerofdi.classifier.features import fit_rf

    train = data.windows["train"]
    return fit_rf(train.X, train.y, params.studies.rf, params.classifier.outlier_k, params.classifier.seed)


def _predict_sklearn(model, data: SensorData, split: str) -> np.ndarray:
    return model.predict(data.windows[split].X).astype(np.int64)


def _fit_kf_bank(data: SensorData, params: Params):
    """The bank on the pipeline's linear model; thresholds from pre-fault training windows half a window apart."""
    from aerofdi.classifier.kalman import fit_bank
    from aerofdi.data.normalise import Scaler
    from aerofdi.physics.model_file import load_linear_model

    window = data.windows["train"].X.shape[-1]
    return fit_bank(
        data.frames["train"],
        load_linear_model(paths.LINEAR_MODEL),
        Scaler.from_json(paths.SCALER),
        window,
        max(1, window // 2),
        params.studies.kalman,
    )


def _predict_kf_bank(fitted, data: SensorData, split: str) -> np.ndarray:
    """A flagged window (left-out innovation past its threshold, sensor isolated) is called a fault."""
    from aerofdi.classifier.kalman import bank_statistics, score_windows

    frame, windows = data.frames[split], data.windows[split]
    flagged, _, _ = score_windows(
        fitted, bank_statistics(fitted.bank, frame), frame, windows.table, data.sensor, windows.X.shape[-1]
    )
    return np.where(flagged, ANY_FAULT, NORMAL_INDEX)


METHODS: dict[str, Method] = {
    "cnn": Method(_fit_cnn, _predict_cnn),
    "svm": Method(_fit_svm, _predict_sklearn),
    "rf": Method(_fit_rf, _predict_sklearn),
    "kf_bank": Method(_fit_kf_bank, _predict_kf_bank),
}


def recording_context(frame: pd.DataFrame, sensor: str) -> pd.Series:
    """Per recording: `healthy` (no sensor faulty), `spillover` (another sensor faulty) or `own`."""
    columns = [fault_column(s) for s in SENSORS if fault_column(s) in frame]
    faulty = frame[columns].ne(NORMAL).groupby(frame["recording"], sort=False).any()
    others = faulty.drop(columns=fault_column(sensor)).any(axis=1)
    context = np.where(~faulty.any(axis=1), "healthy", np.where(others, "spillover", "own"))
    return pd.Series(context, index=faulty.index)


def reference_windows(frames: Mapping[str, pd.DataFrame], sensor: str, params: Params) -> dict[str, Windows]:
    """The pipeline's windows of one sensor per split, each tagged with its recording's context."""
    spread = healthy_spread(frames["train"], sensor, params.residuals)
    out = {}
    for split, frame in frames.items():
        w = sensor_windows(frame, sensor, params.residuals, spread)
        table = w.table.assign(context=w.table["recording"].map(recording_context(frame, sensor)).to_numpy())
        out[split] = replace(w, table=table)
    return out


def cut_windows(frame: pd.DataFrame, sensor: str, like: Windows) -> Windows:
    """`like`'s windows (same recordings, starts and labels) cut from another, row-aligned residual frame."""
    length = like.X.shape[-1]
    first = {rec: rows[0] for rec, rows in frame.groupby("recording", sort=False).indices.items()}
    at = like.table["recording"].map(first).to_numpy(np.int64) + like.table["start"].to_numpy(np.int64)
    labels = frame[fault_column(sensor)].to_numpy()[at] if len(at) else np.empty(0, object)
    if not np.array_equal(labels.astype(str), like.table["label"].to_numpy(str)):
        raise ValueError(
            f"{sensor}: the residual frames disagree on the fault labels: not the same recordings"
        )
    X = frame[residual_column(sensor)].to_numpy(np.float32)[at[:, None] + np.arange(length)]
    if not np.isfinite(X).all():
        raise ValueError(f"{sensor}: a non-finite residual inside a scored window")
    return replace(like, X=X[:, None, :])


def detector_calls(y: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """A detector's calls as classes: a fault window called any fault counts as its own class."""
    y, predicted = np.asarray(y), np.asarray(predicted)
    return np.where((y != NORMAL_INDEX) & (predicted != NORMAL_INDEX), y, predicted)


def score_split(windows: Windows, predicted: np.ndarray) -> dict:
    """The confusion matrix, and the normal windows and false alarms per recording context."""
    normal = windows.y == NORMAL_INDEX
    context = windows.table["context"].to_numpy(str)
    alarms = normal & (np.asarray(predicted) != NORMAL_INDEX)
    return {
        "confusion": confusion_matrix(windows.y, predicted, len(CLASSES)).tolist(),
        "normal_windows": {c: int((normal & (context == c)).sum()) for c in CONTEXTS},
        "false_alarms": {c: int((alarms & (context == c)).sum()) for c in CONTEXTS},
    }


def evaluate(row: Row, data: SensorData, params: Params) -> dict:
    """Fit the row's method on one sensor's training windows (mirrored if asked), score every split."""
    method = METHODS[row.method]
    if params.classifier.augment_signs and not row.detector:
        train = data.windows["train"]
        X, y = augment_signs(train.X, train.y)
        table = pd.concat([train.table, train.table[sign_symmetric(train.y)]], ignore_index=True)
        data = replace(data, windows={**data.windows, "train": replace(train, X=X, y=y, table=table)})
    started = time.perf_counter()
    model = method.fit(data, params)
    fit_time = time.perf_counter() - started
    splits, predict_time = {}, 0.0
    for split in SCORED:
        started = time.perf_counter()
        predicted = method.predict(model, data, split)
        predict_time += time.perf_counter() - started
        if row.detector:
            predicted = detector_calls(data.windows[split].y, predicted)
        splits[split] = score_split(data.windows[split], predicted) | {"windows": len(predicted)}
    return {"fit_time_s": fit_time, "predict_time_s": predict_time, "splits": splits}


def digest(*parts) -> str:
    """md5 of JSON-able parts: the study's cache keys."""
    return hashlib.md5(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


def outcome_key(row: Row, params: Params, sources: Mapping[str, Source]) -> str:
    """What a (row, sensor) outcome depends on: the row, the method's params, the windows and the data."""
    return digest(
        FORMAT,
        asdict(row),
        params.classifier.model_dump(mode="json"),
        params.studies.model_dump(mode="json"),
        params.residuals.model_dump(mode="json"),
        sources[REFERENCE].key,
        sources[row.source].key,
    )


Task = tuple[str, str, Path, str]  # row, sensor, cache file, key


def plan_outcomes(
    params: Params,
    sources: Mapping[str, Source],
    rows: Sequence[str],
    sensors: Sequence[str],
    cache_dir: Path,
    fresh: bool = False,
) -> tuple[dict[str, dict[str, dict]], dict[str, list[Task]]]:
    """The cached outcomes whose key still matches, and what is left to compute, by source."""
    unknown = sorted(set(rows) - set(ROWS)) + sorted(
        {ROWS[r].source for r in rows if r in ROWS} - set(sources)
    )
    if unknown:
        raise ValueError(f"unknown rows or sources {unknown}: rows are {', '.join(ROWS)}")
    outcomes: dict[str, dict[str, dict]] = {r: {} for r in rows}
    todo: dict[str, list[Task]] = {}
    for name in rows:
        key = outcome_key(ROWS[name], params, sources)
        for sensor in sensors:
            path = cache_dir / name / f"{sensor}.json"
            cached = json.loads(path.read_text()) if path.exists() and not fresh else {}
            if cached.get("key") == key:
                outcomes[name][sensor] = cached
            else:
                todo.setdefault(ROWS[name].source, []).append((name, sensor, path, key))
    return outcomes, todo


def plot_windows(windows: Windows, source: str, sensor: str, figures_dir: Path) -> None:
    """PCA and t-SNE maps of one source's test windows of one sensor."""
    from aerofdi.classifier.plots import plot_pca, plot_tsne

    title = f"{sensor}, {source} residual windows (test)"
    plot_pca(windows.X, windows.y, figures_dir / f"{source}_{sensor}_pca.png", f"PCA: {title}")
    plot_tsne(
        windows.X, windows.y, figures_dir / f"{source}_{sensor}_tsne.png", f"t-SNE: {title}", max_points=1500
    )


def run_outcomes(
    params: Params,
    sources: Mapping[str, Source],
    rows: Sequence[str],
    sensors: Sequence[str],
    cache_dir: Path,
    fresh: bool = False,
    figures_dir: Path | None = None,
    progress: Callable[[str], None] = print,
) -> dict[str, dict[str, dict]]:
    """{row: {sensor: outcome}}: reused from the cache where the key matches, else computed and cached.

    Sources are loaded one at a time, only where something is missing, and released after their rows.
    Figures of each source's windows go to `figures_dir` where missing or where its rows recompute.
    """
    outcomes, todo = plan_outcomes(params, sources, rows, sensors, cache_dir, fresh)
    recomputed = {(ROWS[name].source, sensor) for tasks in todo.values() for name, sensor, _, _ in tasks}
    unplotted = (
        set()
        if figures_dir is None
        else {  # maps of changed residuals are drawn again
            (ROWS[r].source, s)
            for r in rows
            for s in sensors
            if not ROWS[r].detector  # the filter bank reads the pgnn frames: the same windows as pgnn's maps
            and (
                fresh
                or (ROWS[r].source, s) in recomputed
                or not (figures_dir / f"{ROWS[r].source}_{s}_tsne.png").exists()
            )
        }
    )
    needed = set(todo) | {source for source, _ in unplotted}
    if not needed:
        return outcomes
    progress(f"{STUDY}: windows of the {REFERENCE} residuals")
    reference_frames = sources[REFERENCE].load()
    reference = {s: reference_windows(reference_frames, s, params) for s in sensors}
    for source in [s for s in sources if s in needed]:
        progress(f"{STUDY}: {source} residuals")
        frames = reference_frames if source == REFERENCE else sources[source].load()
        data = {
            s: SensorData(
                s, {split: cut_windows(frames[split], s, w) for split, w in reference[s].items()}, frames
            )
            for s in sensors
        }
        for s in sensors:
            if (source, s) in unplotted:
                plot_windows(data[s].windows["test"], source, s, figures_dir)
        for name, sensor, path, key in todo.get(source, []):
            progress(f"{STUDY}: {name} {sensor}")
            outcome = {"key": key, "row": name, "sensor": sensor} | evaluate(ROWS[name], data[sensor], params)
            atomic_write_text(path, json.dumps(outcome, indent=1) + "\n")
            outcomes[name][sensor] = outcome
        del data, frames
    return outcomes


def run_diagnosis_study(
    params: Params,
    sources: Mapping[str, Source],
    out_dir: Path = paths.REPORTS,
    rows: Sequence[str] = tuple(ROWS),
    sensors: Sequence[str] = SENSORS,
    fresh: bool = False,
    track: bool = True,
    params_file: Path = paths.PARAMS,
    progress: Callable[[str], None] = print,
) -> dict:
    """Compute what the cache lacks; write diagnosis_comparison.{json,md}, the figures; log to MLflow."""
    from aerofdi.atomic import file_md5
    from aerofdi.studies.diagnosis_report import comparison_markdown, log_study, row_report
    from aerofdi.tracking import git_state

    out_dir = Path(out_dir)
    figures = out_dir / "figures" / f"{STUDY}_study"
    outcomes = run_outcomes(
        params, sources, rows, sensors, out_dir / "studies" / STUDY, fresh, figures, progress
    )
    report = {name: row_report(outcomes[name], sensors) for name in rows}
    state = git_state()
    params_md5 = file_md5(params_file) if Path(params_file).exists() else "none"
    provenance = (
        f"Run by `aerofdi study diagnosis` at commit {state['git.commit'][:10]}"
        f"{' (dirty)' if state['git.dirty'] == 'true' else ''}, {params_file} md5 {params_md5}; "
        f"reference windows: source {REFERENCE}, data md5 {sources[REFERENCE].key[:10]}."
    )
    atomic_write_text(out_dir / f"{STUDY}_comparison.json", json.dumps(report, indent=1) + "\n")
    atomic_write_text(
        out_dir / f"{STUDY}_comparison.md", comparison_markdown(report, outcomes, sensors, provenance)
    )
    if track:
        log_study(report, params, out_dir, figures, {"aerofdi.params_md5": params_md5})
    return report
