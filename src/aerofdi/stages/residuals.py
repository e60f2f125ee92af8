"""Stage `residuals`: r = y − ŷ per sensor (Eq. 15) for every recording of every split, from the predictor.

Rig data without fault labels gets faults injected open-loop first, and a labelled rig's train and val
splits are topped up where a (sensor, type) has too few events (see aerofdi.classifier.residuals);
`reports/metrics/residuals.json` counts the events recorded and injected.
"""

from __future__ import annotations

import json

import pandas as pd
import torch

from aerofdi import paths
from aerofdi.channels import FAULT_TYPES, SENSORS, prediction_column
from aerofdi.classifier.residuals import event_counts, residual_frames
from aerofdi.config import SPLITS, load_params
from aerofdi.data.normalise import Scaler
from aerofdi.predictor.data import load_split
from aerofdi.predictor.model import HPARAMS, WEIGHTS, PredictorFileError, load_predictor
from aerofdi.predictor.predict import predict_recordings
from aerofdi.stages import atomic_dir, run, write_json


def main() -> None:
    params = load_params(paths.PARAMS)
    if params.predictor.trainer.threads:  # two threads on busy cores run many times slower than one
        torch.set_num_threads(params.predictor.trainer.threads)
    scaler = Scaler.from_json(paths.SCALER)
    module = load_predictor(paths.PREDICTOR / WEIGHTS, paths.PREDICTOR / HPARAMS)
    frames = {s: load_split(paths.PROCESSED, paths.PHYSICS, s, scaler) for s in SPLITS}
    p = params.predictor.predict
    predicted = {
        s: predict_recordings(module, f, p.chunk, p.warmup, p.batch_chunks) for s, f in frames.items()
    }
    residuals, events = residual_frames(
        frames,
        predicted,
        params.residuals.injection,
        params.residuals.baseline,
        params.residuals.window,
        params.faults,
        params.contract,
        scaler,
        prediction_column,
    )
    with atomic_dir(paths.RESIDUALS) as out:
        for split, frame in residuals.items():
            frame.to_parquet(paths.split_file(out, split), index=False)
        if events:
            (out / "injected_faults.json").write_text(
                json.dumps(pd.concat(events).to_dict(orient="records"), indent=1) + "\n"
            )
    injected = pd.concat(events) if events else pd.DataFrame(columns=["split", "sensor", "kind"])
    write_json(paths.METRICS / "residuals.json", event_report(frames, injected))
    print(
        f"residuals: {sum(len(f) for f in frames.values())} samples"
        + (f", {len(injected)} fault events injected" if len(injected) else "")
    )


def event_report(frames: dict[str, pd.DataFrame], injected: pd.DataFrame) -> dict:
    """Per split, sensor and fault type: the events the recordings carry and those injected."""
    report = {}
    for split, frame in frames.items():
        recorded = event_counts(frame)
        added = injected[injected["split"] == split].groupby(["sensor", "kind"]).size()
        report[split] = {
            s: {k: {"recorded": recorded[s][k], "injected": int(added.get((s, k), 0))} for k in FAULT_TYPES}
            for s in SENSORS
        }
    return report


if __name__ == "__main__":
    run("residuals", main, (PredictorFileError, ValueError))
