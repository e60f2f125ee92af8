"""Residual frames of every split from any predictor's output (the residual stage's and the studies' rule).

Rig data without fault labels gets faults injected open-loop into its measured sensor signals first
(`residuals.injection`), with the virtual rig's injector, so the classifiers have labelled windows.
The injection is seeded per split, so every predictor's residuals carry the same faults.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import pandas as pd

from aerofdi.channels import SENSORS
from aerofdi.classifier.injection import has_fault_labels, inject_faults
from aerofdi.classifier.params import InjectionParams
from aerofdi.classifier.windows import residual_frame
from aerofdi.config import SPLITS, ContractParams, FaultParams
from aerofdi.data.normalise import Scaler


def residual_frames(
    frames: Mapping[str, pd.DataFrame],
    predicted: Mapping[str, pd.DataFrame],
    injection: InjectionParams,
    faults: FaultParams,
    contract: ContractParams,
    scaler: Scaler,
    predicted_column: Callable[[str], str],
) -> tuple[dict[str, pd.DataFrame], list[pd.DataFrame]]:
    """Residual frame of each split (processed frames, row-aligned predictions) and the injected faults.

    The prediction reads only the inputs and the physics, so it is made before the injection:
    a sensor fault cannot reach it.
    """
    inject = injection.mode == "auto" and not any(has_fault_labels(f) for f in frames.values() if len(f))
    out, events = {}, []
    for split, frame in frames.items():
        if inject and len(frame):
            rng = np.random.default_rng([injection.seed, SPLITS.index(split)])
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
        out[split] = residual_frame(frame, predicted[split], predicted_column=predicted_column)
    return out, events
