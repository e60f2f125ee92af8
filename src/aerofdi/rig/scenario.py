"""The virtual rig's scenario: which recordings to make, which faults each carries, and their seeds.

Faults are spread so that every split holds every (sensor, fault type): each recording carries up to
`faults_per_recording` faults on different sensors in separate time slots, and bias, drift, spike and
periodic faults alternate in sign. Recording ids are drawn first and bucketed by the same hash rule that
ingestion uses, so the split never depends on a recording's content. The holdout set comes from its own
seed, under `holdout/`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi.channels import SAMPLE_RATE_HZ, SENSORS
from aerofdi.config import ContractParams, FaultParams, RigParams, SplitParams
from aerofdi.data.splits import HOLDOUT_FOLDER, split_of
from aerofdi.rig.faults import FaultEvent, draw_fault, fault_overlay
from aerofdi.rig.simulate import recordings_frames, simulate_batch
from aerofdi.rig.throttle import pla_profile

SIGNED = {"bias", "drift", "spike", "periodic"}
BATCH = 64  # recordings simulated together
GAP_S = 5.0  # margin between fault slots


@dataclass
class RecordingPlan:
    recording_id: str
    split: str
    seed: int
    faults: list[FaultEvent] = field(default_factory=list)


def _fault_queue(rig: RigParams, per_combo: int, rng: np.random.Generator) -> dict[str, list]:
    """For each sensor, a shuffled list of (kind, sign) instances to place."""
    queue = {}
    for sensor in rig.sensors:
        items = [
            (kind, 1 if i % 2 == 0 or kind not in SIGNED else -1)
            for kind in rig.fault_types
            for i in range(per_combo)
        ]
        rng.shuffle(items)
        queue[sensor] = items
    return queue


def place_faults(
    rig: RigParams, faults: FaultParams, queue: dict[str, list], rng: np.random.Generator
) -> list[FaultEvent]:
    """Take faults for one recording from the sensors with most left, one per time slot."""
    k = min(rig.faults_per_recording, sum(1 for q in queue.values() if q))
    by_need = sorted(queue, key=lambda s: (-len(queue[s]), rng.random()))
    chosen = [s for s in by_need if queue[s]][:k]
    slot = (rig.duration_s - rig.warmup_s) / max(k, 1)
    events = []
    for i, sensor in enumerate(rng.permutation(chosen)):
        kind, sign = queue[sensor].pop()
        duration = min(faults.duration_s.draw(rng), slot - GAP_S)
        if duration <= 0:
            raise ValueError("recordings are too short for faults_per_recording fault slots")
        onset = rig.warmup_s + i * slot + rng.uniform(0, slot - GAP_S - duration)
        events.append(draw_fault(str(sensor), kind, round(onset, 3), round(duration, 3), sign, faults, rng))
    return events


def plan_scenario(rig: RigParams, faults: FaultParams, split_params: SplitParams) -> list[RecordingPlan]:
    """Every recording of the scenario with its split, seed and faults (`split_params`: ingestion's rule)."""
    plans: list[RecordingPlan] = []
    for pool, seed in (("main", rig.seed), (HOLDOUT_FOLDER, rig.holdout_seed)):
        rng = np.random.default_rng(seed)
        splits = ["train", "val", "test"] if pool == "main" else ["holdout"]
        for split in splits:
            queue = _fault_queue(rig, getattr(rig.recordings_per_fault, split), rng)
            wanted: list[list[FaultEvent]] = []
            while any(queue.values()):
                wanted.append(place_faults(rig, faults, queue, rng))
            wanted += [[] for _ in range(getattr(rig.healthy_recordings, split))]
            rng.shuffle(wanted)
            ids = _ids_in_split(pool, split, len(wanted), split_params)
            for rec_id, events in zip(ids, wanted):
                plans.append(RecordingPlan(rec_id, split, int(rng.integers(2**31)), events))
    return plans


def _ids_in_split(pool: str, split: str, n: int, split_params: SplitParams) -> list[str]:
    """The first n ids of the pool whose hash puts them in `split` (each split's are its own)."""
    prefix = f"{HOLDOUT_FOLDER}/rig" if pool == HOLDOUT_FOLDER else "rig"
    ids, i = [], 0
    while len(ids) < n:
        rec_id = f"{prefix}-{i:04d}"
        if split_of(rec_id, split_params) == split:
            ids.append(rec_id)
        i += 1
    return ids


def simulate_scenario(
    plans: list[RecordingPlan], rig: RigParams, faults: FaultParams, contract: ContractParams
) -> Iterator[tuple[RecordingPlan, pd.DataFrame]]:
    """Simulate the planned recordings in batches; yields each plan with its contract-shaped frame."""
    dt = 1.0 / SAMPLE_RATE_HZ
    n_t = round(rig.duration_s * SAMPLE_RATE_HZ)
    time = np.arange(n_t) * dt
    lo = np.array([contract.sensor_range[s].min for s in SENSORS])
    hi = np.array([contract.sensor_range[s].max for s in SENSORS])
    for start in range(0, len(plans), BATCH):
        batch = plans[start : start + BATCH]
        rngs = [np.random.default_rng(p.seed) for p in batch]
        pla = np.stack([pla_profile(n_t, dt, rig.pla, r) for r in rngs])
        overlays = [fault_overlay(p.faults, time, contract, faults.spike_rate) for p in batch]
        noise_rng = np.random.default_rng([p.seed for p in batch])
        columns = simulate_batch(pla, overlays, dt, lo, hi, noise_rng)
        yield from zip(batch, recordings_frames(pla, overlays, dt, columns))


def write_scenario(
    rig: RigParams,
    faults: FaultParams,
    contract: ContractParams,
    split_params: SplitParams,
    out_dir: Path,
    progress=None,
) -> list[RecordingPlan]:
    """Simulate the scenario and write one Parquet rig file per recording under out_dir."""
    from aerofdi.data.recordings import write_recording

    plans = plan_scenario(rig, faults, split_params)
    for i, (plan, frame) in enumerate(simulate_scenario(plans, rig, faults, contract)):
        path = out_dir / f"{plan.recording_id}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_recording(frame, path)
        if progress:
            progress(i + 1, len(plans))
    return plans
