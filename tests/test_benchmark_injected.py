"""The blind campaign of a rig that is not the virtual one: the campaign's events injected open-loop into
the rig's own healthy recordings, which must be healthy, valid and unseen by the pipeline."""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest

from aerofdi.benchmark.campaign import KINDS, RECORDINGS, CampaignParams
from aerofdi.benchmark.injected import (
    CampaignSourceError,
    plan_injected,
    source_recordings,
    write_injected,
)
from aerofdi.benchmark.run import campaign_folder
from aerofdi.channels import SENSORS, fault_column, true_column
from aerofdi.data.recordings import write_recording
from aerofdi.rig.faults import FaultEvent
from aerofdi.rig.scenario import RecordingPlan, simulate_scenario
from aerofdi.schema import Interval

CAMPAIGN = CampaignParams(seed=8675309, events_per_combo=1, unknown_events=1, healthy_hours=0.0)
START_S = 100.0  # the second recording's clock starts here, as a DAQ's may


@pytest.fixture(scope="module")
def short(params):
    """The repository's params on 40 s recordings: faults of 4-8 s after injection's 5 s of warm-up."""
    rig = params.rig.model_copy(update={"duration_s": 40.0})
    faults = params.faults.model_copy(update={"duration_s": Interval(min=4.0, max=8.0)})
    injection = params.residuals.injection.model_copy(update={"warmup_s": 5.0})
    residuals = params.residuals.model_copy(update={"injection": injection})
    return params.model_copy(update={"rig": rig, "faults": faults, "residuals": residuals})


def _healthy_files(short, folder, events=(None, None, None)):
    """Three 40 s recordings of the rig, as csv and parquet; the second's clock starts at START_S."""
    folder.mkdir(parents=True, exist_ok=True)
    plans = [RecordingPlan(f"later-{i}", "", 500 + i, [e] if e else []) for i, e in enumerate(events)]
    for (plan, frame), suffix in zip(
        simulate_scenario(plans, short.rig, short.faults, short.contract), "cpc"
    ):
        frame = frame.drop(columns=[true_column(s) for s in SENSORS])  # a real rig has no truth
        if plan.recording_id == "later-1":
            frame["time"] += START_S
        write_recording(frame, folder / f"{plan.recording_id}.{'csv' if suffix == 'c' else 'parquet'}")
    return folder


@pytest.fixture(scope="module")
def sources(short, tmp_path_factory):
    return _healthy_files(short, tmp_path_factory.mktemp("later_week") / "later_week")


@pytest.fixture(scope="module")
def written(short, sources, tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign") / "bench"
    return out, write_injected(short, CAMPAIGN, sources, out)


def test_every_sensor_and_kind_has_its_events_and_none_is_spill_over(short, sources):
    made, truth = plan_injected(short, CAMPAIGN, source_recordings(sources, short))
    assert set(zip(truth.sensor, truth.kind)) == {(s, k) for s in SENSORS for k in KINDS}
    assert not truth.spill_over.any()  # open-loop: the engine never reacts to the fault
    assert truth.hours.isna().all()  # a rig's running hours are not known
    healthy = [m.source.name for m in made if not m.plan.faults]
    assert sorted(healthy) == ["later-0", "later-1", "later-2"]  # every source once as healthy running
    sourced = [m for m in made if m.plan.faults]
    counts = pd.Series([m.source.name for m in sourced]).value_counts()
    assert counts.max() - counts.min() <= 1  # dealt in turn
    for m in sourced:  # inside the source's own clock, after injection's warm-up
        for e in m.plan.faults:
            assert m.source.start_s + 5.0 <= e.onset_s and e.end_s <= m.source.start_s + m.source.duration_s


def test_a_faulty_copy_differs_from_its_source_only_inside_its_events_and_the_files_are_blind(
    short, sources, written
):
    out, truth = written
    recordings = pd.read_csv(out / "recordings.csv")
    assert sorted(recordings.recording) == sorted(p.stem for p in (out / RECORDINGS).glob("*.parquet"))
    assert (recordings.duration_s == 40.0).all()
    started = 0
    for _, row in recordings.iterrows():
        frame = pd.read_parquet(out / RECORDINGS / f"{row.recording}.parquet")
        assert not [c for c in frame.columns if c.startswith("fault_")]
        events = truth[truth.recording == row.recording]
        assert len(events) == row.events and row.healthy == events.empty
        time = frame.time.to_numpy()
        started += time[0] == START_S
        for s in SENSORS:
            changed = frame[s].to_numpy() != frame[true_column(s)].to_numpy()
            inside = np.zeros(len(frame), bool)
            for _, e in events[events.sensor == s].iterrows():
                inside |= (time >= e.onset_s) & (time < e.end_s)
            assert not changed[~inside].any(), (row.recording, s)
            if inside.any() and not (events[events.sensor == s].kind == "stuck").all():
                assert changed[inside].any(), (row.recording, s)
    assert started == (recordings.source == "later-1").sum() > 0


def test_a_file_the_pipeline_reads_is_refused_naming_both(short, sources, tmp_path):
    rig_folder = tmp_path / "data/raw/rig"
    rig_folder.mkdir(parents=True)
    shutil.copyfile(sources / "later-1.parquet", rig_folder / "rig-0042.parquet")
    ingest = short.ingest.model_copy(update={"source": str(rig_folder)})
    with pytest.raises(
        CampaignSourceError, match=rf"later-1.parquet: the same file as {rig_folder}/rig-0042"
    ):
        source_recordings(sources, short.model_copy(update={"ingest": ingest}))


def test_a_labelled_or_too_short_recording_is_refused_naming_the_file(short, tmp_path):
    labelled = _healthy_files(
        short, tmp_path / "labelled", (None, FaultEvent("P6", "bias", 20.0, 5.0, 0.03), None)
    )
    with pytest.raises(CampaignSourceError, match=r"later-1.parquet: labelled faults"):
        source_recordings(labelled, short)
    warm = short.residuals.injection.model_copy(update={"warmup_s": 45.0})
    longer = short.model_copy(update={"residuals": short.residuals.model_copy(update={"injection": warm})})
    with pytest.raises(
        CampaignSourceError,
        match=r"later-\d\.\w+: 40.0 s, not longer than residuals.injection.warmup_s \(45 s\)",
    ):
        plan_injected(longer, CAMPAIGN, source_recordings(_healthy_files(short, tmp_path / "h"), short))
    (tmp_path / "empty").mkdir()
    with pytest.raises(CampaignSourceError, match="no rig files"):
        source_recordings(tmp_path / "empty", short)


def test_the_campaign_is_reused_for_the_same_files_and_made_again_when_one_changes(short, tmp_path):
    folder = _healthy_files(short, tmp_path / "week")
    campaign = CAMPAIGN.model_copy(update={"source": folder.as_posix()})
    made = campaign_folder(tmp_path / "campaigns", campaign, short)
    assert made.name == "week-seed-8675309"
    before = (made / "truth.csv").stat().st_mtime_ns
    assert campaign_folder(tmp_path / "campaigns", campaign, short) == made
    assert (made / "truth.csv").stat().st_mtime_ns == before
    frame = pd.read_csv(folder / "later-0.csv")
    frame.loc[5, "N1"] += 1.0
    frame.to_csv(folder / "later-0.csv", index=False)
    campaign_folder(tmp_path / "campaigns", campaign, short)
    assert (made / "truth.csv").stat().st_mtime_ns != before
    labels = [fault_column(s) for s in SENSORS]
    assert not set(labels) & set(pd.read_parquet(next((made / RECORDINGS).glob("*.parquet"))).columns)
