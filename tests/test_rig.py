"""The virtual rig: thermodynamic trends, closed-loop behaviour, fault signatures and linearisation."""

from __future__ import annotations

import control
import numpy as np
import pytest

from aerofdi.channels import NORMAL, SENSORS
from aerofdi.physics.linear_model import discretise, steady_state_gain
from aerofdi.physics.simulation import simulate
from aerofdi.physics.virtual import linearise_rig, virtual_linear_model
from aerofdi.rig import engine
from aerofdi.rig.faults import FaultEvent, fault_overlay, inject
from aerofdi.rig.linearise import jacobians, operating_point
from aerofdi.rig.scenario import plan_scenario, simulate_scenario
from aerofdi.rig.simulate import simulate_batch
from aerofdi.rig.throttle import pla_profile

DT = 0.025
VANES = (-8.0, -15.0)


def steady(lm: float, d8: float) -> np.ndarray:
    """True outputs of the engine at rest for fixed actuators."""
    u = np.array([lm, d8, *VANES])
    op = control.find_operating_point(engine.engine_system(), [9000, 12000, 800, 220], u)
    return engine.outputs(np.asarray(op.states), u)


@pytest.fixture(scope="module")
def grid():
    fuel = np.linspace(9.0, 19.0, 6)
    nozzle = np.linspace(420.0, 470.0, 6)
    return fuel, nozzle, np.array([[steady(lm, d8) for d8 in nozzle] for lm in fuel])


def test_n1_p6_t25_rise_with_fuel_everywhere(grid):
    _, _, y = grid
    for name in ("N1", "P6", "T25"):
        assert np.all(np.diff(y[:, :, SENSORS.index(name)], axis=0) > 0), name


def test_opening_the_nozzle_lowers_p6_and_speeds_up_the_lp_spool(grid):
    _, _, y = grid
    assert np.all(np.diff(y[:, :, SENSORS.index("P6")], axis=1) < 0)
    assert np.all(np.diff(y[:, :, SENSORS.index("N1")], axis=1) > 0)
    assert np.mean(np.diff(y[:, :, SENSORS.index("T25")], axis=1) > 0) > 0.5


def test_throttle_range_spans_plausible_spool_speeds(params):
    x_low, u_low = operating_point(params.rig.pla.min)
    x_high, u_high = operating_point(params.rig.pla.max)
    n2_low, n2_high = x_low[1], x_high[1]
    assert 10000 < n2_low < n2_high < 14000
    assert u_low[0] < u_high[0]  # more fuel for more thrust


def test_own_jacobians_agree_with_python_control_linearize():
    x0, u0 = operating_point(52.5)
    a, b, _c, _d = jacobians(x0, u0)
    lin = control.linearize(engine.engine_system(), x0, u0)
    np.testing.assert_allclose(a, lin.A, rtol=1e-3, atol=1e-6 * np.abs(a).max())
    np.testing.assert_allclose(b, lin.B, rtol=1e-3, atol=1e-6 * np.abs(b).max())


def test_linear_model_matches_small_open_loop_perturbations():
    point = linearise_rig(52.5)
    model = discretise(virtual_linear_model([52.5]), DT)
    n = int(8 / DT)
    u = np.tile(point.u0, (n, 1))
    u[40:, 0] *= 1.005  # a 0.5 % fuel step
    x = point.x0[:, None].copy()
    nonlinear = []
    for k in range(n):
        nonlinear.append(engine.outputs(x, u[k][:, None])[:, 0])
        x = engine.rk4_step(engine.rk4_step(x, u[k][:, None], DT / 2), u[k][:, None], DT / 2)
    nonlinear = np.array(nonlinear)
    linear = simulate(model, u, DT)
    deviation = np.abs(nonlinear[-1] - point.y0)
    assert np.all(deviation > 0)
    np.testing.assert_array_less(np.abs(linear - nonlinear).max(axis=0), 0.05 * deviation + 1e-9)


def test_single_linearisation_is_worse_at_the_ends_of_the_range(params):
    point = linearise_rig(52.5)
    gain = steady_state_gain(point, 0.0)
    errors = {}
    for pla in (params.rig.pla.min, 52.5, params.rig.pla.max):
        x, u = operating_point(pla)
        errors[pla] = np.abs(point.y0 + gain @ (u - point.u0) - engine.outputs(x, u)) / point.y0
    n1 = SENSORS.index("N1")
    assert errors[params.rig.pla.min][n1] > 0.005 and errors[params.rig.pla.max][n1] > 0.005
    assert errors[52.5][n1] < 1e-6


def _run(params, events, seed=3, seconds=60.0):
    n = int(seconds / DT)
    time = np.arange(n) * DT
    rng = np.random.default_rng(seed)
    pla = pla_profile(n, DT, params.rig.pla, rng)[None]
    overlay = fault_overlay(events, time, params.contract, params.faults.spike_rate)
    lo = np.array([params.contract.sensor_range[s].min for s in SENSORS])
    hi = np.array([params.contract.sensor_range[s].max for s in SENSORS])
    cols = simulate_batch(pla, [overlay], DT, lo, hi, np.random.default_rng(seed))
    return time, {k: v[0] for k, v in cols.items()}


def test_a_faulty_speed_sensor_moves_the_engine_through_the_controller(params):
    _, healthy = _run(params, [])
    _, faulty = _run(params, [FaultEvent("N2", "bias", 20.0, 20.0, amplitude=0.05, sign=1)])
    # The controller holds measured N2 on schedule, so a +5 % reading pulls the true spool down.
    assert np.mean(faulty["true_N2"][1000:1500]) < np.mean(healthy["true_N2"][1000:1500]) - 200
    np.testing.assert_allclose(faulty["true_N2"][:700], healthy["true_N2"][:700])


def test_sensor_noise_matches_the_papers_n1_figure(params):
    _, run = _run(params, [])
    relative = (run["N1"] - run["true_N1"]) / run["true_N1"]
    assert 0.0022 < relative.std() < 0.0028


@pytest.fixture
def flat():
    time = np.arange(4000) * DT
    return time, np.tile([9000.0, 12000.0, 800.0, 220.0, 390.0, 230.0], (time.size, 1))


def _inject(params, flat, **fault):
    time, clean = flat
    event = FaultEvent(onset_s=20.0, duration_s=40.0, seed=5, **fault)
    faulty, labels = inject(clean, time, [event], params.contract, params.faults.spike_rate)
    j = SENSORS.index(event.sensor)
    inside = labels[:, j] == event.kind
    return faulty[:, j], clean[:, j], inside, labels


def test_short_circuit_pins_sensor_to_range_minimum(params, flat):
    faulty, clean, inside, _ = _inject(params, flat, sensor="P31", kind="short_circuit")
    assert np.all(faulty[inside] == params.contract.sensor_range["P31"].min)
    assert np.all(faulty[~inside] == clean[~inside])
    assert inside.sum() == int(40 / DT)


def test_open_circuit_pins_sensor_to_range_maximum(params, flat):
    faulty, _, inside, _ = _inject(params, flat, sensor="T25", kind="open_circuit")
    assert np.all(faulty[inside] == params.contract.sensor_range["T25"].max)


def test_bias_is_a_constant_relative_offset_of_either_sign(params, flat):
    faulty, clean, inside, _ = _inject(params, flat, sensor="N1", kind="bias", amplitude=0.04, sign=-1)
    np.testing.assert_allclose(faulty[inside] / clean[inside], 0.96)


def test_drift_grows_linearly_to_its_amplitude(params, flat):
    faulty, clean, inside, _ = _inject(params, flat, sensor="P6", kind="drift", amplitude=0.05)
    rel = faulty[inside] / clean[inside] - 1
    assert rel[0] == pytest.approx(0.0, abs=1e-9) and rel[-1] == pytest.approx(0.05, rel=0.01)
    assert np.all(np.diff(rel) > 0)


def test_spikes_are_sparse_and_bounded(params, flat):
    faulty, clean, inside, _ = _inject(params, flat, sensor="PH", kind="spike", amplitude=0.05)
    rel = faulty[inside] / clean[inside] - 1
    share = np.mean(rel != 0)
    assert 0.5 * params.faults.spike_rate < share < 2 * params.faults.spike_rate
    assert np.all(np.abs(rel[rel != 0]) <= 0.05) and np.all(np.abs(rel[rel != 0]) >= 0.025)


def test_periodic_fault_oscillates_at_its_frequency(params, flat):
    faulty, clean, inside, _ = _inject(
        params, flat, sensor="N2", kind="periodic", amplitude=0.02, frequency_hz=7.0
    )
    rel = faulty[inside] / clean[inside] - 1
    spectrum = np.abs(np.fft.rfft(rel))
    freqs = np.fft.rfftfreq(rel.size, DT)
    assert freqs[np.argmax(spectrum)] == pytest.approx(7.0, abs=0.05)


def test_labels_mark_exactly_the_fault_interval(params, flat):
    _, _, inside, labels = _inject(params, flat, sensor="N1", kind="bias", amplitude=0.02)
    others = np.delete(labels, SENSORS.index("N1"), axis=1)
    assert np.all(others == NORMAL)
    assert np.flatnonzero(inside)[[0, -1]].tolist() == [800, 800 + 1600 - 1]


def test_scenario_covers_every_sensor_and_fault_in_every_split_with_both_signs(params):
    plans = plan_scenario(params.rig, params.faults, params.ingest.split)
    for split in ("train", "val", "test", "holdout"):
        events = [f for p in plans if p.split == split for f in p.faults]
        combos = {(f.sensor, f.kind) for f in events}
        assert len(combos) == len(SENSORS) * 6, split
        for kind in ("bias", "drift"):
            assert {f.sign for f in events if f.kind == kind} == {-1, 1}
    per_combo = {}
    for p in plans:
        if p.split == "train":
            for f in p.faults:
                per_combo[(f.sensor, f.kind)] = per_combo.get((f.sensor, f.kind), 0) + 1
    assert min(per_combo.values()) >= 5


def test_scenario_is_reproducible_from_its_seed(params):
    tiny = params.rig.model_copy(update={"duration_s": 10.0})
    plans = plan_scenario(params.rig, params.faults, params.ingest.split)[:2]
    first = [frame for _, frame in simulate_scenario(plans, tiny, params.faults, params.contract)]
    second = [frame for _, frame in simulate_scenario(plans, tiny, params.faults, params.contract)]
    for a, b in zip(first, second):
        assert a.equals(b)
