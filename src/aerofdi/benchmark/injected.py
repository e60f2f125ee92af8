"""A blind campaign for a rig that is not the virtual one: the campaign's events injected into the rig's
own healthy recordings.

The virtual rig's campaign (`campaign.py`) simulates the virtual engine: on a rig folder it would score
another engine than the models were trained on. Here the same events (every (sensor, fault type)
`events_per_combo` times, the untrained kinds, the two-sensor share, the same amplitudes) are injected
open-loop, as `classifier.injection` labels a rig's healthy files for training, into copies of healthy
recordings of the rig that the pipeline never read (a later test week), `residuals.injection.per_recording`
faults a copy after `residuals.injection.warmup_s`. Each of those recordings is also scored once, unchanged,
as healthy running: its hours are the campaign's healthy hours.

Open-loop, the engine never reacts to a fault: no event is spill-over, and the controller's response to a
failed N1 or N2 reading, which only a closed loop gives, is not in this campaign. The reading before
injection is the truth (`true_<sensor>`, noise included) where the file carries none. The rig's running
hours are not known: `hours` is NaN.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi.atomic import atomic_dir
from aerofdi.benchmark.campaign import (
    HEALTHY,
    RECORDINGS,
    TRAINED,
    TWO_SENSOR,
    UNTRAINED,
    CampaignParams,
    Items,
    block_plans,
    campaign_id,
    check_seed,
    check_unique,
    recordings_table,
    sized,
    truth_table,
    two_sensor_count,
    two_sensor_events,
)
from aerofdi.channels import FAULT_TYPES, SENSORS, fault_column, true_column
from aerofdi.classifier.injection import has_fault_labels
from aerofdi.config import Params
from aerofdi.rig.faults import UNTRAINED_KINDS, FaultEvent, inject
from aerofdi.rig.scenario import RecordingPlan, place_faults

SOURCE = 5  # the part of the seed key that orders the source recordings (campaign.py uses 0-4)


class CampaignSourceError(ValueError):
    """A recording the campaign would be made from is not a healthy, unseen recording of the rig."""


@dataclass(frozen=True)
class SourceRecording:
    """A healthy rig recording the campaign injects into: where it is and its time span."""

    name: str  # below the source folder, as `recording_id` names it
    path: Path
    start_s: float
    duration_s: float


@dataclass(frozen=True)
class InjectedPlan:
    """One campaign recording: its plan (blind id, events in the source's time) and its source."""

    plan: RecordingPlan
    source: SourceRecording


def source_recordings(folder: Path, params: Params) -> list[SourceRecording]:
    """The folder's rig files, each checked: contract, no fault labels, not a file the pipeline read.

    Each file is read once here (every contract problem of every file reported together) and once more
    when its copies are written.
    """
    from aerofdi.data.contract import ContractError, format_report
    from aerofdi.data.recordings import find_recordings, load_recording, recording_id

    files = find_recordings(folder)
    if not files:
        raise CampaignSourceError(f"{folder}: no rig files")
    _check_unseen(files, params.ingest.source)
    out, problems = [], {str(path): [] for path in files}
    for path in files:
        try:
            frame = load_recording(path, params.contract)
        except ContractError as error:
            problems[str(path)] = error.problems
            continue
        if has_fault_labels(frame):
            raise CampaignSourceError(
                f"{path}: labelled faults: a campaign is made of healthy recordings, the benchmark injects "
                "its own events"
            )
        time = frame["time"].to_numpy(float)
        step = float(np.median(np.diff(time))) if time.size > 1 else 0.0  # the last sample's period too
        span = float(time[-1] - time[0]) + step
        out.append(SourceRecording(recording_id(path, folder), path, float(time[0]), span))
    if any(problems.values()):
        raise CampaignSourceError(format_report(problems))
    return out


def _check_unseen(files: list[Path], source: str) -> None:
    """Refuse a file whose content is a recording of `ingest.source`: the models trained or were chosen on it."""
    if source == "virtual" or not Path(source).is_dir():
        return
    from aerofdi.atomic import file_md5
    from aerofdi.retrain.intake import dataset_hashes

    seen = {md5: name for name, md5 in dataset_hashes(Path(source)).items()}
    for path in files:
        name = seen.get(file_md5(path))
        if name:
            raise CampaignSourceError(
                f"{path}: the same file as {source}/{name}, which the pipeline reads: a benchmark recording "
                "must be one no model was trained or chosen on"
            )


def plan_injected(
    params: Params, campaign: CampaignParams, sources: list[SourceRecording]
) -> tuple[list[InjectedPlan], pd.DataFrame]:
    """Every recording of the campaign and the truth: the events laid out as the virtual campaign lays
    them out, each recording's placed in a source recording dealt in a seeded order, then every source
    once unchanged."""
    check_seed(campaign.seed, params)
    injection, faults = params.residuals.injection, params.faults
    order = np.random.default_rng((campaign.seed, SOURCE)).permutation(len(sources))
    dealt = itertools.cycle(sources[i] for i in order)
    made: list[InjectedPlan] = []

    def placed(key: tuple[int, ...], events) -> RecordingPlan:
        return RecordingPlan(campaign_id(key), "", 0, events, float("nan"))

    def injected(key: tuple[int, ...], items: Items, amplitudes: list[float]) -> RecordingPlan:
        source = next(dealt)
        rng = np.random.default_rng(key)
        events = sized(place_faults(_span(source, params), faults, items, rng), amplitudes)
        made.append(InjectedPlan(placed(key, _shifted(events, source.start_s)), source))
        return made[-1].plan

    k = injection.per_recording
    faulty = block_plans(campaign, TRAINED, FAULT_TYPES, campaign.events_per_combo, k, injected)
    faulty += block_plans(campaign, UNTRAINED, UNTRAINED_KINDS, campaign.unknown_events, k, injected)
    for i in range(two_sensor_count(campaign, len(faulty))):
        key, source = (campaign.seed, TWO_SENSOR, i), next(dealt)
        events = two_sensor_events(_span(source, params), faults, campaign, np.random.default_rng(key))
        made.append(InjectedPlan(placed(key, _shifted(events, source.start_s)), source))
    made += [InjectedPlan(placed((campaign.seed, HEALTHY, i), []), s) for i, s in enumerate(sources)]
    plans = [m.plan for m in made]
    check_unique(plans)
    return made, truth_table(plans, closed_loop=False)


def _span(source: SourceRecording, params: Params):
    """The rig params `place_faults` reads, for this recording: its length, injection's warm-up."""
    warmup = params.residuals.injection.warmup_s
    if source.duration_s <= warmup:
        raise CampaignSourceError(
            f"{source.path}: {source.duration_s:.1f} s, not longer than residuals.injection.warmup_s ({warmup:g} s)"
        )
    return params.rig.model_copy(update={"duration_s": source.duration_s, "warmup_s": warmup})


def _shifted(events: list[FaultEvent], start_s: float) -> list[FaultEvent]:
    return [replace(e, onset_s=round(e.onset_s + start_s, 3)) for e in events]


def write_injected(
    params: Params, campaign: CampaignParams, folder: Path, out_dir: Path, progress=None
) -> pd.DataFrame:
    """Inject the campaign into copies of `folder`'s recordings and replace `out_dir` whole with it, laid
    out as `campaign.write_campaign` lays out the virtual rig's; returns the truth."""
    from aerofdi.data.recordings import load_recording, write_recording

    made, truth = plan_injected(params, campaign, source_recordings(folder, params))
    labels = [fault_column(s) for s in SENSORS]
    with atomic_dir(Path(out_dir)) as tmp:
        (tmp / RECORDINGS).mkdir()
        for i, (plan, source) in enumerate((m.plan, m.source) for m in made):
            frame = load_recording(source.path, params.contract)
            for s in SENSORS:
                if true_column(s) not in frame.columns:
                    frame[true_column(s)] = frame[s].astype(float)
            readings = frame[list(SENSORS)].to_numpy(float)
            time = frame["time"].to_numpy(float)
            frame[list(SENSORS)], _ = inject(
                readings, time, plan.faults, params.contract, params.faults.spike_rate
            )
            write_recording(frame.drop(columns=labels), tmp / RECORDINGS / f"{plan.recording_id}.parquet")
            if progress:
                progress(i + 1, len(made))
        truth.to_csv(tmp / "truth.csv", index=False)
        table = recordings_table(
            [m.plan for m in made], [m.source.duration_s for m in made], [m.source.name for m in made]
        )
        table.to_csv(tmp / "recordings.csv", index=False)
        (tmp / "campaign.json").write_text(campaign.model_dump_json(indent=2) + "\n")
    return truth
