"""Residual frames of every split from any predictor's output (the residual stage's and the studies' rule).

Rig data without fault labels gets faults injected open-loop into its measured sensor signals first
(`residuals.injection`), with the virtual rig's injector, so the classifiers have labelled windows.
Labelled rig data whose training or validation split lacks events of a (sensor, type) is topped up:
copies of the split's healthy recordings carry the missing faults, injected the same way. The injection
is seeded per split, so every predictor's residuals carry the same faults.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from functools import partial

import numpy as np
import pandas as pd

from aerofdi.benchmark.scoring import fault_events
from aerofdi.channels import FAULT_TYPES, NORMAL, SENSORS, fault_column
from aerofdi.classifier.injection import has_fault_labels, inject_faults
from aerofdi.classifier.params import BaselineParams, InjectionParams
from aerofdi.classifier.windows import Baseline, remove_baseline, residual_frame
from aerofdi.config import SPLITS, ContractParams, FaultParams
from aerofdi.data.normalise import Scaler

# The splits a model learns from and is chosen on; test and holdout stay as recorded.
TOPPED_UP = ("train", "val")
COPY_MARK = "~top-up-"  # a topped-up copy is `<recording>~top-up-<k>`


def event_counts(frame: pd.DataFrame) -> dict[str, dict[str, int]]:
    """Labelled fault events per sensor and type, as the benchmark counts them (`fault_events`)."""
    counts = {s: dict.fromkeys(FAULT_TYPES, 0) for s in SENSORS}
    for _, recording in frame.groupby("recording", sort=False):
        for sensor in SENSORS:
            for kind, _, _ in fault_events(recording, sensor):
                counts[sensor][kind] += 1
    return counts


def _deficit_copies(
    counts: dict[str, dict[str, int]], target: int, per_copy: int
) -> list[list[tuple[str, str]]]:
    """The (sensor, type) pairs each copy gets: round r holds the pairs short of r + 1 events, so no copy
    carries one pair twice (two runs of one label could touch and count as one)."""
    copies = []
    for r in range(target):
        short = [(s, k) for s in SENSORS for k in FAULT_TYPES if counts[s][k] <= r]
        copies += [short[i : i + per_copy] for i in range(0, len(short), per_copy)]
    return copies


def top_up(
    split: str,
    frame: pd.DataFrame,
    predicted: pd.DataFrame,
    injection: InjectionParams,
    faults: FaultParams,
    contract: ContractParams,
    scaler: Scaler,
    rng: np.random.Generator,
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """The split with injected faults in copies of its healthy recordings, until every (sensor, type) has
    `injection.top_up` events; its predictions likewise; the injected events.

    A copy repeats a recording wholly normal on every sensor, so its prediction is the original's and only
    the injected faults are new; the recorded recordings stay as they were. A split without such a
    recording is returned as it is, with a warning.
    """
    plan = _deficit_copies(event_counts(frame), injection.top_up, injection.per_recording)
    if not plan:
        return frame, predicted, pd.DataFrame()
    labels = [fault_column(s) for s in SENSORS]
    healthy = [r for r, g in frame.groupby("recording", sort=False) if (g[labels] == NORMAL).to_numpy().all()]
    if not healthy:  # a split drawn by hash can come out without one: go on with what it has, and say so
        warnings.warn(
            f"{split}: {sum(map(len, plan))} fault events short of residuals.injection.top_up "
            f"{injection.top_up} per sensor and type, and no healthy recording to copy: the split stays as "
            "recorded (a healthy recording in it would fill them)",
            stacklevel=2,
        )
        return frame, predicted, pd.DataFrame()
    rows = frame.groupby("recording", sort=False).indices
    copies, predictions, events = [], [], []
    for k, pairs in enumerate(plan):
        source = healthy[k % len(healthy)]
        name = f"{source}{COPY_MARK}{k}"
        physical = scaler.to_physical(frame.iloc[rows[source]].assign(recording=name))
        injected, mine = inject_faults(
            physical, SENSORS, faults, contract, rng, len(pairs), warmup_s=injection.warmup_s, pairs=pairs
        )
        copies.append(scaler.transform(injected)[frame.columns])
        predictions.append(predicted.iloc[rows[source]].assign(recording=name))
        events.append(mine)
    return (
        pd.concat([frame, *copies], ignore_index=True),
        pd.concat([predicted, *predictions], ignore_index=True),
        pd.concat(events, ignore_index=True),
    )


def residual_frames(
    frames: Mapping[str, pd.DataFrame],
    predicted: Mapping[str, pd.DataFrame],
    injection: InjectionParams,
    baseline: BaselineParams,
    window: int,
    faults: FaultParams,
    contract: ContractParams,
    scaler: Scaler,
    predicted_column: Callable[[str], str],
) -> tuple[dict[str, pd.DataFrame], list[pd.DataFrame]]:
    """Residual frame of each split (processed frames, row-aligned predictions), each recording's healthy
    level and gain removed (`baseline`, the gain a `window` behind), and the injected faults.

    The prediction reads only the inputs and the physics, so it is made before the injection:
    a sensor fault cannot reach it. Unlabelled data is injected throughout; labelled data is topped up
    (`top_up`) in the splits of TOPPED_UP.
    """
    of_recording = partial(Baseline.of, baseline, contract.sample_rate_hz, window)
    inject = injection.mode == "auto" and not any(has_fault_labels(f) for f in frames.values() if len(f))
    out, events = {}, []
    for split, frame in frames.items():
        rng = np.random.default_rng([injection.seed, SPLITS.index(split)])
        prediction = predicted[split]
        if inject and len(frame):
            physical, injected = inject_faults(
                scaler.to_physical(frame),
                SENSORS,
                faults,
                contract,
                rng,
                per_recording=injection.per_recording,
                warmup_s=injection.warmup_s,
            )
            frame = scaler.transform(physical)  # the injector is relative to the reading
            events.append(injected.assign(split=split))
        elif injection.mode == "auto" and injection.top_up and split in TOPPED_UP and len(frame):
            frame, prediction, injected = top_up(
                split, frame, prediction, injection, faults, contract, scaler, rng
            )
            if len(injected):
                events.append(injected.assign(split=split))
        residuals = residual_frame(frame, prediction, predicted_column=predicted_column)
        values = prediction[[predicted_column(s) for s in SENSORS]].to_numpy(float)
        out[split] = remove_baseline(residuals, of_recording, values)
    return out, events
