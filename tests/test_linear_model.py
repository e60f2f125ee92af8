"""The linear engine model: its file contract, discretisation, steady state and simulation."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
import yaml

from aerofdi.channels import INPUTS, SAMPLE_RATE_HZ, SENSORS
from aerofdi.physics.linear_model import (
    POINT_KEYS,
    LinearEngineModel,
    LinearModelError,
    OperatingPoint,
    discretise,
    steady_state_gain,
    to_control,
)
from aerofdi.physics.model_file import load_linear_model, save_linear_model
from aerofdi.physics.simulation import simulate, simulate_batch, simulate_from

DT = 1.0 / SAMPLE_RATE_HZ
U0 = np.array([10.0, 440.0, -10.0, -15.0])
Y0 = np.array([8000.0, 11000.0, 900.0, 150.0, 380.0, 120.0])
STATES = ("n_lp", "n_hp", "p_comb", "t_metal")


def random_point(seed: int = 0, shift: float = 0.0) -> OperatingPoint:
    """A stable 4-state continuous point: eigenvalues -0.5, -8 and -2 +- 3j, realistic units."""
    rng = np.random.default_rng(seed)
    modal = np.array([[-0.5, 0, 0, 0], [0, -8.0, 0, 0], [0, 0, -2.0, 3.0], [0, 0, -3.0, -2.0]])
    t = np.eye(4) + 0.3 * rng.standard_normal((4, 4))
    out_scale = 0.01 * Y0[:, None]
    return OperatingPoint(
        u0=U0 + shift * np.array([2.0, 5.0, 1.0, 1.0]),
        y0=Y0 * (1 + 0.1 * shift),
        x0=rng.standard_normal(4) + 3.0 * shift,
        A=t @ modal @ np.linalg.inv(t),
        B=rng.standard_normal((4, 4)),
        C=out_scale * rng.standard_normal((6, 4)),
        D=0.01 * out_scale * rng.standard_normal((6, 4)),
    )


def single_model() -> LinearEngineModel:
    return LinearEngineModel((random_point(),), dt=0.0, states=STATES)


def scheduled_model(schedule: str = "LM") -> LinearEngineModel:
    points = tuple(random_point(seed, shift) for seed, shift in ((1, 0.0), (2, 1.0), (3, 2.0)))
    return LinearEngineModel(points, dt=0.0, states=STATES, schedule=schedule)


def random_inputs(t: int, seed: int = 5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    steps = np.repeat(rng.uniform(-1, 1, (t // 50 + 1, 4)), 50, axis=0)[:t]
    return U0 + steps + 0.1 * rng.standard_normal((t, 4))


def plain_recursion(point: OperatingPoint, u: np.ndarray, x_init: np.ndarray) -> np.ndarray:
    x, y = x_init.copy(), []
    for uk in u:
        y.append(point.y0 + point.C @ (x - point.x0) + point.D @ (uk - point.u0))
        x = point.x0 + point.A @ (x - point.x0) + point.B @ (uk - point.u0)
    return np.array(y)


def steady_output(point: OperatingPoint, u: np.ndarray) -> np.ndarray:
    return point.y0 + steady_state_gain(point, 0.0) @ (u - point.u0)


def write_yaml(path, doc: dict):
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def model_doc(model: LinearEngineModel, tmp_path) -> dict:
    save_linear_model(model, tmp_path / "ref.yaml")
    return yaml.safe_load((tmp_path / "ref.yaml").read_text())


# ---------------------------------------------------------------- the file


@pytest.mark.parametrize("make", [single_model, scheduled_model])
def test_yaml_round_trip_is_exact(make, tmp_path):
    model = make()
    save_linear_model(model, tmp_path / "model.yaml")
    assert load_linear_model(tmp_path / "model.yaml") == model
    assert [p.name for p in tmp_path.iterdir()] == ["model.yaml"]  # no temp file left behind


HAND_WRITTEN = """
format: aerofdi-linear-model/1
dt: 0.0
inputs: [LM, D8, A1, A2]
outputs: [N1, N2, P31, P6, T25, PH]
states: [n_lp]
u0: {LM: 10, D8: 440, A1: -10, A2: -15}
y0: {N1: 8000, N2: 11000, P31: 900, P6: 150, T25: 380, PH: 120}
x0: [0]
A: [[-2]]
B: [[1e-3, 0, 0, 0]]
C: [[4e5], [5e5], [2e4], [3e3], [1e4], [2e3]]
D: [[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]
"""


def test_hand_written_file_with_integers_and_bare_exponents_loads(tmp_path):
    (tmp_path / "engine.yaml").write_text(HAND_WRITTEN)
    model = load_linear_model(tmp_path / "engine.yaml")
    gain = steady_state_gain(model.points[0], model.dt)
    np.testing.assert_allclose(
        gain[:, 0], [200.0, 250.0, 10.0, 1.5, 5.0, 1.0]
    )  # rpm or kPa or K per mm of LM
    assert model.states == ("n_lp",) and model.schedule is None


def test_file_inputs_and_outputs_in_any_order_with_extras_map_to_channel_order(tmp_path):
    model = single_model()
    doc = model_doc(model, tmp_path)
    in_order, out_order = [2, 0, 3, 1], [5, 3, 1, 0, 4, 2]
    extra_col, extra_row = np.ones((4, 1)), np.ones((1, 4))
    doc["inputs"] = [INPUTS[i] for i in in_order] + ["WF"]
    doc["outputs"] = ["T3"] + [SENSORS[i] for i in out_order]
    doc["u0"]["WF"] = 1.0
    doc["B"] = np.hstack([model.points[0].B[:, in_order], extra_col]).tolist()
    doc["C"] = np.vstack([extra_row, model.points[0].C[out_order]]).tolist()
    d = model.points[0].D[np.ix_(out_order, in_order)]
    doc["D"] = np.pad(d, ((1, 0), (0, 1)), constant_values=7.0).tolist()
    assert load_linear_model(write_yaml(tmp_path / "shuffled.yaml", doc)) == model


def test_missing_channel_is_an_error_naming_it(tmp_path):
    doc = model_doc(single_model(), tmp_path)
    doc["outputs"] = [s for s in SENSORS if s != "P6"]
    with pytest.raises(LinearModelError, match=r"bad\.yaml: outputs: missing \['P6'\]"):
        load_linear_model(write_yaml(tmp_path / "bad.yaml", doc))


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda d: d.update(format="aerofdi-linear-model/0"), "format"),
        (lambda d: d["A"].pop(), "A"),
        (lambda d: d["C"][2].append(1.0), "C"),
        (lambda d: d.pop("D"), "D"),
        (lambda d: d["y0"].update(N2=float("nan")), "y0.N2"),
        (lambda d: d["B"][0].__setitem__(0, float("inf")), "B"),
        (lambda d: d.update(dt=-0.1), "dt"),
        (lambda d: d.update(x0_typo=[1.0]), "x0_typo"),
    ],
)
def test_malformed_file_is_an_error_naming_file_and_key(edit, key, tmp_path):
    doc = model_doc(single_model(), tmp_path)
    edit(doc)
    with pytest.raises(LinearModelError, match=rf"bad\.yaml: {key}:"):
        load_linear_model(write_yaml(tmp_path / "bad.yaml", doc))


@pytest.mark.parametrize("schedule", ["N1", "WF", None])
def test_schedule_must_name_an_input_or_state_not_a_sensor(schedule, tmp_path):
    doc = model_doc(scheduled_model(), tmp_path)
    doc["schedule"] = schedule
    with pytest.raises(LinearModelError, match=r"bad\.yaml: schedule:"):
        load_linear_model(write_yaml(tmp_path / "bad.yaml", doc))


def test_points_out_of_schedule_order_are_refused(tmp_path):
    doc = model_doc(scheduled_model(), tmp_path)
    doc["points"] = doc["points"][::-1]
    message = r"bad\.yaml: points: not strictly increasing in schedule 'LM'"
    with pytest.raises(LinearModelError, match=message):
        load_linear_model(write_yaml(tmp_path / "bad.yaml", doc))


def test_malformed_point_names_its_index(tmp_path):
    doc = model_doc(scheduled_model(), tmp_path)
    doc["points"][1]["x0"] = [1.0, 2.0]
    with pytest.raises(LinearModelError, match=r"bad\.yaml: points\[1\]: A:"):
        load_linear_model(write_yaml(tmp_path / "bad.yaml", doc))


# ---------------------------------------------------------------- the system


def test_zoh_discretisation_matches_python_control():
    point = random_point()
    ref = control.c2d(control.ss(point.A, point.B, point.C, point.D), DT, method="zoh")
    got = discretise(single_model(), DT).points[0]
    np.testing.assert_allclose(got.A, ref.A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(got.B, ref.B, rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(got.C, point.C)


def test_discrete_model_refuses_another_sample_time():
    model = discretise(single_model(), DT)
    assert discretise(model, DT) is model
    with pytest.raises(LinearModelError, match="dt"):
        discretise(model, 2 * DT)


def test_continuous_and_discrete_steady_state_gains_agree():
    point = random_point()
    g = steady_state_gain(point, 0.0)
    np.testing.assert_allclose(steady_state_gain(discretise(single_model(), DT).points[0], DT), g, rtol=1e-9)
    np.testing.assert_allclose(control.dcgain(to_control(point, 0.0)), g, rtol=1e-9)


def test_step_response_converges_to_steady_state_gain():
    point = random_point()
    du = np.array([0.5, -2.0, 1.0, 0.3])
    u = np.tile(U0, (2400, 1))
    u[40:] += du
    y = simulate(single_model(), u, DT)
    np.testing.assert_array_equal(y[:40], np.tile(Y0, (40, 1)))
    np.testing.assert_allclose(y[-1], Y0 + steady_state_gain(point, 0.0) @ du, rtol=1e-12)


def test_constant_input_stays_at_its_equilibrium():
    u = np.tile(U0 + np.array([0.7, -3.0, 2.0, -1.0]), (4000, 1))
    y = simulate(single_model(), u, DT)
    np.testing.assert_allclose(y, np.tile(y[0], (4000, 1)), rtol=0, atol=1e-12 * Y0.max())
    np.testing.assert_allclose(y[0], steady_output(random_point(), u[0]), rtol=1e-11)


def test_modal_simulation_equals_plain_recursion():
    model = single_model()
    point = discretise(model, DT).points[0]
    u = random_inputs(3000)
    equilibrium = point.x0 + np.linalg.solve(np.eye(4) - point.A, point.B @ (u[0] - U0))
    x_init = point.x0 + np.array([1.0, -2.0, 0.5, 3.0])
    for x_start, kwargs in [(equilibrium, {}), (x_init, {"x_init": x_init})]:
        y = simulate(model, u, DT, **kwargs)
        ref = plain_recursion(point, u, x_start)
        np.testing.assert_allclose(y - Y0, ref - Y0, rtol=0, atol=1e-9 * np.abs(ref - Y0).max())


def test_defective_system_falls_back_to_the_recursion():
    jordan = np.array([[-1.0, 1, 0, 0], [0, -1.0, 1, 0], [0, 0, -1.0, 0], [0, 0, 0, -3.0]])
    point = dataclasses.replace(random_point(), A=jordan)
    model = LinearEngineModel((point,), dt=0.0)
    u = random_inputs(500)
    ref = plain_recursion(discretise(model, DT).points[0], u, point.x0 + 0.1)
    np.testing.assert_allclose(simulate(model, u, DT, x_init=point.x0 + 0.1), ref, rtol=1e-12)


def test_batch_simulation_equals_one_recording_at_a_time():
    u = np.stack([random_inputs(400, seed) for seed in range(3)])
    got = simulate_batch(single_model(), u, DT)
    for r in range(3):
        np.testing.assert_array_equal(got[r], simulate(single_model(), u[r], DT))


def jordan_model() -> LinearEngineModel:
    """A defective A (a Jordan block): simulated by the plain recursion, not the modal form."""
    jordan = np.array([[-1.0, 1, 0, 0], [0, -1.0, 1, 0], [0, 0, -1.0, 0], [0, 0, 0, -3.0]])
    return LinearEngineModel((dataclasses.replace(random_point(), A=jordan),), dt=0.0)


@pytest.mark.parametrize(
    "make",
    [single_model, jordan_model, scheduled_model, lambda: scheduled_model("n_hp")],
    ids=["single_point", "defective", "input_scheduled", "state_scheduled"],
)
def test_a_recording_simulated_in_pieces_from_each_end_state_equals_it_simulated_whole(make):
    model = make()
    u = random_inputs(3000) + [1.0, 0, 0, 0]  # across the scheduled model's points
    whole, whole_end = simulate_from(model, u, DT)
    pieces, state = [], None
    for first, last in [(0, 1), (1, 41), (41, 1700), (1700, 1700), (1700, 3000)]:  # one sample, none
        y, state = simulate_from(model, u[first:last], DT, state)
        pieces.append(y)
    scale = np.abs(whole - whole[0]).max()
    np.testing.assert_allclose(np.concatenate(pieces), whole, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(state, whole_end, rtol=1e-9)


# ---------------------------------------------------------------- scheduling


def same_system_elsewhere(point: OperatingPoint, du: np.ndarray) -> OperatingPoint:
    """The same linear system, linearised about another point of its own equilibrium line."""
    dx = -np.linalg.solve(point.A, point.B @ du)
    u0 = point.u0 + du
    return dataclasses.replace(point, u0=u0, x0=point.x0 + dx, y0=steady_output(point, u0))


@pytest.mark.parametrize("schedule", ["LM", "n_hp"])
def test_two_points_of_one_system_equal_the_single_point_model(schedule):
    point = random_point()
    du = np.array([3.0, 1.0, -2.0, 0.5])
    other = same_system_elsewhere(point, du if schedule == "LM" else -du)
    ordered = sorted([point, other], key=lambda p: p.u0[0] if schedule == "LM" else p.x0[1])
    model = LinearEngineModel(tuple(ordered), dt=0.0, states=STATES, schedule=schedule)
    u = random_inputs(1500)
    ref = simulate(single_model(), u, DT)
    np.testing.assert_allclose(simulate(model, u, DT) - Y0, ref - Y0, atol=1e-9 * np.abs(ref - Y0).max())


def test_input_scheduled_batch_equals_a_per_sample_blend_and_recursion():
    model = scheduled_model()
    points = discretise(model, DT).points
    values = np.array([q.u0[0] for q in points])
    u = np.stack(
        [random_inputs(5003, seed) + [1.0, 0, 0, 0] for seed in (6, 7)]
    )  # LM across all three points
    x_init = np.stack([points[0].x0 + 0.5, points[1].x0 - 0.3])
    got = simulate_batch(model, u, DT, x_init)
    for r in range(2):
        x, ref = x_init[r].copy(), []
        for uk in u[r]:
            i = int(np.clip(np.searchsorted(values, uk[0], side="right") - 1, 0, len(values) - 2))
            w = float(np.clip((uk[0] - values[i]) / (values[i + 1] - values[i]), 0, 1))
            q = OperatingPoint(
                *((1 - w) * getattr(points[i], k) + w * getattr(points[i + 1], k) for k in POINT_KEYS)
            )
            ref.append(q.y0 + q.C @ (x - q.x0) + q.D @ (uk - q.u0))
            x = q.x0 + q.A @ (x - q.x0) + q.B @ (uk - q.u0)
        ref = np.array(ref)
        np.testing.assert_allclose(got[r], ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_scheduled_model_at_a_points_value_settles_to_that_points_steady_state():
    model = scheduled_model()
    middle = model.points[1]
    u = np.tile(model.points[0].u0, (2400, 1))
    u[200:] = middle.u0 + np.array([0.0, 3.0, -1.0, 0.5])  # LM at the middle point's value
    y = simulate(model, u, DT)
    np.testing.assert_allclose(y[0], steady_output(model.points[0], u[0]), rtol=1e-12)
    np.testing.assert_allclose(y[-1], steady_output(middle, u[-1]), rtol=1e-12)


def test_scheduled_model_between_points_blends_every_discrete_matrix_and_operating_point():
    model = scheduled_model()
    a, b = discretise(model, DT).points[:2]
    w = 0.25  # LM 10.5, between the points at LM 10 and 12
    blend = OperatingPoint(*((1 - w) * getattr(a, k) + w * getattr(b, k) for k in POINT_KEYS))
    u = np.tile(blend.u0 + np.array([0.0, -2.0, 1.0, 1.0]), (300, 1))
    y = simulate(model, u, DT)
    np.testing.assert_allclose(y, simulate(LinearEngineModel((blend,), dt=DT), u, DT), rtol=1e-12)
    steady = blend.y0 + steady_state_gain(blend, DT) @ (u[-1] - blend.u0)
    np.testing.assert_allclose(y[-1], steady, rtol=1e-12)


@pytest.mark.parametrize(("end", "lm_offset"), [(0, -4.0), (-1, 5.0)])
def test_scheduled_model_clamps_to_the_end_point_outside_its_span(end, lm_offset):
    model = scheduled_model()
    point = model.points[end]
    u = np.tile(point.u0 + np.array([lm_offset, 1.0, 0.0, -1.0]), (10, 1))
    expected = np.tile(steady_output(point, u[0]), (10, 1))
    np.testing.assert_allclose(simulate(model, u, DT), expected, rtol=1e-12)


def test_state_scheduled_model_starts_at_its_blended_equilibrium():
    low = random_point()
    col = int(np.argmax(-np.linalg.solve(low.A, low.B[:, 0])))  # the state that rises most with LM
    high = same_system_elsewhere(low, np.array([2.0, 0, 0, 0]))
    high = dataclasses.replace(high, y0=1.01 * high.y0, C=2 * high.C, D=-high.D)  # other outputs, same states
    model = LinearEngineModel((low, high), dt=0.0, states=STATES, schedule=STATES[col])
    u = np.tile(low.u0 + np.array([0.5, 0, 0, 0]), (400, 1))  # a quarter of the way from low to high
    y = simulate(model, u, DT)
    np.testing.assert_allclose(y, np.tile(0.75 * low.y0 + 0.25 * high.y0, (400, 1)), rtol=1e-11)
