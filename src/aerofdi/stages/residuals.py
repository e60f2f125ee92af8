"""Stage `residuals`: r = y − ŷ per sensor (Eq. 15) for every recording of every split, from the predictor.

Rig data without fault labels gets faults injected open-loop into its measured sensor signals first
(`residuals.injection`), with the virtual rig's injector, so the classifiers have labelled windows.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import torch

from aerofdi import paths
from aerofdi.channels import SENSORS, true_column
from aerofdi.config import SPLITS, load_params
from aerofdi.diagnosis.injection import has_fault_labels, inject_faults
from aerofdi.diagnosis.windows import residual_frame
from aerofdi.normalise import Scaler
from aerofdi.predictor.data import load_split
from aerofdi.predictor.model import PredictorFileError, load_predictor
from aerofdi.predictor.predict import predict_recordings, prediction_column
from aerofdi.predictor.train import HPARAMS, WEIGHTS
from aerofdi.stages import atomic_dir, run


def main() -> None:
    params = load_params(paths.PARAMS)
    if params.predictor.trainer.threads:  # two threads on busy cores run many times slower than one
        torch.set_num_threads(params.predictor.trainer.threads)
    scaler = Scaler.from_json(paths.SCALER)
    module = load_predictor(paths.PREDICTOR / WEIGHTS, paths.PREDICTOR / HPARAMS)
    frames = {s: load_split(paths.PROCESSED, paths.PHYSICS, s, scaler) for s in SPLITS}
    injection = params.residuals.injection
    inject = injection.mode == "auto" and not any(has_fault_labels(f) for f in frames.values() if len(f))
    p = params.predictor.predict
    events = []
    with atomic_dir(paths.RESIDUALS) as out:
        for i, split in enumerate(SPLITS):
            frame = frames[split]
            # The prediction reads only the inputs and the physics: a sensor fault cannot reach it.
            predicted = predict_recordings(module, frame, p.chunk, p.warmup, p.batch_chunks)
            if inject and len(frame):
                rng = np.random.default_rng([injection.seed, i])
                physical, injected = inject_faults(
                    _rescaled(frame, scaler, to_physical=True), SENSORS, params.faults, params.contract,
                    rng, per_recording=injection.per_recording, warmup_s=injection.warmup_s,
                )
                frame = _rescaled(physical, scaler, to_physical=False)
                events.append(injected.assign(split=split))
            residual_frame(frame, predicted, predicted_column=prediction_column).to_parquet(
                paths.split_file(out, split), index=False
            )
        if events:
            (out / "injected_faults.json").write_text(
                json.dumps(pd.concat(events).to_dict(orient="records"), indent=1) + "\n"
            )
    print(f"residuals: {sum(len(f) for f in frames.values())} samples" + (", faults injected" if inject else ""))


def _rescaled(frame: pd.DataFrame, scaler: Scaler, to_physical: bool) -> pd.DataFrame:
    """Sensor readings and truth between z-scores and physical units: the injector is relative to the reading."""
    out = frame.copy()
    for s in SENSORS:
        for column in (s, true_column(s)):
            if column in out:
                mean, std = scaler.mean[s], scaler.std[s]
                out[column] = out[column] * std + mean if to_physical else (out[column] - mean) / std
    return out


if __name__ == "__main__":
    run("residuals", main, (PredictorFileError, ValueError))
