"""The benchmark's blind test campaign: a later campaign of the rig's production unit, and its truth.

It holds `events_per_combo` events of every (sensor, fault type), stuck included, laid out in blocks as
rig/scenario.py lays out its splits: block b gives each sensor every type once, on recordings of
`rig.faults_per_recording` faults on different sensors in separate time slots. So an N1 or N2 circuit or
stuck fault, which moves the engine through the controller, runs while every other sensor is healthy, and
what it spills onto them is scored as their false alarms. `unknown_events` blocks of the kinds no model
was trained on (`UNTRAINED_KINDS`) follow, then a share of recordings with faults on two sensors at once,
overlapping in time, then `healthy_hours` of healthy recordings.

Amplitudes are log-uniform over `amplitude`, stratified per (sensor, kind): event b takes point b of the
base-2 van der Corput sequence, rotated at random per (sensor, kind, sign), so any number of events
spreads over the whole range; signed kinds take + and - in turn, each sign spread the same way.

Every recording is drawn from a seed keyed by (campaign seed, part, block, place) or (campaign seed,
part, index), never from a shared stream, so a larger campaign holds every recording of a smaller one
bit for bit. The files are blind: no `fault_*` label columns (the `true_*` columns stay, for the
reconstruction error; the diagnoser reads neither). The truth is a table beside them.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from pydantic import Field, model_validator

from aerofdi.atomic import atomic_dir
from aerofdi.channels import FAULT_TYPES, SENSORS
from aerofdi.config import FaultParams, Params, RigParams
from aerofdi.rig.faults import UNTRAINED_KINDS, FaultEvent, draw_fault
from aerofdi.rig.scenario import GAP_S, SIGNED, RecordingPlan, place_faults, write_plans
from aerofdi.schema import Interval, Strict

KINDS: tuple[str, ...] = FAULT_TYPES + UNTRAINED_KINDS
SIGNED_KINDS = SIGNED | {"intermittent"}
SIZED_KINDS = SIGNED_KINDS | {"noise_burst"}  # the kinds with an amplitude
LOOP_SENSORS = ("N1", "N2")  # the controller reads them (rig/simulate.py)
SPILL_KINDS = ("short_circuit", "open_circuit", "stuck")  # on a loop sensor, they move the engine
TRAINED, UNTRAINED, TWO_SENSOR, HEALTHY, AMPLITUDE = range(5)  # the parts of a seed's key
RECORDINGS = "recordings"  # the folder of rig files: a diagnoser given it finds no tables among them
TRUTH_COLUMNS: tuple[str, ...] = (
    "recording",
    "sensor",
    "kind",
    "trained",  # one of FAULT_TYPES, the classes the models know
    "amplitude",  # relative, a magnitude; NaN for circuits and stuck
    "sign",
    "onset_s",
    "end_s",
    "frequency_hz",  # periodic only, else NaN
    "spill_over",  # an N1 or N2 circuit or stuck fault: it moves the engine through the controller
    "two_sensor",  # on a recording with faults on two sensors at once
    "hours",  # the engine's running hours
)


class CampaignParams(Strict):
    """What a blind campaign holds; the defaults are issue 14's benchmark with four times its events."""

    seed: int = Field(ge=0)  # of the whole campaign; no pipeline seed (check_seed)
    # per (sensor, fault type). At 40 each sensor has about 21 hours of faults on other sensors, so a
    # bound of 0.3 false alarms an hour there can be shown with one of them (0.23); at 10 (6.3 h), even
    # none bounds it at 0.48.
    events_per_combo: int = Field(default=40, ge=1)
    unknown_events: int = Field(default=10, ge=0)  # per (sensor, untrained kind)
    amplitude: Interval = Interval(min=0.0025, max=0.05)  # relative, log-uniform, below training's too
    healthy_hours: float = Field(default=30.0, ge=0)  # of simulated healthy recordings (0 for a rig's)
    campaign_hours: Interval = Interval(min=400.0, max=600.0)  # running hours a recording starts at
    two_sensor_share: float = Field(default=0.15, ge=0, lt=1)  # of the faulty recordings
    # A folder of the rig's healthy recordings to inject into (`injected.py`), and its md5 as DVC computes
    # it; None: the virtual rig simulates the campaign. A rig campaign's healthy running is its recordings.
    source: str | None = None
    source_md5: str | None = None

    @model_validator(mode="after")
    def _positive_amplitudes(self) -> CampaignParams:
        if self.amplitude.min <= 0:
            raise ValueError("amplitude.min must be above 0: amplitudes are drawn log-uniform")
        return self


def pipeline_seeds(params: Params) -> dict[str, int]:
    """Every seed the pipeline draws data or models from, by its params key."""
    return {
        "rig.seed": params.rig.seed,
        "rig.holdout_seed": params.rig.holdout_seed,
        "rig.plant.seed": params.rig.plant.seed,
        "predictor.seed": params.predictor.seed,
        "classifier.seed": params.classifier.seed,
        "residuals.injection.seed": params.residuals.injection.seed,
    }


def check_seed(seed: int, params: Params) -> None:
    """Refuse a campaign seed that the pipeline uses: a blind campaign shares no draw with training."""
    clash = [name for name, value in pipeline_seeds(params).items() if value == seed]
    if clash:
        raise ValueError(f"benchmark seed {seed} is {', '.join(clash)} too: choose a seed nothing else uses")


def campaign_rig(rig: RigParams, campaign: CampaignParams) -> RigParams:
    """The rig as the campaign runs it: the same unit (its scatter seed), the campaign's running hours."""
    plant = rig.plant.model_copy(update={"campaign_hours": campaign.campaign_hours})
    return rig.model_copy(update={"plant": plant})


def _van_der_corput(i: int) -> float:
    """Point i of the base-2 van der Corput sequence: its first n points spread over [0, 1) for every n."""
    point, scale = 0.0, 0.5
    while i:
        i, bit = divmod(i, 2)
        point += bit * scale
        scale /= 2
    return point


def _log_uniform(campaign: CampaignParams, u: float) -> float:
    lo, hi = campaign.amplitude.min, campaign.amplitude.max
    return lo * (hi / lo) ** u


def event_size(campaign: CampaignParams, sensor: str, kind: str, index: int) -> tuple[float, int]:
    """Amplitude and sign of event `index` of (sensor, kind): stratified log-uniform, signs in turn."""
    if kind not in SIZED_KINDS:
        return 0.0, 1
    signed = kind in SIGNED_KINDS
    sign = -1 if signed and index % 2 else 1
    key = (campaign.seed, AMPLITUDE, SENSORS.index(sensor), KINDS.index(kind), sign + 1)
    rotation = np.random.default_rng(key).random()
    return _log_uniform(campaign, (_van_der_corput(index // 2 if signed else index) + rotation) % 1), sign


def campaign_id(key: tuple[int, ...]) -> str:
    """A recording's blind name, from its key."""
    return "bench-" + hashlib.sha256(repr(key).encode()).hexdigest()[:8]


def _recording(key: tuple[int, ...], rng, events: list[FaultEvent], campaign) -> RecordingPlan:
    hours = campaign.campaign_hours.draw(rng)
    return RecordingPlan(campaign_id(key), "", int(rng.integers(2**31)), events, hours)


Items = list[tuple[str, str, int]]  # (sensor, kind, sign) of one recording, on different sensors
MakePlan = Callable[[tuple[int, ...], Items, list[float]], RecordingPlan]  # key, items, amplitudes


def block_plans(
    campaign: CampaignParams,
    part: int,
    kinds: tuple[str, ...],
    blocks: int,
    per_recording: int,
    make: MakePlan,
) -> list[RecordingPlan]:
    """Block b gives each sensor every kind once, as event b of its (sensor, kind), `per_recording` on a
    recording; `make` places one recording's items in time, on the engine or into a rig recording."""
    plans = []
    for block in range(blocks):
        rng = np.random.default_rng((campaign.seed, part, block))
        order = {s: rng.permutation(kinds) for s in SENSORS}
        recordings = []
        for row in range(len(kinds)):
            items = [(str(s), str(order[s][row])) for s in rng.permutation(SENSORS)]
            recordings += [items[i : i + per_recording] for i in range(0, len(items), per_recording)]
        for place, items in enumerate(recordings):
            sizes = [event_size(campaign, sensor, kind, block) for sensor, kind in items]
            signed = [(*item, sign) for item, (_, sign) in zip(items, sizes)]
            plans.append(make((campaign.seed, part, block, place), signed, [a for a, _ in sizes]))
    return plans


def sized(events: list[FaultEvent], amplitudes: list[float]) -> list[FaultEvent]:
    """The events at the campaign's amplitudes, where their kind has one."""
    return [replace(e, amplitude=a) if e.kind in SIZED_KINDS else e for e, a in zip(events, amplitudes)]


def two_sensor_events(
    rig: RigParams, faults: FaultParams, campaign: CampaignParams, rng: np.random.Generator
) -> list[FaultEvent]:
    """Faults on two sensors at once: the second starts inside the first's first half.

    No N1 or N2 circuit or stuck fault here: those run alone, so that their spill-over is scored.
    """
    sensors = [str(s) for s in rng.choice(SENSORS, 2, replace=False)]
    span = rig.duration_s - rig.warmup_s - GAP_S
    durations = [min(faults.duration_s.draw(rng), span / 2) for _ in sensors]
    lag = rng.uniform(0, 0.5) * durations[0]
    onset = rig.warmup_s + rng.uniform(0, span - max(durations[0], lag + durations[1]))
    events = []
    for sensor, start, duration in zip(sensors, (onset, onset + lag), durations):
        kinds = [k for k in FAULT_TYPES if not (sensor in LOOP_SENSORS and k in SPILL_KINDS)]
        kind = str(rng.choice(kinds))
        sign = int(rng.choice([-1, 1])) if kind in SIGNED_KINDS else 1
        amplitude = _log_uniform(campaign, rng.random())
        event = draw_fault(sensor, kind, round(start, 3), round(duration, 3), sign, faults, rng)
        events.append(replace(event, amplitude=amplitude) if kind in SIZED_KINDS else event)
    return events


def two_sensor_count(campaign: CampaignParams, faulty: int) -> int:
    """Two-sensor recordings beside `faulty` others, so that they are `two_sensor_share` of all faulty ones."""
    return round(campaign.two_sensor_share / (1 - campaign.two_sensor_share) * faulty)


def _overlapping(events: list[FaultEvent]) -> bool:
    return any(a.onset_s < b.end_s and b.onset_s < a.end_s for i, a in enumerate(events) for b in events[:i])


def truth_table(plans: list[RecordingPlan], closed_loop: bool = True) -> pd.DataFrame:
    """One row per event; amplitude (relative, a magnitude beside its sign) NaN where a kind has none.

    Injected open-loop (`closed_loop` False), no fault moves the engine, so none is spill-over.
    """
    rows = [
        {
            "recording": plan.recording_id,
            "sensor": e.sensor,
            "kind": e.kind,
            "trained": e.kind in FAULT_TYPES,
            "amplitude": e.amplitude if e.kind in SIZED_KINDS else np.nan,
            "sign": e.sign,
            "onset_s": e.onset_s,
            "end_s": round(e.end_s, 3),
            "frequency_hz": e.frequency_hz if e.kind == "periodic" else np.nan,
            "spill_over": closed_loop and e.sensor in LOOP_SENSORS and e.kind in SPILL_KINDS,
            "two_sensor": _overlapping(plan.faults),
            "hours": plan.hours,
        }
        for plan in plans
        for e in plan.faults
    ]
    return pd.DataFrame(rows, columns=list(TRUTH_COLUMNS))


def recordings_table(
    plans: list[RecordingPlan], duration_s: float | list[float], sources: list[str] | None = None
) -> pd.DataFrame:
    """One row per recording: its running hours, length, whether it is healthy or two-sensor, and (for a
    campaign injected into a rig's recordings) the recording it was made from."""
    table = pd.DataFrame(
        {
            "recording": [p.recording_id for p in plans],
            "hours": [p.hours for p in plans],
            "duration_s": duration_s,
            "healthy": [not p.faults for p in plans],
            "two_sensor": [_overlapping(p.faults) for p in plans],
            "events": [len(p.faults) for p in plans],
        }
    )
    return table if sources is None else table.assign(source=sources)


def plan_campaign(params: Params, campaign: CampaignParams) -> tuple[list[RecordingPlan], pd.DataFrame]:
    """Every recording of the campaign (ids `bench-<hash>`, no split) and the truth, one row per event."""
    check_seed(campaign.seed, params)
    rig, faults = campaign_rig(params.rig, campaign), params.faults

    def simulated(key: tuple[int, ...], items: Items, amplitudes: list[float]) -> RecordingPlan:
        rng = np.random.default_rng(key)
        return _recording(key, rng, sized(place_faults(rig, faults, items, rng), amplitudes), campaign)

    k = rig.faults_per_recording
    plans = block_plans(campaign, TRAINED, FAULT_TYPES, campaign.events_per_combo, k, simulated)
    plans += block_plans(campaign, UNTRAINED, UNTRAINED_KINDS, campaign.unknown_events, k, simulated)
    for i in range(two_sensor_count(campaign, len(plans))):
        key = (campaign.seed, TWO_SENSOR, i)
        rng = np.random.default_rng(key)
        plans.append(_recording(key, rng, two_sensor_events(rig, faults, campaign, rng), campaign))
    healthy = math.ceil(round(campaign.healthy_hours * 3600 / rig.duration_s, 6))
    for i in range(healthy):
        key = (campaign.seed, HEALTHY, i)
        plans.append(_recording(key, np.random.default_rng(key), [], campaign))
    check_unique(plans)
    return plans, truth_table(plans)


def check_unique(plans: list[RecordingPlan]) -> None:
    ids = [p.recording_id for p in plans]
    if len(set(ids)) != len(ids):
        raise ValueError("two recordings of the campaign drew the same id: choose another seed")


def write_campaign(
    params: Params, campaign: CampaignParams, out_dir: Path, progress=None, workers: int | None = None
) -> pd.DataFrame:
    """Simulate the campaign (in `workers` processes) and replace `out_dir` whole with it; returns the truth.

    `out_dir` gets `recordings/<id>.parquet` (blind: no `fault_*` columns), `truth.csv` (the events),
    `recordings.csv` (per recording: hours, duration_s, healthy, two_sensor, events) and `campaign.json`.
    """
    plans, truth = plan_campaign(params, campaign)
    rig = campaign_rig(params.rig, campaign)
    with atomic_dir(Path(out_dir)) as tmp:
        (tmp / RECORDINGS).mkdir()
        write_plans(
            plans, rig, params.faults, params.contract, tmp / RECORDINGS, progress, workers, blind=True
        )
        truth.to_csv(tmp / "truth.csv", index=False)
        recordings_table(plans, rig.duration_s).to_csv(tmp / "recordings.csv", index=False)
        (tmp / "campaign.json").write_text(campaign.model_dump_json(indent=2) + "\n")
    return truth
