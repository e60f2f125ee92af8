"""Labels for rig data that has none: the project's injector applied open-loop to recorded readings.

Open-loop: the fault is added to the recorded reading after the fact, so (unlike the virtual rig, where
the controller reads the faulty value) the engine never reacts to it. Each recording gets
`per_recording` faults in disjoint, equal time slots after `warmup_s`; the (sensor, fault type) pairs
are dealt from a seeded deck of every pair, in rounds of distinct sensors and distinct types, so the
classes stay balanced across the recordings.
Where the frame has no truth column, the reading before injection becomes `true_<sensor>` (noise
included): `reading - truth` is then exactly the injected deviation.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import pandas as pd

from aerofdi.channels import FAULT_TYPES, NORMAL, SENSORS, fault_column, true_column
from aerofdi.config import ContractParams, FaultParams
from aerofdi.rig.faults import FaultEvent, draw_fault, inject


def has_fault_labels(frame: pd.DataFrame) -> bool:
    """Whether any sample of the frame carries a fault label."""
    labels = [fault_column(s) for s in SENSORS if fault_column(s) in frame.columns]
    return bool(labels) and bool((frame[labels] != NORMAL).to_numpy().any())


def _deck(sensors: list[str], kinds: list[str], rng: np.random.Generator) -> list[tuple[str, str]]:
    """Every (sensor, kind) pair once, in rounds (i, i + r mod K): a round has distinct sensors and kinds."""
    s_perm, k_perm, rounds = (rng.permutation(n) for n in (len(sensors), len(kinds), len(kinds)))
    order = sorted(
        itertools.product(range(len(sensors)), range(len(kinds))),
        key=lambda ij: (rounds[(ij[1] - ij[0]) % len(kinds)], ij[0]),
    )
    return [(sensors[s_perm[i]], kinds[k_perm[j]]) for i, j in order]


def _slots(time: np.ndarray, per_recording: int, warmup_s: float) -> list[tuple[float, float]]:
    t0, t1 = float(time[0]) + warmup_s, float(time[-1])
    if t1 <= t0:
        raise ValueError(f"recording of {time[-1] - time[0]:.1f} s is shorter than the warm-up")
    edges = np.linspace(t0, t1, per_recording + 1)
    return list(itertools.pairwise(edges))


def inject_faults(
    frame: pd.DataFrame,
    sensors,
    fault_params: FaultParams,
    contract: ContractParams,
    rng: np.random.Generator,
    per_recording: int = 2,
    kinds=FAULT_TYPES,
    warmup_s: float = 0.0,
    pairs: Sequence[tuple[str, str]] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Inject faults into unlabeled recordings (physical units); returns the faulty frame and the events.

    The frame needs `recording`, `time` and every sensor column; its labels, if any, must all be normal.
    Events: one row per fault (recording plus the FaultEvent fields); labels are the injector's own.
    `pairs`, when given, are the (sensor, type) faults to deal, in order, one per slot (a top-up), instead
    of the balanced deck of every pair of `sensors` and `kinds`; slots after the last stay healthy.
    """
    missing = {"recording", "time", *SENSORS} - set(frame.columns)
    if missing:
        raise ValueError(f"frame lacks columns {sorted(missing)}")
    if has_fault_labels(frame):
        raise ValueError("frame already carries fault labels: inject only into unlabeled recordings")
    if pairs is not None:
        sensors, kinds = sorted({s for s, _ in pairs}), sorted({k for _, k in pairs})
    unknown = set(sensors) - set(SENSORS) | set(kinds) - set(FAULT_TYPES)
    if unknown:
        raise ValueError(f"unknown sensors or fault types: {sorted(unknown)}")
    out = frame.copy()
    for s in SENSORS:
        if true_column(s) not in out.columns:
            out[true_column(s)] = out[s].astype(float)
        out[fault_column(s)] = NORMAL
    groups = list(out.groupby("recording", sort=False).indices.items())
    dealt = iter(pairs) if pairs is not None else itertools.cycle(_deck(list(sensors), list(kinds), rng))
    rows = []
    readings = out[list(SENSORS)].to_numpy(float, copy=True)
    labels = out[[fault_column(s) for s in SENSORS]].to_numpy(object, copy=True)
    for recording, idx in groups:
        time = out["time"].to_numpy(float)[idx]
        mine: list[FaultEvent] = []
        for lo, hi in _slots(time, per_recording, warmup_s):
            pair = next(dealt, None)
            if pair is None:
                break
            sensor, kind = pair
            duration = min(fault_params.duration_s.draw(rng), hi - lo)
            onset = float(rng.uniform(lo, hi - duration))
            sign = int(rng.choice([-1, 1]))
            mine.append(draw_fault(sensor, kind, onset, duration, sign, fault_params, rng))
        readings[idx], labels[idx] = inject(readings[idx], time, mine, contract, fault_params.spike_rate)
        rows += [{"recording": recording, **e.to_dict()} for e in mine]
    out[list(SENSORS)] = readings
    out[[fault_column(s) for s in SENSORS]] = labels
    return out, pd.DataFrame(rows)
