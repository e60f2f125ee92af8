"""The diagnosis study: window features, sign augmentation, the random forest, and the study's pure functions.

studies/dvc.yaml runs them as stages; tests/test_pipeline.py runs those end to end.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from pydantic import ValidationError
from typer.testing import CliRunner

from aerofdi.channels import CLASSES, FAULT_TYPES, NORMAL, SENSORS, fault_column, prediction_column
from aerofdi.classifier.augment import augment_signs
from aerofdi.classifier.cnn import predict_cnn
from aerofdi.classifier.features import FEATURES, window_features
from aerofdi.classifier.forest import fit_rf
from aerofdi.classifier.params import BaselineParams, RFParams
from aerofdi.classifier.residuals import event_counts, residual_frames
from aerofdi.classifier.windows import residual_column
from aerofdi.cli import app
from aerofdi.data.normalise import CHANNELS, Scaler
from aerofdi.studies.diagnosis import cnn
from aerofdi.studies.diagnosis.evaluate import Method, detector_calls, evaluate
from aerofdi.studies.diagnosis.report import comparison_markdown, flat_metrics, row_report
from aerofdi.studies.diagnosis.windows import (
    cut_windows,
    load_windows,
    recording_context,
    reference_windows,
    save_windows,
)
from aerofdi.studies.params import DiagnosisStudy

IDX = {name: i for i, name in enumerate(CLASSES)}
L = 500


def features(X, spread=0.1, noise=0.1, k=3.0) -> dict[str, np.ndarray]:
    return dict(zip(FEATURES, window_features(np.asarray(X, float), spread, noise, k).T))


# --- features ------------------------------------------------------------------------------------


def test_a_constant_bias_window_has_its_level_as_mean_and_no_slope_or_shape():
    f = features(np.full((1, L), 0.5))
    assert f["mean"][0] == pytest.approx(0.5)
    for name in (
        "std",
        "slope",
        "kurtosis",
        "skewness",
        "peak_to_peak",
        "outliers",
        "end_minus_start",
        "dominant_hz",
        "dominant_share",
        "roughness",
    ):
        assert f[name][0] == pytest.approx(0.0, abs=1e-12), name
    assert f["share_beyond"][0] == 1.0  # beyond 3 x the 0.1 healthy spread
    assert features(np.full((1, L), 0.2))["share_beyond"][0] == 0.0


def test_a_ramp_has_its_slope_and_its_rise_between_quarters():
    ramp = 0.01 * np.arange(L)
    f = features(ramp[None])
    assert f["slope"][0] == pytest.approx(0.01)
    assert f["end_minus_start"][0] == pytest.approx(0.01 * 375)  # the quarters' centres are 375 samples apart
    assert f["min"][0] == 0 and f["max"][0] == pytest.approx(4.99)


def test_a_sine_has_its_frequency_as_the_dominant_one():
    t = np.arange(L) / 40.0
    f = features(np.stack([np.sin(2 * np.pi * 2.0 * t), 0.5 * np.sin(2 * np.pi * 6.4 * t) + 0.1]))
    assert f["dominant_hz"] == pytest.approx([2.0, 6.4])
    assert f["dominant_share"] == pytest.approx([1.0, 1.0])
    assert f["skewness"] == pytest.approx([0, 0], abs=1e-9)
    assert f["kurtosis"] == pytest.approx([-1.5, -1.5], abs=1e-3)  # a sine's excess kurtosis


def test_isolated_spikes_are_counted_and_a_step_is_not():
    rng = np.random.default_rng(0)
    noise = 0.002 * rng.standard_normal(L)
    spikes = noise.copy()
    spikes[[50, 120, 121, 300, 420]] += [1.0, -1.0, 0.0, 0.8, 1.2]  # 121 unchanged, 120 alone: 4 spikes
    step = noise.copy()
    step[250:] += 1.0
    f = features(np.stack([noise, spikes, step]), spread=0.01, noise=0.01)
    assert list(f["outliers"]) == [0, 4, 0]
    assert f["kurtosis"][1] > 10 > f["kurtosis"][2]
    assert f["share_beyond"][2] == pytest.approx(0.5, abs=0.01)


def test_features_refuse_a_zero_scale():
    with pytest.raises(ValueError, match="positive"):
        window_features(np.zeros((1, L)), 0.0, 1.0)


# --- augmentation and the random forest ----------------------------------------------------------


def test_sign_augmentation_mirrors_all_but_the_circuit_faults():
    X = np.arange(len(CLASSES) * 4, dtype=float).reshape(len(CLASSES), 1, 4) + 1
    y = np.arange(len(CLASSES))
    Xa, ya = augment_signs(X, y)
    mirrored = [IDX[c] for c in ("bias", "spike", "drift", "periodic", NORMAL)]
    assert np.array_equal(Xa[: len(X)], X) and np.array_equal(ya[: len(y)], y)
    assert sorted(ya[len(y) :]) == sorted(mirrored)
    assert np.array_equal(Xa[len(X) :], -X[sorted(mirrored)])
    assert (ya == IDX["short_circuit"]).sum() == 1 and (ya == IDX["open_circuit"]).sum() == 1


def synthetic_windows(n_per_class: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Windows of every class, each fault drawn as its definition says, on white noise of 0.05."""
    rng = np.random.default_rng(seed)
    t = np.arange(200) / 40.0
    X, y = [], []
    for c in CLASSES:
        for _ in range(n_per_class):
            sign = rng.choice([-1, 1])
            x = 0.05 * rng.standard_normal(len(t))
            if c == "short_circuit":
                x += -8
            elif c == "open_circuit":
                x += 6
            elif c == "bias":
                x += sign * rng.uniform(0.3, 0.6)
            elif c == "drift":
                x += sign * np.linspace(0, rng.uniform(0.5, 1.0), len(t))
            elif c == "spike":
                x[rng.random(len(t)) < 0.05] += sign * 0.8
            elif c == "periodic":
                x += 0.3 * np.sin(2 * np.pi * rng.uniform(1, 8) * t)
            elif c == "stuck":  # the frozen reading minus a prediction that moves slowly: no noise left
                x = rng.uniform(-0.2, 0.2) + 0.1 * np.sin(2 * np.pi * rng.uniform(0.05, 0.2) * t)
            X.append(x)
            y.append(IDX[c])
    return np.asarray(X)[:, None, :], np.asarray(y)


def test_random_forest_learns_the_synthetic_faults_and_is_seeded():
    X, y = synthetic_windows(20, seed=0)
    Xt, yt = synthetic_windows(10, seed=1)
    params = RFParams(n_estimators=30)
    model = fit_rf(X, y, params, outlier_k=3.0, seed=3)
    predicted = model.predict(Xt)
    assert predicted.dtype == np.int64 and (predicted == yt).mean() > 0.9
    assert np.array_equal(fit_rf(X, y, params, outlier_k=3.0, seed=3).predict(Xt), predicted)
    assert model[0].spread_ == pytest.approx(0.05, rel=0.2)  # measured on the normal windows only


# --- the study -----------------------------------------------------------------------------------

FAULTS = [t for t in CLASSES if t != NORMAL]
SMALL = ("N1", "N2")


def recording(name: str, sensor: str | None, fault: str | None, rng, n: int = 600) -> pd.DataFrame:
    """One recording: white-noise residuals of SMALL, one fault on `sensor` over samples 200-400."""
    frame = pd.DataFrame({"recording": name, "time": np.arange(n) / 40.0})
    for s in SENSORS:
        labels = np.full(n, NORMAL, dtype=object)
        if s == sensor:
            labels[200:400] = fault
        frame[fault_column(s)] = labels
    for s in SMALL:
        r = 0.05 * rng.standard_normal(n)
        if s == sensor:
            x, _ = synthetic_windows(1, seed=int(rng.integers(1 << 30)))
            r[200:400] = x[IDX[fault], 0]
        frame[residual_column(s)] = r
    return frame


def residual_split(seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    parts = [recording(f"{seed}-{s}-{f}", s, f, rng) for s in SMALL for f in FAULTS]
    parts += [recording(f"{seed}-healthy-{i}", None, None, rng) for i in range(2)]
    return pd.concat(parts, ignore_index=True)


@pytest.fixture(scope="module")
def frames() -> dict[str, pd.DataFrame]:
    return {split: residual_split(i) for i, split in enumerate(("train", "val", "test", "holdout"))}


@pytest.fixture
def small_params(params):
    residuals = params.residuals.model_copy(
        update={"window": 64, "stride": 16, "normal_stride": 32, "drift_probe": 4}
    )
    classifier = params.classifier.model_copy(update={"max_steps": 6, "val_every": 3, "batch_size": 32})
    studies = params.studies.model_copy(update={"rf": RFParams(n_estimators=10)})
    return params.model_copy(update={"residuals": residuals, "classifier": classifier, "studies": studies})


def test_windows_carry_the_context_of_their_recording(frames, small_params):
    context = recording_context(frames["train"], "N1")
    assert context["0-N1-bias"] == "own" and context["0-N2-bias"] == "spillover"
    assert context["0-healthy-0"] == "healthy"
    w = reference_windows(frames, "N1", small_params.residuals)["test"]
    assert set(w.table.loc[w.table["label"] != NORMAL, "context"]) == {"own"}
    assert set(w.table["context"]) == {"own", "spillover", "healthy"}


def test_other_residuals_are_cut_at_the_reference_windows_and_labels_must_agree(frames, small_params):
    like = reference_windows(frames, "N2", small_params.residuals)["val"]
    other = frames["val"].assign(**{residual_column("N2"): frames["val"][residual_column("N2")] * 2})
    cut = cut_windows(other, "N2", like)
    assert np.allclose(cut.X, 2 * like.X) and np.array_equal(cut.y, like.y)
    relabelled = other.assign(**{fault_column("N2"): NORMAL})
    with pytest.raises(ValueError, match="labels"):
        cut_windows(relabelled, "N2", like)


def test_saved_windows_load_back_as_they_were_and_the_same_windows_write_the_same_bytes(
    frames, small_params, tmp_path
):
    windows = reference_windows(frames, "N1", small_params.residuals)
    save_windows(windows, tmp_path / "a")
    save_windows(reference_windows(frames, "N1", small_params.residuals), tmp_path / "b")
    loaded = load_windows(tmp_path / "a")
    for split, w in windows.items():
        assert np.array_equal(loaded[split].X, w.X) and np.array_equal(loaded[split].y, w.y)
        pd.testing.assert_frame_equal(loaded[split].table, w.table)
    # a rerun that changes nothing leaves the rows scored on these windows up to date in DVC
    for file in sorted((tmp_path / "a").iterdir()):
        assert file.read_bytes() == (tmp_path / "b" / file.name).read_bytes(), file.name


def test_a_detector_is_right_on_a_fault_window_it_calls_any_fault():
    y = np.array([IDX["bias"], IDX["bias"], IDX[NORMAL], IDX[NORMAL]])
    called = np.array([IDX["spike"], IDX[NORMAL], IDX["drift"], IDX[NORMAL]])
    assert list(detector_calls(y, called)) == [IDX["bias"], IDX[NORMAL], IDX["drift"], IDX[NORMAL]]


def test_every_row_has_one_shape_in_the_report_and_its_markdown(frames, small_params):
    windows = {s: reference_windows(frames, s, small_params.residuals) for s in SMALL}
    forest = Method(
        lambda w: fit_rf(w["train"].X, w["train"].y, small_params.studies.rf, 3.0, 0),
        lambda model, w, _: model.predict(w.X).astype(np.int64),
    )
    classifier = small_params.classifier
    methods = {
        "pgnn_rf": forest,
        "pgnn_cnn": Method(lambda w: cnn.fit(w, classifier), lambda net, w, _: predict_cnn(net, w.X)[0]),
        "kf_bank": Method(forest.fit, forest.predict, detector=True),  # any detector: the rows' shape is one
    }
    outcomes = {row: {s: evaluate(m, windows[s]) for s in SMALL} for row, m in methods.items()}
    report = {row: row_report(by_sensor, SMALL) for row, by_sensor in outcomes.items()}

    def shape(tree):
        return {k: shape(v) for k, v in tree.items()} if isinstance(tree, dict) else None

    assert shape(report["pgnn_rf"]) == shape(report["pgnn_cnn"]) == shape(report["kf_bank"])
    row = report["pgnn_rf"]
    assert set(row["balanced_accuracy"]) == {"val", "test", "holdout"}
    assert set(row["balanced_accuracy"]["test"]) == {*SMALL, "mean"}
    assert set(row["recall"]["test"]["N1"]) == set(CLASSES)
    assert row["balanced_accuracy"]["test"]["mean"] > 0.5  # the random forest separates these faults
    assert report["kf_bank"]["balanced_accuracy"]["test"]["mean"] >= row["balanced_accuracy"]["test"]["mean"]
    assert row["false_alarm_rate_healthy"]["test"]["N1"] is not None
    assert set(row["fit_time_s"]) == set(SMALL)

    md = comparison_markdown(report, outcomes, SMALL, "Written at commit abc.")
    assert "Table 6" in md and "Table 7" in md and all(f"| {name} |" in md for name in report)
    flat = flat_metrics("pgnn_cnn", report["pgnn_cnn"])  # the classify stage's metric names
    assert flat["cnn_N1/test/balanced_accuracy"] == report["pgnn_cnn"]["balanced_accuracy"]["test"]["N1"]
    assert "cnn_N2/holdout/recall_normal" in flat and "cnn_N1/fit_time_s" in flat
    assert "kf_bank_N1/test/balanced_accuracy" in flat_metrics("kf_bank", report["kf_bank"])


def test_the_diagnosis_grid_names_its_rows_and_refuses_rows_without_windows():
    assert DiagnosisStudy().rows() == [
        "pgnn_cnn",
        "pgnn_svm",
        "pgnn_rf",
        "lstm_data_cnn",
        "physics_cnn",
        "physics_rf",
        "kf_bank",
    ]
    with pytest.raises(ValidationError, match=r"must list \['physics'\]"):
        DiagnosisStudy(sources=["pgnn"], cnn=["pgnn"], svm=[], rf=["physics"])
    with pytest.raises(ValidationError, match=r"must list \['pgnn'\]"):  # the reference: every row's windows
        DiagnosisStudy(sources=["physics"], cnn=["physics"], svm=[], rf=[])


def test_cli_refuses_an_unknown_study_before_running_dvc():
    result = CliRunner().invoke(app, ["study", "diagnosys"])
    assert result.exit_code == 2 and "diagnosys" in result.output


NOMINAL = {"N1": 9000, "N2": 12000, "P31": 1500, "P6": 300, "T25": 400, "PH": 300}
SCALER = Scaler(
    {c: float(NOMINAL.get(c, 1)) for c in CHANNELS}, {c: NOMINAL.get(c, 1) * 0.05 for c in CHANNELS}
)


def normalised_recording(name: str, rng, fault: tuple[str, str] | None = None, n: int = 4000) -> pd.DataFrame:
    """A processed recording (normalised noise readings); `fault` (sensor, type) labelled over samples 1600-2400."""
    frame = pd.DataFrame(
        {"recording": name, "time": np.arange(n) / 40.0}
        | {s: 0.01 * rng.standard_normal(n) for s in SENSORS}
        | {fault_column(s): NORMAL for s in SENSORS}
    )
    if fault:
        frame.loc[1600:2399, fault_column(fault[0])] = fault[1]
    return frame


def flat_predictions(frames: dict[str, pd.DataFrame], level: float) -> dict[str, pd.DataFrame]:
    return {
        k: f[["recording", "time"]].assign(**{prediction_column(s): level for s in SENSORS})
        for k, f in frames.items()
    }


def test_every_predictors_residuals_carry_the_same_injected_faults(params):
    rng = np.random.default_rng(0)
    frames = {split: normalised_recording(f"{split}-0", rng) for split in ("val", "test")}

    def residuals(level: float, baseline: BaselineParams):
        sections = (
            params.residuals.injection,
            baseline,
            params.residuals.window,
            params.faults,
            params.contract,
        )
        return residual_frames(frames, flat_predictions(frames, level), *sections, SCALER, prediction_column)

    off = BaselineParams(seconds=0)
    (a, events), (b, _) = residuals(0.0, off), residuals(0.1, off)
    (a_level, _), (b_level, _) = (
        residuals(0.0, params.residuals.baseline),
        residuals(0.1, params.residuals.baseline),
    )
    assert [e["split"].iloc[0] for e in events] == ["val", "test"] and len(events[0]) == 2
    for split in frames:
        labels = [fault_column(s) for s in SENSORS]
        pd.testing.assert_frame_equal(a[split][labels], b[split][labels])
        assert (a[split][labels] != NORMAL).to_numpy().any()
        diff = a[split][residual_column("N1")] - b[split][residual_column("N1")]
        assert np.allclose(diff, 0.1)
        # A prediction off by a constant within the baseline's limit leaves the same residual once the
        # recording's healthy level is removed.
        assert np.allclose(a_level[split][residual_column("N1")], b_level[split][residual_column("N1")])


def test_a_sparsely_labelled_rig_is_topped_up_with_injected_faults_in_copies_of_its_healthy_recordings(
    params,
):
    rng = np.random.default_rng(1)
    frames = {
        "train": [
            normalised_recording("t-bias", rng, ("N1", "bias")),
            *(normalised_recording(f"t-h{i}", rng) for i in range(2)),
        ],
        "val": [normalised_recording(f"v-sc{i}", rng, ("PH", "short_circuit")) for i in range(2)]
        + [normalised_recording("v-h0", rng)],
        "test": [normalised_recording("x-drift", rng, ("P6", "drift"))],
    }
    frames = {split: pd.concat(parts, ignore_index=True) for split, parts in frames.items()}
    sections = (params.residuals.baseline, params.residuals.window, params.faults, params.contract)

    def topped(frames, top_up):
        injection = params.residuals.injection.model_copy(update={"top_up": top_up})
        return residual_frames(
            frames, flat_predictions(frames, 0.0), injection, *sections, SCALER, prediction_column
        )

    out, events = topped(frames, 2)
    pairs = [(s, k) for s in SENSORS for k in FAULT_TYPES]
    for split, recorded in (("train", {("N1", "bias"): 1}), ("val", {("PH", "short_circuit"): 2})):
        counts = event_counts(out[split])
        assert all(
            counts[s][k] == 2 for s, k in pairs
        )  # each (sensor, type): its recorded events, then injected
        injected = pd.concat(events).query("split == @split").groupby(["sensor", "kind"]).size()
        assert injected.sum() == 2 * len(pairs) - sum(recorded.values())
        assert all(injected.get(pair, 0) == 2 - recorded.get(pair, 0) for pair in pairs)
        copies = set(out[split]["recording"]) - set(frames[split]["recording"])
        assert {c.split("~")[0] for c in copies} == {
            r for r in frames[split]["recording"].unique() if "-h" in r
        }
    untouched, _ = topped(frames, 0)  # the recorded recordings stay as they were, test and holdout whole
    for split in frames:
        mine = out[split][out[split]["recording"].isin(frames[split]["recording"])]
        pd.testing.assert_frame_equal(mine, untouched[split])
    assert len(out["test"]) == len(frames["test"])
    sparse = {"val": frames["val"].query("recording != 'v-h0'").reset_index(drop=True)}
    with pytest.warns(UserWarning, match="val: .* fault events short .*no healthy recording to copy"):
        kept, injected = topped(sparse, 2)  # nothing to copy: said, and the split goes on as recorded
    pd.testing.assert_frame_equal(kept["val"], topped(sparse, 0)[0]["val"])
    assert not any(len(e) for e in injected)
