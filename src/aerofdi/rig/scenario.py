"""The virtual rig's scenario: which recordings to make, which faults each carries, and their seeds.

Faults are spread so that every split holds every (sensor, fault type): block b of a split gives each
sensor every fault type once, in an order of its own, and its recordings carry `faults_per_recording`
faults on different sensors in separate time slots; bias, drift, spike and periodic faults take the sign
+ in even blocks and - in odd ones. A recording's content (its id, faults, running hours, throttle,
ambient and noise) is drawn from a seed keyed by (split seed, split, block, place in the block) or
(split seed, split, healthy index), never from a stream shared with other recordings: a scenario that
grows keeps every recording it had, bit for bit. Ids are bucketed by the same hash rule that ingestion
uses, so the split never depends on a recording's content; the holdout set comes from its own seed,
under `holdout/`.
"""

from __future__ import annotations

import hashlib
import itertools
from collections.abc import Iterator
from concurrent.futures import as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi.channels import SAMPLE_RATE_HZ, SENSORS, fault_column
from aerofdi.config import SPLITS, ContractParams, FaultParams, RigParams, SplitParams
from aerofdi.data.splits import HOLDOUT_FOLDER, split_of
from aerofdi.rig import plant
from aerofdi.rig.faults import FaultEvent, draw_fault, fault_overlay
from aerofdi.rig.sensors import relative_noise
from aerofdi.rig.simulate import Conditions, recordings_frames, simulate_batch
from aerofdi.rig.throttle import pla_profile
from aerofdi.workers import available_cores, process_pool

SIGNED = {"bias", "drift", "spike", "periodic"}
# Recordings are simulated together, as many as make about this many samples: the loop's cost per time
# step is mostly Python's, the same for 64 recordings as for 256 (252 five-minute recordings: 57 s in
# batches of 64, 27 s in one); the bound on samples bounds the memory (2.6 GB at this size), shared
# among the processes that simulate batches side by side.
BATCH_SAMPLES = 256 * 12_000
GAP_S = 5.0  # margin between fault slots
FAULTY, HEALTHY = 0, 1  # the kinds of recording in a seed's key


@dataclass
class RecordingPlan:
    recording_id: str
    split: str
    seed: int  # of its throttle profile, ambient and noise
    faults: list[FaultEvent] = field(default_factory=list)
    hours: float = 0.0  # the engine's running hours when the recording starts


def place_faults(
    rig: RigParams, faults: FaultParams, items: list[tuple[str, str, int]], rng: np.random.Generator
) -> list[FaultEvent]:
    """One recording's faults: each (sensor, kind, sign) of `items` (different sensors) in a time slot."""
    slot = (rig.duration_s - rig.warmup_s) / max(len(items), 1)
    events = []
    for i, (sensor, kind, sign) in enumerate(items):
        duration = min(faults.duration_s.draw(rng), slot - GAP_S)
        if duration <= 0:
            raise ValueError("recordings are too short for faults_per_recording fault slots")
        onset = rig.warmup_s + i * slot + rng.uniform(0, slot - GAP_S - duration)
        events.append(draw_fault(sensor, kind, round(onset, 3), round(duration, 3), sign, faults, rng))
    return events


def _block(rig: RigParams, key: tuple[int, ...], block: int) -> list[list[tuple[str, str, int]]]:
    """The recordings of one block: every (sensor, fault type) once, grouped on different sensors."""
    rng = np.random.default_rng((*key, FAULTY, block))
    order = {s: rng.permutation(rig.fault_types) for s in rig.sensors}
    sign = 1 if block % 2 == 0 else -1
    recordings = []
    for row in range(len(rig.fault_types)):
        sensors = [str(s) for s in rng.permutation(rig.sensors)]
        items = [(s, str(order[s][row]), sign if order[s][row] in SIGNED else 1) for s in sensors]
        k = rig.faults_per_recording
        recordings += [items[i : i + k] for i in range(0, len(items), k)]
    return recordings


def _recording_id(split: str, key: tuple[int, ...], split_params: SplitParams) -> str:
    """A stable id from the recording's key; outside the holdout, the first that hashes into `split`."""
    for attempt in range(100_000):
        digest = hashlib.sha256(repr((key, attempt)).encode()).hexdigest()[:8]
        if split == "holdout":
            return f"{HOLDOUT_FOLDER}/rig-{digest}"
        if split_of(f"rig-{digest}", split_params) == split:
            return f"rig-{digest}"
    raise ValueError(f"no recording id hashes into split {split!r}: is its share 0?")


def _plan(rig, faults, split_params, split, key, items) -> RecordingPlan:
    rng = np.random.default_rng(key)
    events = place_faults(rig, faults, items, rng)
    hours = rig.plant.campaign_hours.draw(rng)
    return RecordingPlan(
        _recording_id(split, key, split_params), split, int(rng.integers(2**31)), events, hours
    )


def plan_scenario(rig: RigParams, faults: FaultParams, split_params: SplitParams) -> list[RecordingPlan]:
    """Every recording of the scenario with its split, seed and faults (`split_params`: ingestion's rule)."""
    plans: list[RecordingPlan] = []
    for code, split in enumerate(SPLITS):
        key = (rig.holdout_seed if split == "holdout" else rig.seed, code)
        for block in range(getattr(rig.recordings_per_fault, split)):
            for place, items in enumerate(_block(rig, key, block)):
                plans.append(_plan(rig, faults, split_params, split, (*key, FAULTY, block, place), items))
        for i in range(getattr(rig.healthy_recordings, split)):
            plans.append(_plan(rig, faults, split_params, split, (*key, HEALTHY, i), []))
    ids = [p.recording_id for p in plans]
    if len(set(ids)) != len(ids):
        raise ValueError("two recordings of the scenario drew the same id")
    return plans


def _conditions(plans: list[RecordingPlan], rig: RigParams, n_t: int, dt: float):
    """Throttle profiles and conditions of a batch, each recording's from its own seed."""
    unit = plant.production_unit(rig.plant)
    ambient_params = None if rig.plant.nominal else rig.ambient
    pla, ambient, noise, input_noise = [], [], [], []
    for p in plans:
        throttle, weather, sensing = (
            np.random.default_rng(s) for s in np.random.SeedSequence(p.seed).spawn(3)
        )
        pla.append(pla_profile(n_t, dt, rig.pla, throttle))
        ambient.append(plant.ambient_history(ambient_params, n_t, dt, weather))
        sensor_noise, actuator_noise = relative_noise(rig.transducers, n_t, dt, sensing)
        noise.append(sensor_noise)
        input_noise.append(actuator_noise)
    health = plant.health(unit, rig.plant, np.array([p.hours for p in plans]))
    conditions = Conditions(np.stack(ambient), np.stack(noise), np.stack(input_noise), health)
    return np.stack(pla), conditions


def simulate_scenario(
    plans: list[RecordingPlan], rig: RigParams, faults: FaultParams, contract: ContractParams
) -> Iterator[tuple[RecordingPlan, pd.DataFrame]]:
    """Simulate the planned recordings in batches; yields each plan with its contract-shaped frame."""
    dt = 1.0 / SAMPLE_RATE_HZ
    n_t = round(rig.duration_s * SAMPLE_RATE_HZ)
    time = np.arange(n_t) * dt
    lo = np.array([contract.sensor_range[s].min for s in SENSORS])
    hi = np.array([contract.sensor_range[s].max for s in SENSORS])
    size = max(1, BATCH_SAMPLES // n_t)
    for start in range(0, len(plans), size):
        batch = plans[start : start + size]
        pla, conditions = _conditions(batch, rig, n_t, dt)
        overlays = [fault_overlay(p.faults, time, contract, faults.spike_rate) for p in batch]
        columns = simulate_batch(pla, overlays, conditions, rig.transducers, lo, hi, dt)
        yield from zip(batch, recordings_frames(pla, overlays, dt, columns))


def write_scenario(
    rig: RigParams,
    faults: FaultParams,
    contract: ContractParams,
    split_params: SplitParams,
    out_dir: Path,
    progress=None,
    workers: int | None = None,
) -> list[RecordingPlan]:
    """Simulate the scenario and write one Parquet rig file per recording under out_dir."""
    plans = plan_scenario(rig, faults, split_params)
    write_plans(plans, rig, faults, contract, out_dir, progress, workers)
    return plans


def write_plans(
    plans: list[RecordingPlan],
    rig: RigParams,
    faults: FaultParams,
    contract: ContractParams,
    out_dir: Path,
    progress=None,
    workers: int | None = None,
    blind: bool = False,
) -> None:
    """Simulate `plans` and write `<out_dir>/<recording id>.parquet` of each (`blind`: without the fault
    labels), calling progress(done, total) as each batch is written.

    The batches run in `workers` processes (default: the cores this process may use). A recording's
    file does not depend on its batch (each draws from its own seed, and the batch is computed
    element-wise across recordings), so the files are the same bits for any number of workers.
    """
    workers = workers or available_cores()
    batches = balanced_batches(plans, round(rig.duration_s * SAMPLE_RATE_HZ), workers)
    job = (rig, faults, contract, out_dir, blind)
    if workers == 1 or len(batches) <= 1:
        _report((_write_batch(batch, *job) for batch in batches), len(plans), progress)
        return
    with process_pool(min(workers, len(batches))) as pool:
        futures = [pool.submit(_write_batch, batch, *job) for batch in batches]
        _report((future.result() for future in as_completed(futures)), len(plans), progress)


def balanced_batches(plans: list, n_t: int, workers: int) -> list[list]:
    """`plans` cut into equal consecutive batches, as many as a multiple of `workers` (one each where the
    plans are fewer), so that the workers finish together; the `workers` batches that run at once hold
    at most BATCH_SAMPLES samples together."""
    if not plans:
        return []
    size = max(1, BATCH_SAMPLES // n_t // workers)
    needed = -(-len(plans) // size)  # the fewest batches within the memory bound
    count = min(len(plans), -(-needed // workers) * workers)
    edges = np.linspace(0, len(plans), count + 1).round().astype(int)
    return [plans[a:b] for a, b in itertools.pairwise(edges)]


def _write_batch(
    plans: list[RecordingPlan],
    rig: RigParams,
    faults: FaultParams,
    contract: ContractParams,
    out_dir: Path,
    blind: bool,
) -> int:
    """Simulate one batch and write its files; how many it wrote."""
    from aerofdi.data.recordings import write_recording

    labels = [fault_column(s) for s in SENSORS] if blind else []
    for plan, frame in simulate_scenario(plans, rig, faults, contract):
        path = out_dir / f"{plan.recording_id}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_recording(frame.drop(columns=labels), path)
    return len(plans)


def _report(written: Iterator[int], total: int, progress) -> None:
    """Calls progress(done, total) as each batch's files are written."""
    done = 0
    for count in written:
        done += count
        if progress:
            progress(done, total)
