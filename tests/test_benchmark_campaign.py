"""The benchmark's blind campaign: what it holds, that its files are blind, its seed is its own, and a
larger campaign holds a smaller one bit for bit; the untrained fault kinds it injects."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from aerofdi.benchmark.campaign import (
    LOOP_SENSORS,
    RECORDINGS,
    SIGNED_KINDS,
    SIZED_KINDS,
    SPILL_KINDS,
    CampaignParams,
    campaign_rig,
    check_seed,
    pipeline_seeds,
    plan_campaign,
    write_campaign,
)
from aerofdi.channels import FAULT_TYPES, NORMAL, SENSORS, fault_column, true_column
from aerofdi.rig.faults import INTERMITTENT_ON_S, UNTRAINED_KINDS, FaultEvent, fault_overlay
from aerofdi.rig.scenario import GAP_S, simulate_scenario
from aerofdi.schema import Interval

SEED = 8675309
SMALL = CampaignParams(seed=SEED, events_per_combo=2, unknown_events=1, healthy_hours=0.05)
LARGER = SMALL.model_copy(update={"events_per_combo": 3, "unknown_events": 2, "healthy_hours": 0.1})


@pytest.fixture(scope="module")
def short(params):
    """The repository's params on 40 s recordings: faults of 4-8 s after 5 s of warm-up."""
    rig = params.rig.model_copy(update={"duration_s": 40.0, "warmup_s": 5.0})
    faults = params.faults.model_copy(update={"duration_s": Interval(min=4.0, max=8.0)})
    return params.model_copy(update={"rig": rig, "faults": faults})


@pytest.fixture(scope="module")
def written(short, tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign") / "bench"
    truth = write_campaign(short, SMALL, out)
    return out, truth


def test_every_sensor_and_kind_has_its_events_stuck_and_untrained_ones_included(params):
    campaign = CampaignParams(seed=SEED, events_per_combo=4, unknown_events=3)
    _, truth = plan_campaign(params, campaign)
    counts = truth.groupby(["sensor", "kind"]).size()
    for sensor in SENSORS:
        for kind in FAULT_TYPES:
            assert counts[sensor, kind] >= 4, (sensor, kind)
        for kind in UNTRAINED_KINDS:
            assert counts[sensor, kind] >= 3, (sensor, kind)
    assert truth.trained.equals(truth.kind.isin(FAULT_TYPES))


def test_amplitudes_spread_log_uniformly_over_the_range_below_training_too(params):
    campaign = CampaignParams(seed=SEED, two_sensor_share=0.0)
    _, truth = plan_campaign(params, campaign)
    sized = truth[truth.kind.isin(SIZED_KINDS)]
    lo, hi = campaign.amplitude.min, campaign.amplitude.max
    assert sized.amplitude.between(lo, hi).all()
    assert (sized.amplitude < params.faults.bias.min).sum() > 0.15 * len(sized)  # below training's 0.5 %
    assert truth[~truth.kind.isin(SIZED_KINDS)].amplitude.isna().all()
    for (sensor, kind, sign), group in sized.groupby(["sensor", "kind", "sign"]):
        spread = np.log(group.amplitude.max() / group.amplitude.min()) / np.log(hi / lo)
        assert spread > 0.7, (sensor, kind, sign)  # each (sensor, kind) spans the range
    signs = sized.groupby(["sensor", "kind"]).sign.agg(["min", "max", "sum"])
    signed = signs.index.get_level_values("kind").isin(SIGNED_KINDS)
    assert (signs[signed]["min"] == -1).all() and (signs[signed]["sum"] == 0).all()
    assert (signs[~signed]["min"] == 1).all()


def test_healthy_recordings_make_the_hours_asked_at_the_campaigns_running_hours(params, short):
    for p, hours in ((params, 30.0), (short, 0.3)):
        plans, _ = plan_campaign(p, CampaignParams(seed=SEED, events_per_combo=1, healthy_hours=hours))
        healthy = [plan for plan in plans if not plan.faults]
        assert len(healthy) * p.rig.duration_s >= hours * 3600
        assert (len(healthy) - 1) * p.rig.duration_s < hours * 3600
        assert all(400 <= plan.hours <= 600 for plan in plans)
        assert all(plan.recording_id.startswith("bench-") and plan.split == "" for plan in plans)


def test_two_sensor_recordings_overlap_in_time_and_make_their_share(short):
    _, truth = plan_campaign(short, SMALL)
    two = truth[truth.two_sensor]
    faulty = truth.recording.nunique()
    assert two.recording.nunique() == pytest.approx(SMALL.two_sensor_share * faulty, abs=1)
    for _, pair in two.groupby("recording"):
        assert len(pair) == 2 and pair.sensor.nunique() == 2
        first, second = pair.sort_values("onset_s").itertuples()
        assert second.onset_s < first.end_s
        assert pair.end_s.max() <= short.rig.duration_s - GAP_S


def test_n1_n2_circuit_and_stuck_faults_run_while_the_other_sensors_are_healthy(params):
    _, truth = plan_campaign(params, CampaignParams(seed=SEED))
    spill = truth[truth.sensor.isin(LOOP_SENSORS) & truth.kind.isin(SPILL_KINDS)]
    assert spill.spill_over.all() and truth.spill_over.sum() == len(spill) >= 60
    for event in spill.itertuples():
        others = truth[(truth.recording == event.recording) & (truth.sensor != event.sensor)]
        after = others.onset_s >= event.end_s + GAP_S - 1e-3
        before = others.end_s <= event.onset_s - GAP_S + 1e-3
        assert (after | before).all(), event


def test_check_seed_refuses_every_pipeline_seed(params):
    seeds = pipeline_seeds(params)
    assert set(seeds) >= {"rig.seed", "rig.holdout_seed", "rig.plant.seed"}
    assert {"predictor.seed", "classifier.seed", "residuals.injection.seed"} <= set(seeds)
    for name, seed in seeds.items():
        with pytest.raises(ValueError, match=name.replace(".", r"\.")):
            check_seed(seed, params)
        with pytest.raises(ValueError):
            plan_campaign(params, CampaignParams(seed=seed))
    check_seed(SEED, params)


def test_a_larger_campaign_holds_the_smaller_one_bit_for_bit(short, written):
    out, truth = written
    small_plans, _ = plan_campaign(short, SMALL)
    larger_plans, larger_truth = plan_campaign(short, LARGER)
    larger = {p.recording_id: p for p in larger_plans}
    assert len(larger) > len(small_plans)
    assert all(larger[p.recording_id] == p for p in small_plans)
    shared = larger_truth[larger_truth.recording.isin(truth.recording)].reset_index(drop=True)
    pd.testing.assert_frame_equal(shared, truth)
    # Simulated in other batches, beside other recordings: the same frames as the smaller campaign's files.
    rig = campaign_rig(short.rig, LARGER)
    for plan, frame in simulate_scenario(larger_plans, rig, short.faults, short.contract):
        path = out / RECORDINGS / f"{plan.recording_id}.parquet"
        if path.exists():
            blind = frame.drop(columns=[fault_column(s) for s in SENSORS])
            pd.testing.assert_frame_equal(pd.read_parquet(path), blind, check_exact=True)


def test_the_files_are_blind_and_the_truth_lies_beside_them(short, written):
    out, truth = written
    files = sorted((out / RECORDINGS).glob("*.parquet"))
    recordings = pd.read_csv(out / "recordings.csv")
    assert sorted(recordings.recording) == [f.stem for f in files]
    pd.testing.assert_frame_equal(pd.read_csv(out / "truth.csv"), truth, check_dtype=False)
    assert set(truth.recording) == set(recordings.recording[~recordings.healthy])
    assert recordings.two_sensor.sum() == truth[truth.two_sensor].recording.nunique()
    assert (recordings.duration_s == short.rig.duration_s).all()
    for path in files:
        frame = pd.read_parquet(path)
        assert not [c for c in frame.columns if c.startswith("fault_")], path.name
        assert {*SENSORS, *(true_column(s) for s in SENSORS)} <= set(frame.columns)
    assert CampaignParams.model_validate_json((out / "campaign.json").read_text()) == SMALL


@pytest.mark.parametrize("kind", UNTRAINED_KINDS)
def test_an_untrained_kind_visibly_changes_the_reading_from_its_onset(short, written, kind):
    out, truth = written
    plans = {p.recording_id: p for p in plan_campaign(short, SMALL)[0]}
    event = truth[(truth.kind == kind) & ~truth.sensor.isin(LOOP_SENSORS)].iloc[0]
    plan = plans[event.recording]
    without = replace(plan, faults=[e for e in plan.faults if e.sensor != event.sensor])
    rig = campaign_rig(short.rig, SMALL)
    [(_, clean)] = simulate_scenario([without], rig, short.faults, short.contract)
    faulty = pd.read_parquet(out / RECORDINGS / f"{plan.recording_id}.parquet")
    relative = faulty[event.sensor].to_numpy() / clean[event.sensor].to_numpy() - 1.0
    time = clean.time.to_numpy()
    assert np.all(relative[time < event.onset_s] == 0.0)
    inside = relative[(time >= event.onset_s) & (time < event.end_s)]
    step = short.contract.sensor_range[event.sensor].max / 2**short.rig.transducers.adc_bits
    tolerance = step / clean[event.sensor].min() + 0.05 * event.amplitude
    if kind == "noise_burst":
        assert np.std(inside) == pytest.approx(event.amplitude, rel=0.2)
    else:
        first_dropout = inside[: round(INTERMITTENT_ON_S[0] * 40)]
        assert np.abs(first_dropout - event.sign * event.amplitude).max() < tolerance
        assert np.mean(np.abs(inside) < tolerance) > 0.3  # the contact holds between dropouts


def test_untrained_kinds_are_not_fault_types_and_the_injector_still_refuses_unknown_ones():
    assert not set(UNTRAINED_KINDS) & set(FAULT_TYPES)
    assert len(FAULT_TYPES) == 7 and FAULT_TYPES[-1] == "stuck"
    with pytest.raises(ValueError, match="unknown fault"):
        FaultEvent("N1", "gain", 1.0, 1.0)


def test_noise_burst_overlays_white_noise_of_its_amplitude_only_inside(params):
    time = np.arange(4000) / 40.0
    event = FaultEvent("P31", "noise_burst", 20.0, 60.0, amplitude=0.02, seed=3)
    overlay = fault_overlay([event], time, params.contract, params.faults.spike_rate)
    inside = (time >= 20.0) & (time < 80.0)
    rel = overlay.relative[:, SENSORS.index("P31")]
    assert np.all(rel[~inside] == 0) and np.std(rel[inside]) == pytest.approx(0.02, rel=0.1)
    assert abs(np.mean(rel[inside])) < 0.002
    assert abs(np.corrcoef(rel[inside][1:], rel[inside][:-1])[0, 1]) < 0.1  # white
    assert set(overlay.labels[inside, SENSORS.index("P31")]) == {"noise_burst"}
    assert set(overlay.labels[~inside, SENSORS.index("P31")]) == {NORMAL}


def test_intermittent_drops_out_for_runs_of_samples_from_its_onset_and_holds_between(params):
    time = np.arange(4000) / 40.0
    event = FaultEvent("T25", "intermittent", 20.0, 60.0, amplitude=0.03, sign=-1, seed=4)
    rel = fault_overlay([event], time, params.contract, 0.03).relative[:, SENSORS.index("T25")]
    inside = rel[(time >= 20.0) & (time < 80.0)]
    assert set(np.unique(inside)) == {-0.03, 0.0} and np.all(rel[time < 20.0] == 0)
    assert inside[0] == -0.03
    edges = np.flatnonzero(np.diff(np.r_[0, inside != 0, 0]))
    runs = (edges[1::2] - edges[::2])[:-1] / 40.0  # the last may be cut by the end
    assert len(runs) >= 10 and runs.min() >= 0.2 - 0.025 and runs.max() <= 1.0 + 0.025
