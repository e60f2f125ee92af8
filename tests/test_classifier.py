"""Residual windows, injected labels, the per-sensor classifiers, Eq. 18 and fault reconstruction."""

from __future__ import annotations

import copy
import json
import pickle
import tempfile

import numpy as np
import pandas as pd
import pytest
import torch
from scipy.special import softmax

from aerofdi.channels import CLASSES, NORMAL, SENSORS, fault_column, true_column
from aerofdi.classifier.cnn import (
    CNNBank,
    LeNet1d,
    ModelFileError,
    load_cnn,
    predict_cnn,
    predict_series,
    save_cnn,
)
from aerofdi.classifier.features import FEATURES
from aerofdi.classifier.injection import inject_faults
from aerofdi.classifier.metrics import (
    balanced_accuracy,
    confusion_matrix,
    expected_calibration_error,
    macro_averages,
    main_confusions,
    metrics_dict,
    per_class,
    reliability,
    row_normalised,
    total_accuracy,
)
from aerofdi.classifier.params import ClassifierParams, CNNParams, ResidualParams, SVMParams
from aerofdi.classifier.plots import plot_confusion, plot_pca, plot_tsne
from aerofdi.classifier.reconstruction import (
    reconstruction_rmse,
    vote_shares,
)
from aerofdi.classifier.svm import fit_svm
from aerofdi.classifier.training import (
    class_weights,
    fit_temperature,
    head_features,
    train_cnn,
    weighted_cross_entropy,
)
from aerofdi.classifier.windows import (
    Baseline,
    class_counts,
    diagnosis_starts,
    drift_deviation,
    finite_windows,
    healthy_spread,
    remove_baseline,
    residual_column,
    sensor_windows,
)
from conftest import ROOT
from test_predictor import md5s

IDX = {name: i for i, name in enumerate(CLASSES)}


def residual_frame(
    labels: dict[str, list[tuple[int, int, str]]], n: int = 100, recording: str = "rig-0001"
) -> pd.DataFrame:
    """One recording: residual_N1 = sample index (so a window's first value is its start), labels by run."""
    frame = pd.DataFrame(
        {
            "recording": recording,
            "time": np.arange(n) / 40.0,
            residual_column("N1"): np.arange(n, dtype=float),
        }
    )
    for sensor in SENSORS:
        column = np.full(n, NORMAL, dtype=object)
        for a, b, kind in labels.get(sensor, []):
            column[a:b] = kind
        frame[fault_column(sensor)] = column
    return frame


# --- healthy level ----------------------------------------------------------------------------------


def levelled_recordings() -> pd.DataFrame:
    """Two recordings whose healthy residual sits off zero (0.1 on A, 0.5 on B); a step of 1 at 300 on A."""
    rng = np.random.default_rng(0)
    parts = []
    for name, offset in (("A", 0.1), ("B", 0.5)):
        frame = pd.DataFrame({"recording": name, "time": np.arange(400) / 40.0})
        for s in SENSORS:
            frame[residual_column(s)] = offset + 0.01 * rng.standard_normal(400)
        parts.append(frame)
    parts[0].loc[300:, residual_column("N1")] += 1.0
    return pd.concat(parts, ignore_index=True)


def level_only(samples: int):
    return lambda: Baseline(samples, 0.2)


def test_each_recordings_healthy_level_is_learnt_over_its_start_bounded_and_a_later_fault_kept():
    frame = levelled_recordings()
    out = remove_baseline(frame, level_only(100))
    a, b = (out[out["recording"] == r][residual_column("N1")].to_numpy() for r in "AB")
    assert abs(a[100:300].mean()) < 0.005  # A's own level is gone
    assert abs(a[300:].mean() - 1.0) < 0.005  # the step after the baseline stays whole
    assert abs(b[100:].mean() - 0.3) < 0.005  # B's 0.5 is removed only to the limit
    # Causal: the first 50 samples come out the same whether the recording goes on or not.
    short = remove_baseline(frame[frame["recording"] == "A"].iloc[:50], level_only(100))
    np.testing.assert_array_equal(short[residual_column("N1")], a[:50])
    assert remove_baseline(frame, level_only(0)) is frame


def aged_recording(rows: int = 4000, gain: float = 0.05, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Predictions that step between operating points every 5 s, and residuals that follow them by `gain`
    (an aged engine's slope on its operating point), on a level of 0.1 and noise of 0.01."""
    rng = np.random.default_rng(seed)
    predicted = np.repeat(rng.uniform(-1, 1, (rows // 200, len(SENSORS))), 200, axis=0)
    residual = 0.1 + gain * predicted + 0.01 * rng.standard_normal(predicted.shape)
    return residual, predicted


GAINED = {"gain_lag": 500, "gain_prior": 400.0}


def test_the_recordings_gain_on_its_operating_point_is_learnt_as_it_runs_and_a_later_bias_kept():
    residual, predicted = aged_recording()
    level = Baseline(600, 0.2).remove(residual)
    out = Baseline(600, 0.2, **GAINED).remove(residual, predicted)
    np.testing.assert_array_equal(out[:1100], level[:1100])  # nothing learnt within a lag of the level's end
    # The slope goes as the recording teaches it: by 3000 rows most of it, the ridge holding back the rest.
    assert (out[3000:].std(0) < 0.6 * level[3000:].std(0)).all()
    assert (out[3000:].std(0) < out[1100:2000].std(0)).all()
    biased = residual.copy()
    biased[3000:3400] += 0.1  # a bias, within the limit: it teaches the gain only from a lag on
    kept = Baseline(600, 0.2, **GAINED).remove(biased, predicted)[3000:3400] - out[3000:3400]
    assert np.abs(kept[:, 0].mean() - 0.1) < 0.01


def test_a_residual_beyond_the_limit_teaches_the_gain_nothing():
    residual, predicted = aged_recording()
    pinned = residual.copy()
    pinned[2000:2600] = -20.0  # a short circuit: far beyond any engine's gain
    clean = Baseline(600, 0.2, **GAINED).remove(residual, predicted)
    out = Baseline(600, 0.2, **GAINED).remove(pinned, predicted)
    np.testing.assert_allclose(out[3200:], clean[3200:], atol=0.02)
    assert np.abs(out[3200:]).max() < 0.06


def test_a_rows_gain_is_taught_only_by_rows_a_lag_before_it():
    residual, predicted = aged_recording()
    moved = residual.copy()
    moved[2000:2100] += 0.05
    a = Baseline(600, 0.2, **GAINED).remove(residual, predicted)
    b = Baseline(600, 0.2, **GAINED).remove(moved, predicted)
    np.testing.assert_array_equal(
        np.delete(a, np.s_[2000:2100], 0)[: 2500 - 100], np.delete(b, np.s_[2000:2100], 0)[: 2500 - 100]
    )
    assert not np.array_equal(a[2600:], b[2600:])


def test_the_healthy_level_fed_in_parts_is_bit_for_bit_the_whole_recordings():
    frame = levelled_recordings()
    one = frame[frame["recording"] == "A"][[residual_column(s) for s in SENSORS]].to_numpy()
    one[[5, 120]] = np.nan  # a missing sample counts in neither sum
    whole = Baseline(100, 0.2).remove(one)
    parted = Baseline(100, 0.2)
    parts = [parted.remove(one[a:b]) for a, b in ((0, 37), (37, 99), (99, 101), (101, 400))]
    np.testing.assert_array_equal(np.vstack(parts), whole)
    residual, predicted = aged_recording(1500)
    residual[[5, 700]], predicted[[9, 800], 2] = np.nan, np.nan
    whole = Baseline(600, 0.2, **GAINED).remove(residual, predicted)
    parted = Baseline(600, 0.2, **GAINED)
    cuts = ((0, 37), (37, 599), (599, 601), (601, 1100), (1100, 1101), (1101, 1500))
    parts = [parted.remove(residual[a:b], predicted[a:b]) for a, b in cuts]
    np.testing.assert_array_equal(np.vstack(parts), whole)


# --- windows -------------------------------------------------------------------------------------


def small(**overrides) -> ResidualParams:
    """Window params scaled to the tiny frames (the probe must fit the window)."""
    return ResidualParams(**{"drift_probe": 1, **overrides})


def test_windows_lie_wholly_inside_one_interval_and_straddlers_are_excluded():
    frame = residual_frame({"N1": [(40, 70, "bias")]})
    params = small(window=10, stride=5, normal_stride=5)
    w = sensor_windows(frame, "N1", params)
    expected = [*range(0, 31, 5), *range(40, 61, 5), *range(70, 91, 5)]
    assert w.table["start"].tolist() == expected
    assert w.table["label"].tolist() == ["normal"] * 7 + ["bias"] * 5 + ["normal"] * 5
    assert w.y.tolist() == [IDX["normal"]] * 7 + [IDX["bias"]] * 5 + [IDX["normal"]] * 5
    assert w.X.shape == (17, 1, 10) and w.X.dtype == np.float32
    assert w.X[:, 0, 0].tolist() == expected  # each window starts at its own sample
    assert w.table["time"].tolist() == [s / 40.0 for s in expected]
    assert w.excluded["straddling"] == 2  # starts 35 and 65 cross a boundary
    assert diagnosis_starts(len(frame), window=10, stride=5).tolist() == list(
        range(0, 91, 5)
    )  # straddlers kept


def test_diagnosis_covers_the_end_and_leaves_out_windows_with_a_gap():
    assert diagnosis_starts(23, window=10, stride=5).tolist() == [0, 5, 10]
    assert diagnosis_starts(23, window=10, stride=5, cover_end=True).tolist() == [0, 5, 10, 13]
    assert diagnosis_starts(9, window=10, stride=5, cover_end=True).tolist() == []
    finite = np.ones(23, bool)
    finite[12] = False  # the last sample of the window that starts at 3, the first after the one at 2
    starts = np.array([0, 2, 3, 5, 10, 13])
    assert finite_windows(finite, starts, 10).tolist() == [True, True, False, False, False, True]


def test_normal_windows_use_their_own_stride():
    frame = residual_frame({"N1": [(40, 70, "spike")]})
    w = sensor_windows(frame, "N1", small(window=10, stride=5, normal_stride=30))
    assert w.table.loc[w.table["label"] == "normal", "start"].tolist() == [0, 30, 90]


def drift_frame(with_truth: bool) -> pd.DataFrame:
    """A drift on 20..119 whose deviation ramps 0.05 per sample; healthy residual 0 before it."""
    n = 120
    frame = residual_frame({"N1": [(20, n, "drift")]}, n=n)
    deviation = np.where(np.arange(n) >= 20, 0.05 * (np.arange(n) - 20), 0.0)
    frame[residual_column("N1")] = deviation
    if with_truth:
        frame[true_column("N1")] = 1.0
        frame["N1"] = 1.0 + deviation
    return frame


@pytest.mark.parametrize("with_truth", [True, False])
def test_drift_window_below_the_measurable_threshold_is_excluded_not_normal(with_truth):
    params = small(window=10, stride=10, normal_stride=10, drift_k=2.0, drift_probe=1)
    w = sensor_windows(drift_frame(with_truth), "N1", params, spread=0.5)
    # deviation at start s is 0.05 (s - 20): above 2 x 0.5 from s = 50 on; 20, 30, 40 are dropped
    drift = w.table[w.table["label"] == "drift"]
    assert drift["start"].tolist() == list(range(50, 111, 10))
    assert w.table.loc[w.table["label"] == "normal", "start"].tolist() == [0, 10]
    assert w.excluded["drift_unmeasurable"] == 3


def test_drift_deviation_averages_the_probe_and_is_nan_outside_drifts():
    frame = drift_frame(with_truth=False)
    dev = drift_deviation(frame[residual_column("N1")], frame[fault_column("N1")], probe=4)
    assert np.isnan(dev[:20]).all()
    assert dev[20] == pytest.approx(0.05 * 1.5)  # mean of 0, .05, .10, .15
    assert dev[119] == pytest.approx(0.05 * 99)  # truncated at the interval's end


def test_windows_of_a_recording_with_another_sensor_faulty_are_normal():
    frame = residual_frame({"N2": [(10, 90, "bias")], "P6": [(0, 100, "short_circuit")]})
    w = sensor_windows(frame, "N1", small(window=10, stride=10, normal_stride=10))
    assert set(w.table["label"]) == {"normal"} and len(w.y) == 10


def test_context_windows_hold_every_residual_own_first_the_same_windows_and_a_gap_elsewhere_as_zero():
    frame = residual_frame({"N2": [(40, 70, "bias")]})
    for k, sensor in enumerate(SENSORS):
        frame[residual_column(sensor)] = 100.0 * k + np.arange(100)
    frame.loc[55, residual_column("P6")] = np.nan  # another sensor's gap: no reason to drop N2's window
    params = small(window=10, stride=5, normal_stride=5)
    alone, seen = (
        sensor_windows(frame, "N2", params),
        sensor_windows(frame, "N2", params, context="residuals"),
    )
    assert seen.X.shape == (len(alone.y), len(SENSORS), 10) and np.array_equal(seen.y, alone.y)
    assert np.array_equal(seen.X[:, 0], alone.X[:, 0])
    others = [s for s in SENSORS if s != "N2"]
    first = seen.X[:, :, 1]  # each channel's second sample: its sensor's offset plus the window's start, + 1
    assert np.array_equal(
        first[:, 1:] - first[:, :1],
        np.tile([100.0 * SENSORS.index(s) - 100 for s in others], (len(first), 1)),
    )
    gap = seen.table.index[seen.table["start"] == 50][0]
    assert seen.X[gap, 1 + others.index("P6"), 5] == 0.0 and np.isfinite(seen.X).all()
    frame["N2"] = frame[residual_column("N2")] + 7.0  # the reading: the residual on a prediction of 7
    at = sensor_windows(frame, "N2", params, context="prediction")
    assert at.X.shape == (len(alone.y), 2, 10) and (at.X[:, 1] == 7.0).all()


def test_healthy_spread_uses_only_normal_windows_and_class_counts_count_them():
    frame = residual_frame({"N1": [(50, 100, "bias")]})
    frame[residual_column("N1")] = np.r_[np.tile([-1.0, 1.0], 25), np.full(50, 40.0)]
    params = small(window=10, stride=10, normal_stride=10)
    assert healthy_spread(frame, "N1", params) == pytest.approx(1.0)
    counts = class_counts(sensor_windows(frame, "N1", params).y)
    assert (counts["normal"], counts["bias"], counts["drift"]) == (5, 5, 0)


def test_window_with_a_missing_residual_is_excluded():
    frame = residual_frame({})
    frame.loc[3, residual_column("N1")] = np.nan
    w = sensor_windows(frame, "N1", small(window=10, stride=10, normal_stride=10))
    assert w.table["start"].tolist() == list(range(10, 91, 10)) and w.excluded["nonfinite"] == 1


# --- injection -----------------------------------------------------------------------------------

NOMINAL = {"N1": 8000.0, "N2": 12500.0, "P31": 1400.0, "P6": 210.0, "T25": 370.0, "PH": 200.0}


def unlabeled_rig(recordings: int = 3, seconds: float = 60.0) -> pd.DataFrame:
    parts = []
    rng = np.random.default_rng(0)
    for r in range(recordings):
        n = int(seconds * 40)
        part = pd.DataFrame({"recording": f"rig-{r:04d}", "time": np.arange(n) / 40.0})
        for s, v in NOMINAL.items():
            part[s] = v * (1 + 0.001 * rng.standard_normal(n))
        part[[fault_column(s) for s in SENSORS]] = NORMAL
        parts.append(part)
    return pd.concat(parts, ignore_index=True)


def test_injected_labels_match_the_injectors_intervals(params):
    frame = unlabeled_rig()
    out, events = inject_faults(
        frame,
        SENSORS,
        params.faults,
        params.contract,
        np.random.default_rng(3),
        per_recording=2,
        warmup_s=5.0,
    )
    assert len(events) == 6  # one round of the deck: every sensor once, each with another fault type
    assert events["kind"].nunique() == 6 and events["sensor"].nunique() == 6
    expected = pd.DataFrame(NORMAL, index=out.index, columns=[fault_column(s) for s in SENSORS])
    for e in events.itertuples():
        time = out["time"]
        inside = (out["recording"] == e.recording) & (time >= e.onset_s) & (time < e.onset_s + e.duration_s)
        assert e.onset_s >= 5.0
        expected.loc[inside, fault_column(e.sensor)] = e.kind
        if e.kind == "short_circuit":
            assert (out.loc[inside, e.sensor] == params.contract.sensor_range[e.sensor].min).all()
    pd.testing.assert_frame_equal(out[expected.columns], expected)
    healthy = (expected == NORMAL).to_numpy()
    assert np.array_equal(out[list(SENSORS)].to_numpy()[healthy], frame[list(SENSORS)].to_numpy()[healthy])
    assert np.array_equal(out[[true_column(s) for s in SENSORS]].to_numpy(), frame[list(SENSORS)].to_numpy())


def test_injection_is_seeded_and_refuses_labelled_recordings(params):
    frame = unlabeled_rig(recordings=2)
    a = inject_faults(frame, ["N1"], params.faults, params.contract, np.random.default_rng(1))[1]
    b = inject_faults(frame, ["N1"], params.faults, params.contract, np.random.default_rng(1))[1]
    pd.testing.assert_frame_equal(a, b)
    frame.loc[5, fault_column("P6")] = "bias"
    with pytest.raises(ValueError, match="already carries fault labels"):
        inject_faults(frame, ["N1"], params.faults, params.contract, np.random.default_rng(1))


# --- the weighted loss ---------------------------------------------------------------------------


def test_class_weights_are_inverse_frequency_and_a_rare_error_costs_more():
    y = np.r_[np.full(90, IDX["normal"]), np.full(10, IDX["bias"])]
    w = class_weights(y, len(CLASSES), "inverse")
    assert w[IDX["normal"]] == pytest.approx(100 / (2 * 90))
    assert w[IDX["bias"]] == pytest.approx(100 / (2 * 10))
    assert w[[IDX["spike"], IDX["drift"]]].tolist() == [0.0, 0.0]  # absent from training
    weights = torch.tensor(w, dtype=torch.float32)
    logits = torch.zeros(1, len(CLASSES))
    logits_rare_wrong = logits.clone()
    logits_rare_wrong[0, IDX["normal"]] = 3.0  # a bias window called normal
    logits_common_wrong = logits.clone()
    logits_common_wrong[0, IDX["bias"]] = 3.0  # a normal window called bias
    rare = weighted_cross_entropy(logits_rare_wrong, torch.tensor([IDX["bias"]]), weights)
    common = weighted_cross_entropy(logits_common_wrong, torch.tensor([IDX["normal"]]), weights)
    assert rare > common
    assert float(rare / common) == pytest.approx(9.0)
    # Eq. 16: mean over the windows of -w_i ln y_ni
    both = weighted_cross_entropy(
        torch.cat([logits_rare_wrong, logits_common_wrong]),
        torch.tensor([IDX["bias"], IDX["normal"]]),
        weights,
    )
    assert float(both) == pytest.approx(float(rare + common) / 2)


# --- metrics -------------------------------------------------------------------------------------

CM = np.array([[5, 1, 0], [2, 6, 2], [0, 0, 4]])


def test_per_class_metrics_match_a_hand_computed_confusion_matrix():
    table = per_class(CM, classes=["a", "b", "c"])
    assert table["precision"].tolist() == pytest.approx([5 / 7, 6 / 7, 4 / 6])
    assert table["recall"].tolist() == pytest.approx([5 / 6, 6 / 10, 4 / 4])
    assert table["f1"].tolist() == pytest.approx([10 / 13, 12 / 17, 8 / 10])
    assert table["accuracy"].tolist() == pytest.approx([17 / 20, 15 / 20, 18 / 20])
    assert table["specificity"].tolist() == pytest.approx([12 / 14, 9 / 10, 14 / 16])
    assert table["support"].tolist() == [6, 10, 4]


def test_summary_metrics_match_hand_computed_values():
    assert total_accuracy(CM) == pytest.approx(15 / 20)
    assert balanced_accuracy(CM) == pytest.approx((5 / 6 + 0.6 + 1.0) / 3)
    macro = macro_averages(CM)
    assert macro["macro_precision"] == pytest.approx((5 / 7 + 6 / 7 + 4 / 6) / 3)
    assert macro["macro_f1"] == pytest.approx((10 / 13 + 12 / 17 + 0.8) / 3)
    assert row_normalised(CM)[1].tolist() == pytest.approx([0.2, 0.6, 0.2])
    assert main_confusions(CM, top=2, classes="abc") == [("b", "a", 2), ("b", "c", 2)]


def test_a_class_absent_from_the_truth_is_left_out_of_the_balanced_accuracy():
    cm = np.array([[3, 1, 1], [0, 4, 0], [0, 0, 0]])
    assert balanced_accuracy(cm) == pytest.approx((0.6 + 1.0) / 2)
    table = per_class(cm, classes="abc")
    assert np.isnan(table.loc["c", "recall"]) and table.loc["c", "precision"] == 0.0


def test_confusion_matrix_counts_truth_by_row_and_names_metrics_flat(tmp_path):
    normal = IDX[NORMAL]
    cm = confusion_matrix([0, 0, 1, normal, normal], [0, 1, 1, normal, 0])
    assert cm.shape == (len(CLASSES),) * 2 and cm[0, 0] == 1 and cm[0, 1] == 1 and cm[normal, 0] == 1
    assert cm.sum() == 5
    flat = metrics_dict(cm, "cnn_N1/test")
    assert flat["cnn_N1/test/total_accuracy"] == pytest.approx(3 / 5)
    assert flat["cnn_N1/test/recall_normal"] == pytest.approx(0.5)
    assert plot_confusion(cm, tmp_path / "cm.png", "N1").stat().st_size > 1000


def test_pca_and_tsne_maps_are_written(tmp_path):
    rng = np.random.default_rng(0)
    X = rng.standard_normal((40, 1, 20)) + np.repeat([0, 3], 20)[:, None, None]
    y = np.repeat([IDX["bias"], IDX["normal"]], 20)
    assert plot_pca(X, y, tmp_path / "pca.png").is_file()
    assert plot_tsne(X, y, tmp_path / "tsne.png", max_points=30).is_file()


# --- the classifiers -----------------------------------------------------------------------------


def tiny_windows(n_per_class: int = 16, length: int = 64, seed: int = 0):
    """Normal windows around 0 and bias windows around 1."""
    rng = np.random.default_rng(seed)
    X = 0.1 * rng.standard_normal((2 * n_per_class, 1, length)).astype(np.float32)
    X[n_per_class:] += 1.0
    y = np.repeat([IDX["normal"], IDX["bias"]], n_per_class)
    return X, y


def cnn(window: int = 64, **section) -> LeNet1d:
    """A CNN of the `classifier.cnn` section `section` (its defaults otherwise) on windows of `window`."""
    return LeNet1d(CNNParams(**section), window, len(CLASSES), outlier_k=3.0)


def test_cnn_trains_one_fast_dev_run_step_and_saves_its_section(tmp_path):
    X, y = tiny_windows()
    params = ClassifierParams(batch_size=8, cnn={"hidden": 16})
    net, history = train_cnn(X, y, X, y, params, tmp_path, fast_dev_run=True)
    assert history["steps"] == 1 and len(history["checks"]) == 1
    assert sorted(md5s(tmp_path)) == ["cnn.json", "cnn.pt", "history.json"]
    saved = json.loads((tmp_path / "cnn.json").read_text())["arch"]
    assert saved == {
        "cnn": params.cnn.model_dump(mode="json"),
        "window": 64,
        "n_classes": len(CLASSES),
        "outlier_k": 3.0,
    }
    assert load_cnn(tmp_path).params == params.cnn
    classes, probs = predict_cnn(net, X)
    assert classes.shape == (len(X),) and probs.shape == (len(X), len(CLASSES))


def test_cnn_training_is_deterministic_for_a_seed_down_to_the_bytes_in_any_folder(tmp_path):
    X, y = tiny_windows()
    params = ClassifierParams(batch_size=8, max_steps=4, val_every=2)
    a, _ = train_cnn(X, y, X, y, params, tmp_path / "a")
    b, history = train_cnn(X, y, X, y, params, tmp_path / "b")
    for key, value in a.state_dict().items():
        assert torch.equal(value, b.state_dict()[key]), key
    assert md5s(tmp_path / "a") == md5s(tmp_path / "b")  # what DVC hashes: no time, no path
    assert history["train_time_s"] > 0


@pytest.mark.usefixtures("mlflow_store")
def test_a_fresh_run_of_the_stage_writes_the_same_bytes_and_times_only_to_mlflow(tmp_path, monkeypatch):
    import mlflow
    import yaml

    from aerofdi import paths
    from aerofdi.config import SPLITS
    from aerofdi.stages import classify
    from aerofdi.tracking import input_md5

    rng = np.random.default_rng(0)
    (tmp_path / paths.RESIDUALS).mkdir(parents=True)
    for split in SPLITS:
        frame = residual_frame({"N1": [(200, 320, "bias")]}, n=400, recording=f"{split}-1")
        frame[residual_column("N1")] = rng.standard_normal(400) + np.where(frame["fault_N1"] == "bias", 3, 0)
        frame.to_parquet(tmp_path / paths.split_file(paths.RESIDUALS, split), index=False)
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["residuals"] |= {"window": 40, "stride": 20, "normal_stride": 20, "drift_probe": 5}
    raw["classifier"] |= {"max_steps": 4, "val_every": 2, "batch_size": 8}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    monkeypatch.chdir(tmp_path)
    outputs = [  # what dvc.yaml hashes
        paths.cnn_dir("N1"),
        paths.FIGURES / "cnn_N1",
        paths.METRICS / "cnn_N1.json",
        paths.PLOTS / "cnn_N1_confusion.csv",
        paths.PLOTS / "cnn_N1_training.csv",
    ]
    digests = []
    for _ in range(2):  # each through temporary folders of other random names
        classify.main("N1")
        digests.append(input_md5(*outputs))
    assert digests[0] == digests[1]
    stage_runs = mlflow.search_runs(
        search_all_experiments=True, filter_string="tags.`aerofdi.stage` = 'cnn_N1'", output_format="list"
    )
    assert len(stage_runs) == 2 and all(r.data.metrics["cnn_N1/train/time_s"] > 0 for r in stage_runs)
    assert stage_runs[0].data.params["classifier.trainer.threads"] == str(
        raw["classifier"]["trainer"]["threads"]
    )


@pytest.mark.parametrize(
    "section",
    [
        {"features": False},
        {"features": True},
        {"scaling": "window", "features": False},
        {"features": True, "context": "residuals"},
        {"features": True, "context": "prediction"},
        {"scaling": "window", "features": True, "context": "residuals"},
    ],
)
def test_series_prediction_equals_cutting_the_windows_out(section):
    torch.manual_seed(0)
    net = cnn(**section).eval()
    X, y = tiny_windows()
    if net.params.features:
        net.calibrate_features(X, y)
    rng = np.random.default_rng(3)
    series = 3 * rng.standard_normal((net.in_channels, 620)).astype(np.float32)
    series[:, [5, 610]] = np.nan  # outside every window: must change nothing
    starts = np.r_[np.arange(8, 500, 40), 9, 37, 536]  # grid starts and three off the pool step
    cut = series[:, starts[:, None] + np.arange(64)].swapaxes(0, 1)
    expected_classes, expected = predict_cnn(net, cut)
    classes, probabilities = predict_series(net, series, starts, batch_size=5)
    np.testing.assert_allclose(probabilities, expected, rtol=0, atol=1e-5)
    assert np.isfinite(probabilities).all() and np.array_equal(classes, expected_classes)


@pytest.mark.parametrize(
    "section",
    [
        {"features": True},
        {"features": False},
        {"scaling": "window", "features": True, "context": "residuals"},
        {"features": True, "context": "prediction"},
    ],
)
def test_a_bank_of_cnns_gives_each_the_probabilities_it_gives_its_own_window(section):
    X, y = tiny_windows()
    nets = []
    for seed in range(3):
        torch.manual_seed(seed)
        net = cnn(**section).eval()
        if net.params.features:
            net.calibrate_features(X * (1 + seed), y)  # feature scales of its own
        net.temperature.fill_(1 + 0.5 * seed)
        nets.append(net)
    rng = np.random.default_rng(3)
    windows = rng.standard_normal((3, nets[0].in_channels, 64)).astype(np.float32)
    windows *= np.arange(1, 4, dtype=np.float32)[:, None, None]
    expected = np.concatenate([predict_cnn(net, windows[i : i + 1])[1] for i, net in enumerate(nets)])
    bank = pickle.loads(pickle.dumps(CNNBank.of(nets)))  # a banked diagnoser goes to the benchmark's workers
    probabilities = bank.probabilities(torch.from_numpy(windows)).numpy()
    np.testing.assert_allclose(probabilities, expected, rtol=0, atol=1e-6)
    assert len({tuple(p.round(3)) for p in probabilities}) == 3  # three networks, three answers


def test_cnns_of_different_sections_or_unknown_layers_share_no_bank():
    assert CNNBank.of([cnn(features=True), cnn(features=False)]) is None
    assert CNNBank.of([cnn(), cnn(window=72)]) is None
    padded = [cnn(), cnn()]
    for net in padded:
        net.features[0].padding = (2,)
    assert CNNBank.of(padded) is None
    bank, x = CNNBank.of([cnn(), cnn()]), torch.randn(2, 1, 64)
    # stacked for predicting, without gradient history: a banked diagnoser deep-copies
    assert torch.equal(copy.deepcopy(bank).probabilities(x), bank.probabilities(x))


def test_only_a_cnn_with_context_tells_a_fault_from_the_same_step_seen_on_every_sensor(tmp_path):
    """Spill-over in miniature: the own residual steps in both classes; only the others tell them apart."""
    rng = np.random.default_rng(5)
    n, length = 96, 64
    X = 0.1 * rng.standard_normal((2 * n, len(SENSORS), length)).astype(np.float32)
    X[:, 0, length // 2 :] += 1.0  # every window: the own residual steps
    X[:n, 1:, length // 2 :] += 1.0  # normal: the engine moved, and the other sensors moved with it
    y = np.repeat([IDX["normal"], IDX["bias"]], n)
    order = rng.permutation(2 * n)
    train, val = order[:n], order[n:]
    accuracy = {}
    for context in ("none", "residuals"):
        params = ClassifierParams(
            max_steps=150,
            val_every=50,
            batch_size=32,
            cnn={"hidden": 16, "features": False, "context": context},
        )
        seen = X if context == "residuals" else X[:, :1]
        net, _ = train_cnn(seen[train], y[train], seen[val], y[val], params, tmp_path / context)
        accuracy[context] = float((predict_cnn(net, seen[val])[0] == y[val]).mean())
    assert accuracy["residuals"] >= 0.95 and accuracy["none"] <= 0.7, accuracy


def test_cnn_with_features_round_trips_its_feature_scales(tmp_path):
    X, y = tiny_windows()
    net = cnn(features=True)
    net.calibrate_features(X, y)
    assert float(net.feature_scales[0]) == pytest.approx(float(X[y == IDX["normal"]].std()), rel=1e-6)
    save_cnn(net, tmp_path)
    loaded = load_cnn(tmp_path)
    assert torch.equal(loaded.feature_mean, net.feature_mean)
    assert np.array_equal(predict_cnn(loaded, X)[1], predict_cnn(net.eval(), X)[1])


@pytest.mark.parametrize("features", [False, True])
def test_features_computed_once_for_training_give_the_logits_the_network_computes_itself(features):
    X, y = tiny_windows()
    net = cnn(features=features).eval()
    calibrated = net.calibrate_features(X, y) if features else None
    once = head_features(net, X)
    assert once.shape == (len(X), len(FEATURES) if features else 0)
    if features:  # what calibration computed is what training is fed
        assert torch.equal(calibrated, once)
    x = torch.as_tensor(X)
    torch.testing.assert_close(net(x, once), net(x), rtol=0, atol=1e-6)


def test_cnn_save_load_round_trip_and_corrupt_or_old_files_are_named(tmp_path):
    net = cnn(scaling="window", features=False)
    save_cnn(net, tmp_path)
    X, _ = tiny_windows()
    assert np.array_equal(predict_cnn(load_cnn(tmp_path), X)[1], predict_cnn(net, X)[1])
    (tmp_path / "cnn.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ModelFileError, match=r"cnn\.pt: not a readable CNN state_dict"):
        load_cnn(tmp_path)
    save_cnn(net, tmp_path)
    (tmp_path / "cnn.json").write_text("{broken")
    with pytest.raises(ModelFileError, match=r"cnn\.json"):
        load_cnn(tmp_path)
    old = {"format": "aerofdi-cnn-1", "arch": {"window": 64, "scaling": "window"}}  # before the section
    (tmp_path / "cnn.json").write_text(json.dumps(old))
    with pytest.raises(ModelFileError, match=r"cnn\.json: .*format is 'aerofdi-cnn-1'"):
        load_cnn(tmp_path)


def test_svm_learns_the_tiny_windows():
    X, y = tiny_windows()
    params = SVMParams(downsample=4)
    assert (fit_svm(X, y, params).predict(X) == y).all()


# --- decisions and reconstruction ----------------------------------------------------------------


def test_each_sample_takes_the_mean_probabilities_of_the_windows_over_it():
    probabilities = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    shares = vote_shares(np.array([0, 10, 20]), window=15, n=40, probabilities=probabilities)
    assert shares[:10].tolist() == [[1.0, 0.0]] * 10  # one window
    assert shares[10:15].tolist() == [[0.5, 0.5]] * 5  # two: (1, 0) and (0, 1)
    assert shares[20:25].tolist() == [[0.25, 0.75]] * 5
    assert shares[35:].tolist() == [[0.0, 0.0]] * 5  # no window


def test_reconstruction_replaces_diagnosed_samples_with_the_prediction():
    truth = np.zeros(10)
    measured = truth.copy()
    measured[3:7] = 2.0  # a bias of 2 on 4 samples
    predicted = truth + 0.1
    diagnosed = np.zeros(10, bool)
    diagnosed[3:7] = True
    signal, rmse = reconstruction_rmse(measured, predicted, truth, diagnosed)
    assert signal.tolist() == pytest.approx([0, 0, 0, 0.1, 0.1, 0.1, 0.1, 0, 0, 0])
    assert rmse == {"rmse_reconstructed": pytest.approx(0.1), "rmse_raw": pytest.approx(2.0), "samples": 4}
    late = diagnosed.copy()
    late[3] = False  # the first faulty sample missed: sqrt((4 + 3 x 0.01) / 4)
    _, missed = reconstruction_rmse(measured, predicted, truth, late, faulty=diagnosed)
    assert missed["rmse_reconstructed"] == pytest.approx(np.sqrt((4 + 3 * 0.01) / 4))


# --- calibrated confidence ---------------------------------------------------------------------------


def test_the_calibration_error_is_the_gap_between_confidence_and_accuracy():
    y = np.array([0, 0, 0, 1])
    sure = np.array([[1.0, 0.0]] * 4)  # always sure, right 3 times in 4
    assert expected_calibration_error(y, sure) == pytest.approx(0.25)
    honest = np.array([[0.75, 0.25]] * 4)
    assert expected_calibration_error(y, honest) == pytest.approx(0.0)
    assert reliability(y, honest)[["windows", "accuracy"]].values.tolist() == [[4, 0.75]]


def test_the_temperature_fitted_on_validation_undoes_overconfidence():
    torch.manual_seed(0)
    net = cnn(window=64, features=False)
    with torch.no_grad():
        net.head[3].weight.mul_(30.0)  # sharp logits
    X = np.random.default_rng(1).standard_normal((4000, 1, 64)).astype(np.float32)
    p_sharp = predict_cnn(net, X)[1]
    truth = softmax(np.log(np.maximum(p_sharp, 1e-30)) / 4.0, axis=1)  # the true odds: temperature 4
    rng = np.random.default_rng(2)
    y = np.array([rng.choice(len(CLASSES), p=row / row.sum()) for row in truth])
    before = expected_calibration_error(y, p_sharp)
    assert fit_temperature(net, X[:2000], y[:2000]) == pytest.approx(4.0, rel=0.15)
    classes, p = predict_cnn(net, X[2000:])
    assert (classes == p_sharp[2000:].argmax(axis=1)).all()  # the classes stay
    assert expected_calibration_error(y[2000:], p) < before / 3
    assert float(load_after_save(net).temperature) == pytest.approx(float(net.temperature))


def load_after_save(net: LeNet1d) -> LeNet1d:
    with tempfile.TemporaryDirectory() as folder:
        save_cnn(net, folder)
        return load_cnn(folder)
