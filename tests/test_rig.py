"""The virtual rig: thermodynamic trends, closed-loop behaviour, fault signatures and linearisation; the
production unit, its ambient and transducers; recordings that depend on their own seeds only."""

from __future__ import annotations

import control
import numpy as np
import pytest

from aerofdi.channels import FAULT_TYPES, NORMAL, SENSORS, STANDARD_DAY, fault_column, true_column
from aerofdi.physics.linear_model import discretise, steady_state_gain
from aerofdi.physics.simulation import simulate
from aerofdi.physics.virtual import linearise_rig, virtual_linear_model
from aerofdi.rig import engine, plant
from aerofdi.rig.faults import FaultEvent, fault_overlay, inject
from aerofdi.rig.linearise import jacobians, operating_point
from aerofdi.rig.scenario import (
    BATCH_SAMPLES,
    balanced_batches,
    plan_scenario,
    simulate_scenario,
    write_scenario,
)
from aerofdi.rig.sensors import relative_noise
from aerofdi.rig.simulate import Conditions, simulate_batch
from aerofdi.rig.throttle import pla_profile

DT = 0.025
VANES = (-8.0, -15.0)
T2, P2 = STANDARD_DAY["T2"], STANDARD_DAY["P2"]


def steady(lm: float, d8: float, health=engine.NOMINAL, t2=T2, p2=P2, vanes=VANES) -> np.ndarray:
    """True outputs of an engine at rest for fixed actuators."""
    u = np.array([lm, d8, *vanes])
    op = control.find_operating_point(engine.engine_system(health, t2, p2), [9000, 12000, 800, 220], u)
    return engine.outputs(np.asarray(op.states), u, health, t2, p2)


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


def _run(params, events, seed=3, seconds=60.0, ambient=None, hours=None):
    """One recording through the closed loop: the nominal engine on the standard day, or (given `hours`)
    the rig's production unit at those running hours, on the days of `ambient`."""
    n = int(seconds / DT)
    time = np.arange(n) * DT
    rng = np.random.default_rng(seed)
    pla = pla_profile(n, DT, params.rig.pla, rng)[None]
    overlay = fault_overlay(events, time, params.contract, params.faults.spike_rate)
    lo = np.array([params.contract.sensor_range[s].min for s in SENSORS])
    hi = np.array([params.contract.sensor_range[s].max for s in SENSORS])
    noise, input_noise = relative_noise(params.rig.transducers, n, DT, rng)
    health = engine.NOMINAL
    if hours is not None:
        health = plant.health(plant.production_unit(params.rig.plant), params.rig.plant, np.array([hours]))
    weather = plant.ambient_history(ambient, n, DT, rng)
    conditions = Conditions(weather[None], noise[None], input_noise[None], health)
    cols = simulate_batch(pla, [overlay], conditions, params.rig.transducers, lo, hi, DT)
    return time, {k: v[0] for k, v in cols.items()}, overlay.labels


def test_a_faulty_speed_sensor_moves_the_engine_through_the_controller(params):
    _, healthy, _ = _run(params, [])
    _, faulty, _ = _run(params, [FaultEvent("N2", "bias", 20.0, 20.0, amplitude=0.05, sign=1)])
    # The controller holds measured N2 on schedule, so a +5 % reading pulls the true spool down.
    assert np.mean(faulty["true_N2"][1000:1500]) < np.mean(healthy["true_N2"][1000:1500]) - 200
    np.testing.assert_allclose(faulty["true_N2"][:700], healthy["true_N2"][:700])


def test_sensor_noise_matches_the_papers_n1_figure(params):
    _, run, _ = _run(params, [])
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
        assert len(combos) == len(SENSORS) * len(FAULT_TYPES), split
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


# The rig is not its model: a production unit with scatter and deterioration, on days that are not the
# standard day, measured by realistic transducers; and its recordings depend on their own seeds only.


@pytest.fixture(scope="module")
def unit(params):
    return plant.production_unit(params.rig.plant)


@pytest.fixture(scope="module")
def aged(params, unit):
    """The rig's unit at the end of its campaign."""
    return plant.health(unit, params.rig.plant, np.array(params.rig.plant.campaign_hours.max))


def test_the_unit_is_drawn_once_from_its_own_seed_within_the_scatter(params, unit):
    assert plant.production_unit(params.rig.plant) == unit
    other = plant.production_unit(params.rig.plant.model_copy(update={"seed": params.rig.plant.seed + 1}))
    assert other != unit
    scatter = params.rig.plant.scatter
    for values, interval in ((unit.efficiency, scatter.efficiency), (unit.flow, scatter.flow)):
        assert all(interval.min <= v <= interval.max for v in values.values())
        assert any(v != 0 for v in values.values())
    assert plant.production_unit(params.rig.plant.model_copy(update={"nominal": True})) is None


def test_deterioration_grows_with_running_hours(params, unit):
    new, old = (plant.health(unit, params.rig.plant, np.array([h])) for h in (0.0, 1000.0))
    rate = params.rig.plant.deterioration
    for component in ("fan", "hpc", "hpt", "lpt"):
        lost = getattr(old, f"{component}_eff") / getattr(new, f"{component}_eff") - 1
        assert lost == pytest.approx(rate.efficiency)
        assert getattr(old, f"{component}_flow") / getattr(new, f"{component}_flow") - 1 == pytest.approx(
            rate.flow
        )


@pytest.fixture(scope="module")
def production_grid(aged):
    """Steady outputs of the aged unit on a hot, low-pressure day over fuel and nozzle."""
    fuel = np.linspace(9.0, 19.0, 5)
    nozzle = np.linspace(420.0, 470.0, 5)
    return np.array([[steady(lm, d8, aged, T2 + 12.0, P2 - 4.0) for d8 in nozzle] for lm in fuel])


def test_thermodynamic_trends_hold_on_the_production_unit(production_grid):
    y = production_grid
    for name in ("N1", "P6", "T25"):  # rise with fuel
        assert np.all(np.diff(y[:, :, SENSORS.index(name)], axis=0) > 0), name
    assert np.all(np.diff(y[:, :, SENSORS.index("P6")], axis=1) < 0)  # fall as the nozzle opens
    assert np.all(np.diff(y[:, :, SENSORS.index("N1")], axis=1) > 0)  # and the LP spool speeds up


def test_nominal_linearisation_misses_the_unit_by_the_configured_order(params, aged):
    x0, u0 = operating_point(52.5)  # the physics model's mid-range point, nominal engine
    nominal = engine.outputs(x0, u0)
    assert np.allclose(steady(*u0[:2], vanes=u0[2:]), nominal, rtol=1e-6)
    off = np.abs(steady(*u0[:2], aged, vanes=u0[2:]) / nominal - 1)
    scatter = params.rig.plant.scatter
    order = max(-scatter.efficiency.min, scatter.efficiency.max, -scatter.flow.min, scatter.flow.max)
    assert 0.1 * order < off.max() < 5 * order, off


def test_a_hotter_day_lowers_corrected_speed_at_the_same_fuel():
    standard, hot = steady(14.0, 440.0), steady(14.0, 440.0, t2=T2 + 15.0)
    root_theta = np.sqrt((T2 + 15.0) / T2)
    for name in ("N1", "N2"):
        j = SENSORS.index(name)
        assert hot[j] / root_theta < standard[j] - 50, name
    j = SENSORS.index("T25")  # yet the fan delivers hotter air
    assert hot[j] > standard[j]


def test_a_low_pressure_day_scales_pressures_at_the_same_corrected_fuel():
    delta = (P2 - 5.0) / P2
    standard, thin = steady(14.0, 440.0), steady(14.0, 440.0, p2=P2 - 5.0)
    assert thin[SENSORS.index("N2")] > standard[SENSORS.index("N2")]  # same fuel: more per unit of air
    # Fuel cut by delta (Wf/delta the same; the valve's flow goes as LM^1.1): the same corrected point.
    same = steady(14.0 * delta ** (1 / 1.1), 440.0, p2=P2 - 5.0)
    for name in ("N1", "N2", "T25"):
        assert same[SENSORS.index(name)] == pytest.approx(standard[SENSORS.index(name)], rel=1e-6), name
    for name in ("P31", "P6", "PH"):
        assert same[SENSORS.index(name)] == pytest.approx(delta * standard[SENSORS.index(name)], rel=1e-6), (
            name
        )


def test_a_stuck_sensor_freezes_at_its_onset_reading_without_noise(params):
    event = FaultEvent("P6", "stuck", 20.0, 20.0)
    _, run, labels = _run(params, [event], ambient=params.rig.ambient, hours=100.0)
    inside = labels[:, SENSORS.index("P6")] == "stuck"
    first = np.flatnonzero(inside)[0]
    assert inside.sum() == int(20.0 / DT)
    assert np.all(run["P6"][inside] == run["P6"][first])  # frozen, no noise
    assert np.std(run["true_P6"][inside]) > 0.5  # while the engine moves on
    after = np.flatnonzero(inside)[-1] + 1
    assert np.std(np.diff(run["P6"][after : after + 200])) > 0  # and it reads again after the fault


def test_readings_carry_coloured_noise_and_the_adc_step(params):
    _, run, _ = _run(params, [], seconds=120.0, ambient=params.rig.ambient, hours=100.0)
    tr = params.rig.transducers
    for s in ("P31", "T25"):
        lo, hi = params.contract.sensor_range[s].min, params.contract.sensor_range[s].max
        codes = (run[s] - lo) / ((hi - lo) / 2**tr.adc_bits)
        np.testing.assert_allclose(codes, np.round(codes), atol=1e-6)
    error = run["P31"] / run["true_P31"] - 1
    # The low-frequency part: means over 2 s blocks spread as the coloured component, not as white/sqrt(80).
    blocks = error[: error.size // 80 * 80].reshape(-1, 80).mean(axis=1)
    white_only = tr.white["P31"] / np.sqrt(80)
    assert blocks.std() > 2 * white_only
    assert 0.4 * tr.coloured["P31"] < blocks.std() < 1.6 * np.hypot(tr.coloured["P31"], white_only)


def test_ambient_differs_between_recordings_and_wanders_slowly_within_one(params):
    rig = params.rig.model_copy(update={"duration_s": 60.0, "warmup_s": 5.0})
    plans = [p for p in plan_scenario(rig, params.faults, params.ingest.split) if p.split == "val"][:4]
    frames = [frame for _, frame in simulate_scenario(plans, rig, params.faults, params.contract)]
    t2 = np.array([f["T2"].mean() for f in frames])
    assert np.ptp(t2) > 3.0 and np.all(np.abs(t2 - T2) < 15.0 + 5 * rig.ambient.wander.t2_k)
    for f in frames:
        assert 0 < f["T2"].std() < 3 * rig.ambient.wander.t2_k
        assert np.abs(np.diff(f["T2"])).max() < 0.1  # slow: no jumps between samples


def test_the_nominal_switch_gives_the_nominal_engine_on_the_standard_day(params):
    rig = params.rig.model_copy(
        update={
            "duration_s": 30.0,
            "warmup_s": 5.0,
            "plant": params.rig.plant.model_copy(update={"nominal": True}),
        }
    )
    plans = plan_scenario(rig, params.faults, params.ingest.split)[:1]
    ((_, frame),) = simulate_scenario(plans, rig, params.faults, params.contract)
    assert (frame["T2"] == T2).all() and (frame["P2"] == P2).all()
    assert plant.health(None, rig.plant, np.array([150.0])) is engine.NOMINAL


def _grown(rig):
    more = {"train": rig.recordings_per_fault.train + 1, "holdout": rig.recordings_per_fault.holdout + 1}
    healthy = {"train": rig.healthy_recordings.train + 3, "val": rig.healthy_recordings.val + 1}
    return rig.model_copy(
        update={
            "recordings_per_fault": rig.recordings_per_fault.model_copy(update=more),
            "healthy_recordings": rig.healthy_recordings.model_copy(update=healthy),
        }
    )


def test_a_recording_is_bit_identical_when_the_scenario_around_it_grows(params):
    rig = params.rig.model_copy(update={"duration_s": 40.0, "warmup_s": 5.0})
    small = plan_scenario(rig, params.faults, params.ingest.split)
    large = plan_scenario(_grown(rig), params.faults, params.ingest.split)
    by_id = {p.recording_id: p for p in large}
    assert len(large) > len(small) and all(by_id.get(p.recording_id) == p for p in small)
    # Simulated in different company (a batch of 3 against one of 2), the same recording reads the same.
    picked = [small[0], small[-1]]
    alone = {p.recording_id: f for p, f in simulate_scenario(picked, rig, params.faults, params.contract)}
    new = next(p for p in large if p.recording_id not in alone)
    crowd = [new, by_id[small[-1].recording_id], by_id[small[0].recording_id]]
    compared = 0
    for plan, frame in simulate_scenario(crowd, _grown(rig), params.faults, params.contract):
        if plan.recording_id in alone:
            assert frame.equals(alone[plan.recording_id]), plan.recording_id
            compared += 1
    assert compared == 2


def test_faulty_labels_and_truth_columns_of_a_scenario_recording(params):
    rig = params.rig.model_copy(update={"duration_s": 40.0, "warmup_s": 5.0})
    plan = next(p for p in plan_scenario(rig, params.faults, params.ingest.split) if p.faults)
    ((_, frame),) = simulate_scenario([plan], rig, params.faults, params.contract)
    for event in plan.faults:
        labels = frame[fault_column(event.sensor)]
        assert set(labels) == {NORMAL, event.kind}
    assert all(true_column(s) in frame for s in SENSORS)


def test_balanced_batches_keep_the_order_within_the_memory_bound_in_a_multiple_of_the_workers():
    plans = list(range(572))
    batches = balanced_batches(plans, 12_000, 2)
    assert [p for b in batches for p in b] == plans
    assert len(batches) % 2 == 0 and sum(sorted(map(len, batches))[-2:]) * 12_000 <= BATCH_SAMPLES  # at once
    assert max(map(len, batches)) - min(map(len, batches)) <= 1
    assert [len(b) for b in balanced_batches(plans[:3], 12_000, 4)] == [1, 1, 1]  # no empty batch
    assert balanced_batches([], 12_000, 2) == []


def test_a_scenario_written_by_two_processes_is_the_bits_one_process_writes(params, tmp_path):
    few = {"train": 1, "val": 0, "test": 0, "holdout": 0}
    rig = params.rig.model_copy(
        update={
            "duration_s": 30.0,
            "warmup_s": 5.0,
            "recordings_per_fault": params.rig.recordings_per_fault.model_copy(update=few),
            "healthy_recordings": params.rig.healthy_recordings.model_copy(update=few | {"holdout": 1}),
        }
    )
    written = {}
    for workers in (1, 2):
        out = tmp_path / str(workers)
        plans = write_scenario(rig, params.faults, params.contract, params.ingest.split, out, workers=workers)
        written[workers] = {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*.parquet"))}
    assert len(written[1]) == len(plans) > 2
    assert written[2] == written[1]
