"""The physics-guided predictor: loss terms, prior check, variants, checkpoints, determinism, DDP, prediction."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from lightning.pytorch.loggers.logger import Logger

from aerofdi.channels import (
    AMBIENT,
    INPUTS,
    NORMAL,
    SAMPLE_RATE_HZ,
    SENSORS,
    STANDARD_DAY,
    fault_column,
    healthy_mask,
    physics_column,
    true_column,
)
from aerofdi.data.normalise import Scaler
from aerofdi.physics.linear_model import LinearEngineModel, OperatingPoint
from aerofdi.physics.simulation import simulate
from aerofdi.predictor.ambient import DayCorrection
from aerofdi.predictor.data import (
    FEATURES,
    WindowDataset,
    load_split,
    probe_batch,
    split_arrays,
    training_subset,
)
from aerofdi.predictor.loss import (
    Envelope,
    PriorError,
    balance_weight,
    check_priors,
    gain_table,
    inconsistency,
    level_offsets,
    masked_mse,
    monotonicity_penalty,
    perturb,
    sensor_weights,
    window_gains,
)
from aerofdi.predictor.metrics import physics_rmse_metrics, rmse_metrics
from aerofdi.predictor.model import HPARAMS, WEIGHTS, Predictor, PredictorFileError, load_predictor
from aerofdi.predictor.module import PredictorDataModule, PredictorModule
from aerofdi.predictor.params import PAPER_PRIORS, VARIANTS, PredictorParams, Prior, resolve
from aerofdi.predictor.predict import PREDICTIONS, predict_features, predict_recordings
from aerofdi.predictor.train import TIMINGS, build_trainer, train_predictor

DT = 1.0 / SAMPLE_RATE_HZ
U0 = np.array([14.0, 446.0, -9.0, -15.0])
Y0 = np.array([9200.0, 12200.0, 860.0, 230.0, 389.0, 237.0])
U_SCALE = np.array([2.0, 6.0, 3.0, 5.0])
# Steady-state gains (physical units): fuel raises everything; a wider nozzle lowers P6 and PH, raises N1.
GAIN = np.array(
    [
        [300.0, 4.0, -10.0, -5.0],
        [400.0, 1.0, 0.0, -20.0],
        [120.0, 0.5, 0.0, -3.0],
        [10.0, -0.5, 0.0, 0.0],
        [5.0, 0.1, 0.0, -0.1],
        [9.0, -0.1, 0.0, -0.2],
    ]
)


def hand_model(gain: np.ndarray = GAIN) -> LinearEngineModel:
    """Four first-order lags (tau 0.5 s), one per input, mixed into the outputs: steady-state gain = `gain`."""
    point = OperatingPoint(
        u0=U0, y0=Y0, x0=np.zeros(4), A=-2.0 * np.eye(4), B=2.0 * np.eye(4), C=gain, D=np.zeros((6, 4))
    )
    return LinearEngineModel((point,), dt=0.0)


def recording(rng: np.random.Generator, name: str, n: int, fault: bool) -> pd.DataFrame:
    """Steps of the inputs, the model's response plus a nonlinearity (truth), noisy readings, an optional fault."""
    levels = rng.uniform(-1, 1, (n // 40 + 1, 4))
    u = U0 + U_SCALE * np.repeat(levels, 40, axis=0)[:n]
    phys = simulate(hand_model(), u, DT)
    truth = phys + 0.05 * (GAIN @ U_SCALE) * np.tanh((u[:, :1] - U0[0]) / U_SCALE[0]) ** 2
    readings = truth + 0.01 * Y0 * rng.standard_normal(truth.shape) * 0.1
    frame = pd.DataFrame({"recording": name, "time": np.arange(n) * DT})
    frame[list(INPUTS)] = u
    day = np.sin(2 * np.pi * np.arange(n) / n)  # a day that wanders; the truth does not depend on it
    frame["T2"], frame["P2"] = STANDARD_DAY["T2"] + 10 * day, STANDARD_DAY["P2"] - 3 * day
    frame[list(SENSORS)] = readings
    for j, s in enumerate(SENSORS):
        frame[fault_column(s)] = NORMAL
        frame[true_column(s)] = truth[:, j]
        frame[physics_column(s)] = phys[:, j]
    if fault:
        frame.loc[100:160, "N1"] = 0.0
        frame.loc[100:160, fault_column("N1")] = "short_circuit"
    return frame


def synthetic_splits(seed: int = 0, n: int = 400) -> dict[str, pd.DataFrame]:
    rng = np.random.default_rng(seed)
    counts = {"train": 4, "val": 2, "test": 2}
    return {
        split: pd.concat(
            [recording(rng, f"{split}-{i}", n, fault=i == 0) for i in range(count)], ignore_index=True
        )
        for split, count in counts.items()
    }


def scaler_of(frame: pd.DataFrame) -> Scaler:
    cols = [*INPUTS, *AMBIENT, *SENSORS]
    healthy = frame[[true_column(s) for s in SENSORS]].rename(columns=lambda c: c[5:])
    values = pd.concat([frame[[*INPUTS, *AMBIENT]], healthy], axis=1)
    return Scaler(
        mean={c: float(values[c].mean()) for c in cols}, std={c: float(values[c].std()) for c in cols}
    )


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """Tiny networks run faster on one thread, and two threads on busy cores run many times slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> dict:
    """Processed and physics folders of a small synthetic rig, as the pipeline lays them out."""
    root = tmp_path_factory.mktemp("rig")
    splits = synthetic_splits()
    scaler = scaler_of(splits["train"])
    for folder in ("processed", "physics"):
        (root / folder).mkdir()
    for split, frame in splits.items():
        phys = [physics_column(s) for s in SENSORS]
        frame[["recording", "time", *phys]].to_parquet(root / "physics" / f"{split}.parquet", index=False)
        scaler.transform(frame.drop(columns=phys)).to_parquet(
            root / "processed" / f"{split}.parquet", index=False
        )
    return {"data": root / "processed", "physics": root / "physics", "scaler": scaler, "model": hand_model()}


def tiny(**overrides) -> PredictorParams:
    """Small network, short windows, few steps: the test budget."""
    base = {
        "steps": 4,
        "val_every": 2,
        "network": {"hidden": [16, 8], "dropout": [0.2, 0.1], "fc": 8},
        "window": {"length": 60, "stride": 30, "burn_in": 10, "batch_size": 8, "val_batch_size": 16},
        "mono": {"levels": 3, "probe_windows": 8, "start": 0},
        "predict": {"chunk": 100, "warmup": 40, "batch_chunks": 4},
        "trainer": {"threads": 1},  # tiny networks: one thread is faster
    }
    return PredictorParams.model_validate(base | overrides)


def train(rig: dict, root: Path, params: PredictorParams, **kwargs) -> dict:
    """Train into `root/model`, with Lightning's checkpoints in `root/checkpoints`."""
    model, checkpoints = root / "model", root / "checkpoints"
    return train_predictor(
        params, rig["data"], rig["physics"], rig["scaler"], rig["model"], model, checkpoints, **kwargs
    )


def md5s(folder: Path) -> dict[str, str]:
    """md5 of every file under `folder`, by relative path."""
    return {
        p.relative_to(folder).as_posix(): hashlib.md5(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


# ---------------------------------------------------------------- the loss


def probe_inputs(batch: int = 3, steps: int = 20) -> torch.Tensor:
    return torch.randn(batch, steps, len(FEATURES))


def test_monotonicity_penalty_is_zero_when_the_priors_hold_and_positive_when_they_do_not():
    x = probe_inputs()
    gains = torch.zeros(len(x), 6, 4)
    offsets, weight = level_offsets(5, 0.5), torch.ones(x.shape[:2])
    priors = [("N1", "LM", 1), ("P6", "D8", -1)]

    def network(w: torch.Tensor):
        return lambda v: torch.cat([w * v[..., 6:7], v[..., :2], -w * v[..., 7:8], v[..., 4:6]], dim=-1)

    obeying = monotonicity_penalty(network(torch.tensor(2.0)), x, gains, priors, offsets, weight)
    assert obeying.item() == 0.0
    w = torch.tensor(-2.0, requires_grad=True)
    violating = monotonicity_penalty(network(w), x, gains, priors, offsets, weight)
    assert violating.item() == pytest.approx(2 * 2.0)  # slope -2 against each of the two priors
    violating.backward()
    assert w.grad is not None and w.grad.item() < 0  # raising w reduces the violation


def test_levels_move_the_physics_inputs_exactly_as_the_linear_model_responds():
    model, scaler = (
        hand_model(),
        Scaler(
            mean=dict.fromkeys([*INPUTS, *SENSORS], 0.0),
            std={**dict(zip(INPUTS, U_SCALE)), **dict(zip(SENSORS, Y0 / 10))},
        ),
    )
    u = U0 + U_SCALE * np.random.default_rng(1).uniform(-1, 1, (200, 4))
    delta = 0.3  # normalised units of LM
    shifted = u + np.array([delta * U_SCALE[0], 0, 0, 0])
    phys = [(simulate(model, v, DT) - 0) / (Y0 / 10) for v in (u, shifted)]
    ambient = np.random.default_rng(2).standard_normal((200, len(AMBIENT)))
    x = torch.tensor(np.hstack([phys[0], u / U_SCALE, ambient]), dtype=torch.float32)[None]
    assert x.shape[-1] == len(FEATURES)
    gains = torch.tensor(gain_table(model, scaler).gains, dtype=torch.float32)
    levels = perturb(x, gains, INPUTS.index("LM"), torch.tensor([0.0, delta]))
    np.testing.assert_allclose(levels[0, 1, :, :6].numpy(), phys[1], rtol=1e-4, atol=1e-4)
    ambient_columns = [FEATURES.index(name) for name in AMBIENT]
    for i in range(len(INPUTS)):  # no fuel or nozzle probe changes the day
        levels = perturb(x, gains, i, torch.tensor([-0.5, 0.5]))
        assert torch.equal(
            levels[..., ambient_columns],
            x[:, None, :, ambient_columns].expand_as(levels[..., ambient_columns]),
        )


def test_lambda_auto_is_the_std_ratio_and_a_fixed_lambda_is_that_number():
    y = torch.randn(4, 50, 6) * 3.0
    weight = torch.ones(4, 50)
    assert balance_weight(y, y / 3.0, weight, "auto").item() == pytest.approx(3.0, rel=1e-5)
    assert balance_weight(y, y, weight, 0.7).item() == pytest.approx(0.7)
    assert balance_weight(y, y / 3.0, weight, "auto", lam_max=2.0).item() == pytest.approx(2.0)
    y_hat = (y / 2.0).requires_grad_()
    assert not balance_weight(y, y_hat, weight, "auto").requires_grad  # detached


def health(healthy: torch.Tensor) -> dict[str, torch.Tensor]:
    """A batch's health where every fault is on every sensor: `normal` a view of `healthy` (B, T)."""
    return {"healthy": healthy, "normal": healthy[..., None].expand(*healthy.shape, len(SENSORS))}


def unit_scaler() -> Scaler:
    return Scaler(mean=dict.fromkeys([*INPUTS, *SENSORS], 0.0), std=dict.fromkeys([*INPUTS, *SENSORS], 1.0))


def test_prior_check_refuses_a_prior_the_linear_model_contradicts_unless_forced():
    table = gain_table(hand_model(), unit_scaler())
    check_priors(PredictorParams().priors, table)  # the defaults agree with GAIN
    contradicted = Prior(output="N1", input="D8", sign=-1)  # GAIN says N1 rises with D8
    with pytest.raises(PriorError, match="N1 does not increase as D8 increases"):
        check_priors([contradicted], table)
    with pytest.warns(UserWarning, match="forced prior"):
        assert len(check_priors([contradicted], table, force=True)) == 1


def test_a_scheduled_model_blends_its_gains_and_every_point_must_agree_with_a_prior():
    flipped = GAIN.copy()
    flipped[SENSORS.index("P6"), INPUTS.index("D8")] *= -1  # P6 rises with D8 at the second point only
    points = [hand_model(g).points[0] for g in (GAIN, flipped)]
    points[1] = OperatingPoint(
        **{k: getattr(points[1], k) for k in ("y0", "x0", "A", "B", "C", "D")},
        u0=U0 + np.array([2.0, 0, 0, 0]),
    )
    model = LinearEngineModel(tuple(points), dt=0.0, schedule="LM")
    unit = dict.fromkeys([*INPUTS, *SENSORS], 1.0)
    table = gain_table(model, Scaler(mean=dict.fromkeys(unit, 0.0) | {"LM": U0[0]}, std=unit))
    x = torch.zeros(2, 5, len(FEATURES))
    x[1, :, 6] = 1.0  # the second window sits halfway between the points (LM normalised 0 and 2)
    blended = window_gains(table, x)
    np.testing.assert_allclose(blended[0].numpy(), GAIN, rtol=1e-4)
    np.testing.assert_allclose(blended[1].numpy(), (GAIN + flipped) / 2, rtol=1e-4)
    with pytest.raises(PriorError, match="operating point 1"):
        check_priors([Prior(output="P6", input="D8", sign=-1)], table)


def test_the_paper_variant_forces_the_papers_priors_and_the_baselines_drop_the_physics_loss():
    assert resolve(PredictorParams(variant="pgnn_lstm_paper")).priors == PAPER_PRIORS
    assert resolve(PredictorParams(variant="pgnn_lstm_paper")).w_phy == 1.0
    for variant in ("lstm_data", "lstm_hybrid"):
        setup = resolve(PredictorParams(variant=variant, loss={"w_phy": 0.5}))
        assert setup.w_phy == 0 and not setup.mono
    assert not resolve(PredictorParams(variant="lstm_data")).hybrid


def test_the_module_trains_what_the_variant_resolves_and_keeps_the_section_whole():
    table = gain_table(hand_model(), unit_scaler()).to_dict()
    data = PredictorModule(PredictorParams(variant="lstm_data"), table)
    assert (
        data.resolved.w_phy == 0.0
        and data.priors == []
        and data.predictor.columns.tolist() == [6, 7, 8, 9, 10, 11]
    )
    assert data.hparams["params"]["loss"]["w_phy"] == 1.0  # the section as set; the setup says 0
    paper = PredictorModule(PredictorParams(variant="pgnn_lstm_paper", loss={"w_phy": 0.1}), table)
    assert paper.resolved.w_phy == 1.0 and len(paper.priors) == len(PAPER_PRIORS)
    rebuilt = PredictorModule(paper.hparams["params"], paper.hparams["gains"])
    assert rebuilt.params == paper.params and rebuilt.resolved == paper.resolved
    with pytest.raises(ValueError, match="priors need the physics model's gains"):
        PredictorModule(PredictorParams())


def test_reading_units_weigh_each_sensors_error_as_a_share_of_its_mean_reading():
    spread = {"N1": 0.1, "N2": 0.1, "P31": 0.4, "P6": 0.1, "T25": 0.05, "PH": 0.1}  # std / mean
    scaler = Scaler(
        mean=dict.fromkeys([*INPUTS, *SENSORS], 100.0),
        std={c: 100.0 * spread.get(c, 1.0) for c in (*INPUTS, *SENSORS)},
    )
    assert sensor_weights(scaler, 0.0) is None  # z: every sensor alike, the loss as before
    weights = np.array(sensor_weights(scaler, 1.0))
    assert weights.mean() == pytest.approx(1.0)
    # an error of e z is e * spread of the reading: weighed by spread^2, every share counts alike
    assert weights / weights[SENSORS.index("N1")] == pytest.approx([1, 1, 16, 1, 0.25, 1])
    assert np.array(sensor_weights(scaler, 0.5)) / np.sqrt(weights) == pytest.approx(
        1 / np.sqrt(weights).mean()
    )
    y, y_hat = torch.zeros(2, 3, 6), torch.ones(2, 3, 6) * torch.arange(1.0, 7.0)
    scored = torch.ones(2, 3, 6)
    outputs = torch.tensor(weights, dtype=torch.float32)
    expected = float((outputs * torch.arange(1.0, 7.0) ** 2).mean())
    assert float(masked_mse(y_hat, y, scored, outputs)) == pytest.approx(expected)
    table = gain_table(hand_model(), unit_scaler()).to_dict()
    module = PredictorModule(tiny(), table, weights=weights.tolist())
    assert torch.equal(module.weights, outputs) and "weights" not in module.state_dict()


def test_default_network_is_table_3():
    net = Predictor(PredictorParams()).net
    shapes = [(m.input_size, m.hidden_size) for m in net.layers]
    assert shapes == [(12, 128), (128, 64)] and net.rates == [0.2, 0.1]  # Table 3's, with T2 and P2
    assert (net.fc.out_features, net.out.out_features) == (50, 6)


def test_the_pgnns_are_residual_and_start_as_the_physics_model_while_the_paper_variant_does_not():
    table = gain_table(hand_model(), unit_scaler()).to_dict()
    x = probe_inputs(batch=4, steps=30)
    for variant in ("pgnn_lstm", "pgnn_dnn"):
        module = Predictor(PredictorParams(variant=variant), table).eval()
        assert resolve(module.params).residual and resolve(module.params).consistency == "envelope"
        assert torch.equal(module(x), x[..., :6])  # exactly the physics prediction before training
    for variant in ("pgnn_lstm_paper", "lstm_hybrid", "lstm_data"):
        module = Predictor(PredictorParams(variant=variant), table).eval()
        assert not resolve(module.params).residual
        assert not torch.allclose(module(x), x[..., :6], atol=1e-2)


@pytest.mark.parametrize("variant", ["pgnn_lstm", "pgnn_dnn"])
def test_a_pass_run_on_in_parts_from_the_carried_state_is_the_pass_over_all_rows(variant):
    """What a stream relies on (`Predictor.run`): the recurrent state after the first part, carried into
    the second, gives the one pass's output; from a zero state the second part's would differ."""
    torch.manual_seed(0)
    predictor = Predictor(PredictorParams(variant=variant)).eval()
    torch.nn.init.normal_(predictor.net.out.weight)  # a correction that is not zero
    x = probe_inputs(batch=1, steps=50)
    with torch.no_grad():
        whole = predictor(x)
        first, state = predictor.run(x[:, :20], dropout=False)
        second, _ = predictor.run(x[:, 20:], dropout=False, state=state)
        restarted, _ = predictor.run(x[:, 20:], dropout=False)
    torch.testing.assert_close(torch.cat([first, second], dim=1), whole, rtol=0, atol=1e-6)
    assert len(state) == (2 if variant == "pgnn_lstm" else 0)  # an MLP's layers carry none
    if variant == "pgnn_lstm":
        assert (restarted - whole[:, 20:]).abs().max() > 1e-4


def day_features(n: int, seed: int = 0) -> np.ndarray:
    """Feature rows with the physics predictions and the day drawn at random, in normalised units."""
    return np.random.default_rng(seed).normal(size=(n, len(FEATURES)))


def test_the_day_correction_recovers_how_the_day_moves_each_sensor_and_adds_it_to_the_physics():
    x = day_features(4000)
    phys, t2, p2 = x[:, :6], x[:, [FEATURES.index("T2")]], x[:, [FEATURES.index("P2")]]
    truth = np.array([[0.3, 0.4, -0.2, 0.05, -0.1]] * 6) * np.arange(1, 7)[:, None] / 6
    day = truth[:, 0] + truth[:, 1] * t2 + truth[:, 2] * p2 + (truth[:, 3] * t2 + truth[:, 4] * p2) * phys
    y = phys + day + np.random.default_rng(1).normal(0, 0.01, size=phys.shape)
    correction = DayCorrection()
    correction.fit(x, y, np.ones(len(x), bool))
    np.testing.assert_allclose(correction.coef.numpy(), truth, atol=0.01)  # the ridge shrinks a little
    xt = torch.as_tensor(x[:50], dtype=torch.float32).view(5, 10, -1)
    np.testing.assert_allclose(correction(xt).reshape(50, 6).numpy(), day[:50], atol=0.02)
    # Only healthy rows count: the same fit with every other row's readings ruined.
    ruined, healthy = y.copy(), np.arange(len(y)) % 2 == 0
    ruined[~healthy] += 50.0
    again = DayCorrection()
    again.fit(x, ruined, healthy)
    np.testing.assert_allclose(again.coef.numpy(), truth, atol=0.02)
    # A residual PGNN adds it to the physics prediction before any training.
    module = Predictor(PredictorParams(), gain_table(hand_model(), unit_scaler()).to_dict()).eval()
    module.day.coef.copy_(correction.coef)
    assert torch.equal(module(xt), xt[..., :6] + module.day(xt))


def test_the_physics_loss_holds_the_correction_to_the_day_corrected_physics_not_the_physics_alone():
    table = gain_table(hand_model(), unit_scaler()).to_dict()
    x, y = probe_inputs(batch=2, steps=10), torch.randn(2, 10, 6)
    batch = {"x": x, "y": y, **health(torch.zeros(2, 10)), "valid": torch.ones(2, 10)}  # all unlabelled
    module = PredictorModule(tiny(loss={"consistency": "unlabelled"}), table)
    with torch.no_grad():
        module.predictor.day.coef[:, 0] = 0.3  # the day moves every sensor by 0.3
    _, terms, y_hat = module.loss_terms(batch, with_mono=False)
    assert terms["phy"].item() == 0.0  # an untrained network adds nothing to the day-corrected start
    assert torch.allclose(y_hat, x[..., :6] + 0.3)


def test_on_the_standard_day_the_day_correction_is_the_constant_offset_alone():
    x = day_features(2000)
    x[:, [FEATURES.index("T2"), FEATURES.index("P2")]] = 0.0  # files without T2 and P2
    correction = DayCorrection()
    correction.fit(x, x[:, :6] + 0.25, np.ones(len(x), bool))
    coef = correction.coef.numpy()
    np.testing.assert_allclose(coef[:, 0], 0.25, atol=1e-5)
    assert np.all(coef[:, 1:] == 0.0)
    with pytest.raises(ValueError, match="healthy training samples"):
        correction.fit(x, x[:, :6], np.zeros(len(x), bool))


def test_the_physics_deviation_counts_only_unscored_samples_for_the_residual_form():
    table = gain_table(hand_model(), unit_scaler()).to_dict()
    x, y = probe_inputs(batch=2, steps=10), torch.randn(2, 10, 6)
    healthy = torch.ones(2, 10)
    batch = {"x": x, "y": y, **health(healthy), "valid": torch.ones(2, 10)}
    residual = PredictorModule(tiny(loss={"consistency": "unlabelled"}), table)
    with torch.no_grad():
        residual.predictor.net.out.bias.fill_(0.5)  # a correction of 0.5 everywhere
    _, terms, _ = residual.loss_terms(batch, with_mono=False)
    assert terms["phy"].item() == 0.0  # every sample is scored by the MSE: no pull to the physics
    healthy[0, :5] = 0.0  # a fault: those samples' readings are not trusted
    _, terms, _ = residual.loss_terms(batch, with_mono=False)
    assert terms["phy"].item() == pytest.approx(0.25)
    paper = PredictorModule(tiny(variant="pgnn_lstm_paper"), table)
    _, terms, _ = paper.loss_terms(batch | health(torch.ones(2, 10)), with_mono=False)
    assert terms["phy"].item() > 0  # Eq. 8: on every sample


def test_the_envelope_consistency_holds_only_unscored_samples_whose_inputs_leave_the_labelled_range():
    table = gain_table(hand_model(), unit_scaler()).to_dict()
    x, y = probe_inputs(batch=2, steps=10), torch.randn(2, 10, 6)
    healthy = torch.ones(2, 10)
    healthy[:, :5] = 0.0  # a fault on every sensor in the first half of both windows
    labelled = health(healthy)["normal"].reshape(20, 6).bool().numpy()
    envelope = Envelope.of(x.reshape(20, -1).numpy(), labelled)
    inside = envelope.outside(x)[~healthy.bool()] == 0  # (10, 6), the same for every sensor
    x[0, :5, 6] = envelope.high[0, 6] + 1.0  # the fault drives one input past anything labelled, in window 0
    batch = {"x": x, "y": y, **health(healthy), "valid": torch.ones(2, 10)}
    module = PredictorModule(tiny(loss={"consistency": "envelope"}), table, envelope)
    with torch.no_grad():
        module.predictor.net.out.bias.fill_(0.5)  # a correction of 0.5 everywhere
    weight = module.consistency_weight(x, batch["valid"], batch["normal"])
    expected = torch.zeros(2, 10, 6)
    expected[0, :5] = 1.0
    expected[1, :5] = 1.0 - inside.reshape(2, 5, 6)[1].float()  # window 1's faulty inputs, where inside
    assert torch.equal(weight, expected)  # the faulty samples out of range are held to the physics
    _, terms, _ = module.loss_terms(batch, with_mono=False)
    assert terms["phy"].item() == pytest.approx(0.25)  # the mean over the samples it holds
    _, terms, _ = module.loss_terms(batch | health(torch.ones(2, 10)), with_mono=False)
    assert terms["phy"].item() == 0.0  # every sample labelled: nothing held, however far out
    with pytest.raises(ValueError, match="envelope"):
        PredictorModule(tiny(loss={"consistency": "envelope"}), table).consistency_weight(
            x, healthy, batch["normal"]
        )


def test_a_fault_on_one_sensor_leaves_the_others_readings_labels_unless_labels_are_healthy_only():
    table = gain_table(hand_model(), unit_scaler()).to_dict()
    x, y = probe_inputs(batch=2, steps=10), torch.zeros(2, 10, 6)
    y[:, :5] = 1.0  # the engine moves while N1 is faulty; the other five sensors measure it
    normal = torch.ones(2, 10, 6)
    normal[:, :5, 0] = 0.0  # N1 faulty in the first half
    batch = {"x": x, "y": y, "healthy": normal.amin(dim=-1), "normal": normal, "valid": torch.ones(2, 10)}
    by_sensor = PredictorModule(tiny(loss={"consistency": "unlabelled", "labels": "sensor"}), table)
    healthy_only = PredictorModule(tiny(loss={"consistency": "unlabelled", "labels": "healthy"}), table)
    for module in (by_sensor, healthy_only):
        with torch.no_grad():
            module.predictor.net.out.bias.zero_()
            module.predictor.day.coef.zero_()
    _, by_terms, y_hat = by_sensor.loss_terms(batch, with_mono=False)
    _, healthy_terms, _ = healthy_only.loss_terms(batch, with_mono=False)
    start = x[..., :6]  # an untrained residual PGNN predicts the physics
    assert torch.allclose(y_hat, start)
    error = (start - y) ** 2
    assert by_terms["mse"].item() == pytest.approx(error[normal.bool()].mean().item(), rel=1e-5)
    assert healthy_terms["mse"].item() == pytest.approx(error[:, 5:].mean().item(), rel=1e-5)
    # The physics deviation holds only what is unlabelled: N1's readings under its fault, or every sensor there.
    deviation = by_sensor.consistency_weight(x, batch["valid"], by_sensor.labelled(batch))
    assert torch.equal(deviation, 1.0 - normal)
    held = healthy_only.consistency_weight(x, batch["valid"], healthy_only.labelled(batch))
    assert torch.equal(held[:, :5], torch.ones(2, 5, 6)) and not held[:, 5:].any()


def test_each_sensor_has_its_own_envelope_of_the_samples_where_it_is_labelled():
    x = np.array([[0.0], [1.0], [5.0]], np.float32)
    labelled = np.ones((3, 6), bool)
    labelled[2, 1] = False  # N2 faulty at the third sample
    envelope = Envelope.of(x, labelled)
    assert envelope.high[:, 0].tolist() == [5.0, 1.0, 5.0, 5.0, 5.0, 5.0]
    assert envelope.outside(torch.tensor([[3.0]])).tolist() == [[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]]
    with pytest.raises(ValueError, match="no labelled sample of N2"):
        Envelope.of(x, labelled & np.array([True, False, True, True, True, True]))


# ---------------------------------------------------------------- data


def test_windows_score_every_sample_and_mask_faults_out_of_the_supervised_loss():
    frame = synthetic_splits(n=150)["train"]
    arrays = split_arrays(frame.assign(**{physics_column(s): 0.0 for s in SENSORS}))
    data = WindowDataset(arrays, length=60, stride=50, burn_in=10)
    scored = np.zeros(len(frame))
    for i, (first, _, _) in enumerate(data.windows):
        item = data[i]
        rows = np.arange(first, first + 60)
        scored[rows[item["valid"].numpy() > 0]] += 1
        assert item["x"].shape == (60, len(FEATURES)) == (60, 12)
        assert not item["healthy"][item["valid"] == 0].any()
    assert (scored > 0).all()
    first = data[0]  # starts 10 rows before the recording: those repeat its first sample
    assert torch.equal(first["x"][0], first["x"][10])
    faulty = np.flatnonzero(~arrays.healthy)
    in_window = [i for i, (f, _, _) in enumerate(data.windows) if f <= faulty[0] < f + 60]
    assert data[in_window[0]]["healthy"][faulty[0] - data.windows[in_window[0]][0]] == 0


# ---------------------------------------------------------------- training


@pytest.mark.parametrize("variant", VARIANTS)
def test_each_variant_builds_and_trains_one_fast_dev_run_step(rig, tmp_path, variant):
    params = tiny(variant=variant)
    frames = {s: load_split(rig["data"], rig["physics"], s, rig["scaler"]) for s in ("train", "val")}
    table = gain_table(rig["model"], rig["scaler"])
    module = PredictorModule(params, table.to_dict())
    trainer = build_trainer(params, tmp_path, fast_dev_run=True)
    trainer.fit(module, PredictorDataModule(frames["train"], frames["val"], params.window))
    assert trainer.global_step == 1
    metrics = trainer.callback_metrics
    assert {"train/loss", "train/mse", "train/phy", "val/rmse", "val/loss"} <= set(metrics)
    if resolve(params).mono:
        assert {"train/mono", "train/lambda"} <= set(metrics)
    assert module.predictor.net.layers[0].__class__.__name__ == (
        "Linear" if variant == "pgnn_dnn" else "LSTM"
    )


class StepRecorder(Logger):
    """Remembers the steps it was given metrics at."""

    def __init__(self):
        super().__init__()
        self.steps: list[int] = []

    name, version = "recorder", 0

    def log_metrics(self, metrics, step=None):
        self.steps.append(step)

    def log_hyperparams(self, params, *args, **kwargs):
        pass


def test_training_resumes_from_the_last_checkpoint_kept_outside_the_model_folder(rig, tmp_path):
    train(rig, tmp_path, tiny(steps=4, trainer={"log_every_n_steps": 1}))
    last = tmp_path / "checkpoints" / "last.ckpt"
    assert sorted(md5s(tmp_path / "model")) == [HPARAMS, WEIGHTS]
    assert PredictorModule.load_from_checkpoint(last).params == tiny(
        steps=4, trainer={"log_every_n_steps": 1}
    )
    recorder = StepRecorder()
    metrics = train(
        rig, tmp_path, tiny(steps=6, trainer={"log_every_n_steps": 1}), loggers=[recorder], resume=True
    )
    assert metrics["steps"] == 6
    assert min(recorder.steps) >= 4  # continued, not restarted


def test_one_seed_gives_identical_metrics_and_bytes_in_any_folder_and_the_saved_model_predicts_the_same(
    rig, tmp_path
):
    runs = [train(rig, tmp_path / name, tiny(seed=3)) for name in ("a", "b")]
    strip = [{k: v for k, v in run.items() if k not in TIMINGS} for run in runs]
    assert strip[0] == strip[1]
    assert md5s(tmp_path / "a" / "model") == md5s(tmp_path / "b" / "model")  # what DVC hashes
    assert {"test/rmse_true_norm", "test/rmse_N1", "test/mono_violation_pct", *TIMINGS} <= set(runs[0])
    other = train(rig, tmp_path / "c", tiny(seed=4))
    assert other["val/rmse_norm"] != runs[0]["val/rmse_norm"]

    module = load_predictor(tmp_path / "a" / "model" / WEIGHTS, tmp_path / "a" / "model" / HPARAMS)
    assert module.params == tiny(seed=3)
    frame = load_split(rig["data"], rig["physics"], "val", rig["scaler"])
    p = tiny().predict
    predictions = predict_recordings(module, frame, p.chunk, p.warmup, p.batch_chunks)
    assert rmse_metrics(frame, predictions, rig["scaler"], "val")["val/rmse_norm"] == pytest.approx(
        runs[0]["val/rmse_norm"], rel=1e-6
    )


def test_validation_runs_before_the_first_step_and_selection_can_keep_the_physics_model(rig, tmp_path):
    recorder = StepRecorder()
    metrics = train(rig, tmp_path / "a", tiny(steps=2, val_every=1), loggers=[recorder])
    assert recorder.steps[0] == 0 and metrics["val/rmse_initial"] > 0
    # A step far too large ruins the correction: the untrained residual PGNN, the physics model, is kept.
    ruined = train(rig, tmp_path / "b", tiny(steps=2, val_every=1, optimiser={"lr": 50.0}))
    assert ruined["kept_initial"] == 1.0 and ruined["val/rmse_best"] == ruined["val/rmse_initial"]
    module = load_predictor(tmp_path / "b" / "model" / WEIGHTS, tmp_path / "b" / "model" / HPARAMS)
    x = probe_inputs()
    # what was kept is the physics model on the recording's day, or alone where that was no better
    assert torch.equal(module(x), x[..., :6] + module.day(x))
    assert ruined["val/rmse_initial"] == min(ruined["val/rmse_initial"], ruined["val/rmse_physics"])
    assert torch.any(module.day.coef != 0) == (ruined["day_kept"] == 1.0)


def test_the_label_free_terms_see_the_whole_training_split_beside_a_capped_supervised_set(rig):
    full = load_split(rig["data"], rig["physics"], "train", rig["scaler"])
    capped = training_subset(full, 120, 2)
    val = load_split(rig["data"], rig["physics"], "val", rig["scaler"])
    window = tiny().window
    data = PredictorDataModule(capped, val, window, free=full)
    data.setup()
    supervised = WindowDataset(split_arrays(capped), window.length, window.stride, window.burn_in)
    free = WindowDataset(split_arrays(full), window.length, window.stride, window.burn_in)
    assert len(data.train_set) == len(free) > len(supervised)
    items = [data.train_set[i] for i in range(len(data.train_set))]
    assert all(item["healthy"][item["valid"] > 0].all() for item in items)  # supervised: healthy only
    assert any((item["free"]["healthy"][item["free"]["valid"] > 0] == 0).any() for item in items)  # faults
    assert {round(float(item["free"]["x"][20, 6]), 4) for item in items} > {
        round(float(item["x"][20, 6]), 4) for item in items
    }  # inputs the capped set never holds
    table = gain_table(rig["model"], rig["scaler"])
    params = tiny()
    module = PredictorModule(params, table.to_dict(), data.envelope(params.loss.labels))
    batch = torch.utils.data.default_collate(items[:4])
    _, terms, _ = module.loss_terms(batch, with_mono=True)
    assert {"phy", "mono"} <= set(terms)
    # The envelope is the capped set's: free samples beyond it are held to the physics, if unlabelled.
    outside = data.envelope(params.loss.labels).outside(torch.from_numpy(split_arrays(full).x))
    assert 0 < outside.mean() < 1


def test_the_independent_probe_uses_other_windows_and_another_probe(rig, tmp_path):
    frame = load_split(rig["data"], rig["physics"], "val", rig["scaler"])
    arrays, w = split_arrays(frame), tiny().window
    metric, check = (
        probe_batch(arrays, w.length, w.burn_in, 8),
        probe_batch(arrays, w.length, w.burn_in, 8, offset=30),
    )
    assert not torch.equal(metric["x"], check["x"])
    m = PredictorParams().mono
    assert (m.check_levels, m.check_span) != (m.levels, m.span)
    metrics = train(rig, tmp_path, tiny(variant="pgnn_lstm_paper"))
    for key in ("mono_violation_pct", "mono_violation_pct_check", "mono_violation_pct_check_trained_priors"):
        assert f"test/{key}" in metrics, key


def test_the_monotonicity_penalty_lowers_violations_where_the_data_alone_breaks_the_prior():
    """N1 = u + 0.5 sin(3u) falls with the fuel input in places: fitted by MSE alone, the network breaks
    the prior; with R_mono it breaks it less."""
    u = torch.linspace(-1.5, 1.5, 400).reshape(20, 20, 1)
    x = torch.zeros(20, 20, len(FEATURES))
    x[..., 6:7] = u
    y = torch.zeros(20, 20, 6)
    y[..., :1] = u + 0.5 * torch.sin(3 * u)
    gains, offsets, weight = torch.zeros(20, 6, 4), level_offsets(3, 0.1), torch.ones(20, 20)
    priors = [("N1", "LM", 1)]

    def fitted(lam: float) -> float:
        torch.manual_seed(0)
        net = torch.nn.Sequential(torch.nn.Linear(len(FEATURES), 32), torch.nn.Tanh(), torch.nn.Linear(32, 6))
        optimiser = torch.optim.Adam(net.parameters(), lr=0.02)
        for _ in range(600):
            optimiser.zero_grad()
            loss = ((net(x) - y) ** 2).mean() + lam * monotonicity_penalty(
                net, x, gains, priors, offsets, weight
            )
            loss.backward()
            optimiser.step()
        return inconsistency(net, x, gains, priors, offsets, weight)["mono_violation_pct"]

    without, with_penalty = fitted(0.0), fitted(10.0)
    assert without > 10.0
    assert with_penalty < 0.5 * without


def test_a_predictor_saved_before_the_day_correction_still_loads_and_predicts_as_it_did(rig, tmp_path):
    train(rig, tmp_path, tiny(steps=2))
    weights, hparams = tmp_path / "model" / WEIGHTS, tmp_path / "model" / HPARAMS
    current = load_predictor(weights, hparams)
    state = {k: v for k, v in torch.load(weights, weights_only=True).items() if k != "day.coef"}
    torch.save(state, tmp_path / "dayless.pt")
    (tmp_path / "dayless.json").write_text(
        json.dumps(json.loads(hparams.read_text()) | {"format": "aerofdi-predictor/3"})
    )
    old = load_predictor(tmp_path / "dayless.pt", tmp_path / "dayless.json")
    x = probe_inputs()
    assert torch.all(old.day.coef == 0)
    with torch.no_grad():
        assert torch.allclose(old(x), current(x) - current.day(x), atol=1e-6)
    with pytest.raises(PredictorFileError, match="does not fit the network"):  # format 4 needs its own
        load_predictor(tmp_path / "dayless.pt", hparams)


def test_a_corrupt_old_or_mismatched_model_file_is_a_clear_error_naming_it(rig, tmp_path):
    train(rig, tmp_path, tiny(steps=2))
    weights, hparams = tmp_path / "model" / WEIGHTS, tmp_path / "model" / HPARAMS
    saved = json.loads(hparams.read_text())
    wide = saved["params"] | {"network": {"hidden": [32, 8], "dropout": [0.0, 0.0], "fc": 8}}
    for name, content, error in [
        ("wide.json", saved | {"params": wide}, "does not fit the network described by .*wide.json"),
        (
            "old.json",
            {"format": "aerofdi-predictor/1", "hidden": [16, 8]},
            "old.json: format is 'aerofdi-predictor/1'",
        ),
        (  # ten features: before T2 and P2
            "ten.json",
            saved | {"format": "aerofdi-predictor/2"},
            "ten.json: format is 'aerofdi-predictor/2', expected 'aerofdi-predictor/4' .*ambient inputs T2 and P2",
        ),
        ("misspelt.json", saved | {"params": {"stepz": 3}}, "misspelt.json: hyperparameters do not build"),
    ]:
        (tmp_path / name).write_text(json.dumps(content))
        with pytest.raises(PredictorFileError, match=error):
            load_predictor(weights, tmp_path / name)
    (tmp_path / "broken.pt").write_bytes(weights.read_bytes()[:100])
    with pytest.raises(PredictorFileError, match="broken.pt: not a readable state_dict"):
        load_predictor(tmp_path / "broken.pt", hparams)


DDP_SCRIPT = """
import json, sys
from pathlib import Path
from aerofdi.data.normalise import Scaler
from aerofdi.physics.model_file import load_linear_model
from aerofdi.predictor.params import PredictorParams
from aerofdi.predictor.train import train_predictor

root = Path(sys.argv[1])
params = PredictorParams.model_validate(json.loads((root / "params.json").read_text()))
scaler = Scaler.from_json(root / "scaler.json")
metrics = train_predictor(params, root / "processed", root / "physics", scaler,
                          load_linear_model(root / "model.yaml"), root / "out", root / "checkpoints")
if metrics:  # global rank 0 only
    (root / "metrics.json").write_text(json.dumps(metrics))
"""


@pytest.mark.slow
def test_ddp_on_two_cpu_processes(rig, tmp_path):
    from aerofdi.physics.model_file import save_linear_model

    for name in ("processed", "physics"):
        os.symlink(rig[{"processed": "data", "physics": "physics"}[name]], tmp_path / name)
    (tmp_path / "scaler.json").write_text(rig["scaler"].to_json())
    save_linear_model(rig["model"], tmp_path / "model.yaml")
    params = tiny(trainer={"strategy": "ddp", "devices": 2, "accelerator": "cpu", "threads": 1})
    (tmp_path / "params.json").write_text(params.model_dump_json())
    (tmp_path / "ddp.py").write_text(textwrap.dedent(DDP_SCRIPT))
    result = subprocess.run(
        [sys.executable, "ddp.py", str(tmp_path)], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr[-3000:]
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["steps"] == 4 and np.isfinite(metrics["test/rmse_norm"])


# ---------------------------------------------------------------- prediction


def test_whole_recording_prediction_covers_every_sample_once_and_chunks_match_one_pass(rig):
    module = PredictorModule(tiny(), gain_table(rig["model"], rig["scaler"]).to_dict())
    frame = load_split(rig["data"], rig["physics"], "test", rig["scaler"])
    predictions = predict_recordings(module, frame, chunk=70, warmup=60, batch_chunks=3)
    assert len(predictions) == len(frame) and predictions[PREDICTIONS].notna().all().all()
    assert (predictions["recording"].to_numpy() == frame["recording"].to_numpy()).all()
    arrays = split_arrays(frame)
    one_pass = predict_features(module, arrays.x, arrays.bounds, chunk=10_000, warmup=60)
    np.testing.assert_allclose(predictions[PREDICTIONS].to_numpy(), one_pass, atol=1e-4)
    s = rig["scaler"]
    physical = s.to_physical(predictions)
    np.testing.assert_allclose(physical["pred_N1"], predictions["pred_N1"] * s.std["N1"] + s.mean["N1"])
    np.testing.assert_allclose(s.transform(physical)[PREDICTIONS], predictions[PREDICTIONS], atol=1e-12)


def test_rmse_is_zero_against_the_truth_for_a_perfect_prediction(rig):
    frame = load_split(rig["data"], rig["physics"], "val", rig["scaler"])
    perfect = pd.DataFrame({p: frame[true_column(s)] for p, s in zip(PREDICTIONS, SENSORS)})
    metrics = rmse_metrics(frame, perfect, rig["scaler"], "val")
    assert metrics["val/rmse_true_norm"] == 0.0
    assert metrics["val/rmse_N1"] == pytest.approx(metrics["val/rmse_norm_N1"] * rig["scaler"].std["N1"])
    assert 0 < metrics["val/rmse_norm_N1"] < 0.1  # only the noise: the short circuit is not scored


def test_the_physics_reference_is_the_linear_models_rmse_against_the_truth_on_the_same_samples():
    n = 8
    frame = pd.DataFrame({"recording": "r", "time": np.arange(n) * DT})
    for j, s in enumerate(SENSORS):
        frame[s] = frame[true_column(s)] = np.linspace(-1, 1, n) * (j + 1)
        frame[physics_column(s)] = frame[true_column(s)] + np.arange(n) * 0.1 * (
            j + 1
        )  # off by 0.1 j per row
        frame[fault_column(s)] = NORMAL
    frame.loc[5:, fault_column("P6")] = "bias"  # rows 5..7 are not healthy
    unit = Scaler(mean=dict.fromkeys(SENSORS, 0.0), std=dict.fromkeys(SENSORS, 1.0))
    metrics = physics_rmse_metrics({"test": frame, "val": frame.iloc[:0]}, unit)
    error = np.arange(n)[:, None] * 0.1 * np.arange(1, 7)[None]  # truth - physics, every sensor
    rmse = lambda rows: np.mean(np.sqrt(np.mean(error[rows] ** 2, axis=0)))  # noqa: E731
    assert metrics["test/rmse_true_norm"] == pytest.approx(rmse(slice(None)))
    assert metrics["test/rmse_true_norm_healthy"] == pytest.approx(rmse(slice(0, 5)))
    assert not any(k.startswith("val/") for k in metrics)  # an empty split has none


# ---------------------------------------------------------------- the comparison study


def test_training_subset_keeps_fault_free_stretches_of_different_recordings(rig):
    frame = load_split(rig["data"], rig["physics"], "train", rig["scaler"])
    subset = training_subset(frame, 600, 3)
    assert len(subset) == 600 and healthy_mask(subset).all()
    stretches = subset.groupby("recording")["time"]
    assert stretches.ngroups == 3  # one stretch per recording
    assert (stretches.apply(lambda t: np.allclose(np.diff(t), DT))).all()  # each contiguous
    recordings = frame["recording"].nunique()
    wider = training_subset(frame, 1200, 2)  # 600 in a row: no 400-sample recording has them
    assert len(wider) == 1200 and healthy_mask(wider).all()
    assert wider.groupby("recording").ngroups == 3  # the fewest stretches that fit: 3 of 400
    with pytest.raises(ValueError, match="too few fault-free samples in a row"):
        training_subset(frame, 400 * recordings + 1, 2)  # more than every recording holds


def pipeline_workspace(rig: dict, root: Path, monkeypatch, params: PredictorParams) -> None:
    """`root` as the stages see the repository, and the working directory: the rig's inputs where they
    read them, params.yaml with `params`' sizes."""
    import yaml

    from aerofdi.physics.model_file import save_linear_model

    for name, folder in (("processed", rig["data"]), ("physics", rig["physics"])):
        (root / "data" / name).mkdir(parents=True)
        for f in folder.glob("*.parquet"):
            (root / "data" / name / f.name).write_bytes(f.read_bytes())
    (root / "models").mkdir()
    (root / "models" / "scaler.json").write_text(rig["scaler"].to_json())
    save_linear_model(rig["model"], root / "models" / "linear_model.yaml")
    raw = yaml.safe_load((Path(__file__).resolve().parents[1] / "params.yaml").read_text())
    sizes = {"steps", "val_every", "network", "window", "mono", "predict"}
    raw["predictor"] |= json.loads(params.model_dump_json(include=sizes))
    (root / "params.yaml").write_text(yaml.safe_dump(raw))
    monkeypatch.chdir(root)


@pytest.mark.usefixtures("mlflow_store")
def test_a_fresh_run_of_the_stage_writes_the_same_bytes_and_times_only_to_mlflow(rig, tmp_path, monkeypatch):
    import mlflow

    from aerofdi import paths
    from aerofdi.stages import train_predictor as stage
    from aerofdi.tracking import input_md5

    pipeline_workspace(rig, tmp_path, monkeypatch, tiny())
    outputs = [paths.PREDICTOR, paths.METRICS / "predictor.json", stage.FIGURES]  # what dvc.yaml hashes
    digests = []
    for _ in range(2):  # each through a temporary folder of another random name
        stage.main()
        digests.append(input_md5(*outputs))
    assert digests[0] == digests[1]
    published = json.loads((paths.METRICS / "predictor.json").read_text())
    assert not set(published) & {f"pgnn/{t}" for t in TIMINGS}
    frames = {s: load_split(paths.PROCESSED, paths.PHYSICS, s, rig["scaler"]) for s in ("val", "test")}
    reference = physics_rmse_metrics(frames, rig["scaler"])
    for split in ("val", "test"):  # the linear model beside the predictor, on the same samples
        for name in ("rmse_true_norm_healthy", "rmse_true_norm"):
            assert {f"pgnn/{split}/{name}", f"physics/{split}/{name}"} <= set(published)
            assert published[f"physics/{split}/{name}"] == pytest.approx(reference[f"{split}/{name}"])
    stage_runs = mlflow.search_runs(
        search_all_experiments=True,
        filter_string="tags.`aerofdi.stage` = 'train_predictor'",
        output_format="list",
    )
    assert len(stage_runs) == 2 and all(r.data.metrics["pgnn/train_time_s"] > 0 for r in stage_runs)
