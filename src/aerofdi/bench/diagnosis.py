"""Diagnosis speed: hours of 40 Hz recording end to end, per step, against the models' arithmetic floor.

The recording is the holdout recordings (a rig without a holdout: the test split's) laid end to end
on one time base (real engine data, not a synthetic signal) and repeated to the length asked for. Each
step of `Diagnoser.diagnose` is timed. The floor is the trained models' floating-point operations per
sample (LSTM gates, the CNNs' convolutions and fully connected layers, counted from their shapes) at the
machine's float32 matrix-product rate.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi import paths
from aerofdi.channels import SAMPLE_RATE_HZ

HOURS = (1 / 6, 1.0, 10.0)


def long_recording(holdout: pd.DataFrame, hours: float) -> pd.DataFrame:
    """The holdout recordings end to end, repeated to `hours`, with one continuous time base."""
    n = round(hours * 3600 * SAMPLE_RATE_HZ)
    rows = np.resize(np.arange(len(holdout)), n)
    frame = holdout.iloc[rows].reset_index(drop=True)
    return frame.assign(time=np.arange(n) / SAMPLE_RATE_HZ, recording="bench")


def predictor_flops_per_sample(module, chunk: int, warmup: int) -> float:
    """Multiply-adds x 2 of the predictor (a PredictorModule) per predicted sample, warm-up included."""
    inputs, total, network = len(module.columns), 0.0, module.params.network
    hidden, fc = list(network.hidden), network.fc
    if module.resolved.network == "lstm":
        for h in hidden:
            total += 2 * 4 * h * (inputs + h)  # four gates, input and recurrent products
            inputs = h
    else:
        for h in hidden:
            total += 2 * inputs * h
            inputs = h
    total += 2 * (inputs * fc + fc * 6)
    return total * (chunk + warmup) / chunk


def cnn_flops_per_sample(net, stride: int) -> float:
    """Multiply-adds x 2 of one CNN per sample as `predict_series` runs it, from its layer shapes.

    The convolution blocks run once over the recording (a window's share / its length per sample),
    the fully connected layers once per window (/ stride).
    """
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    window = net.arch["window"]
    x = torch.zeros(1, net.in_channels, window)
    with FlopCounterMode(display=False) as blocks, torch.inference_mode():
        z = net.eval().features(x)
    with FlopCounterMode(display=False) as head, torch.inference_mode():
        net.head(torch.cat([z, *net.extras(x)], dim=1))
    return blocks.get_total_flops() / window + head.get_total_flops() / stride


def matmul_gflops(size: int = 1024, repeats: int = 20) -> float:
    """The machine's float32 matrix-product rate with torch's current threads (best of `repeats`)."""
    import torch

    a, b = torch.randn(size, size), torch.randn(size, size)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b)
        best = min(best, time.perf_counter() - start)
    return 2 * size**3 / best / 1e9


def recordings_to_time(root: Path) -> pd.DataFrame:
    """The held-out recordings the timing runs over: the holdout, or the test split of a rig without one."""
    for split in ("holdout", "test"):
        frame = pd.read_parquet(root / paths.split_file(paths.INTERIM, split))
        if len(frame):
            return frame
    raise ValueError(f"{root / paths.INTERIM}: no holdout or test recordings to time the diagnosis on")


def _timed_hour(diagnoser, holdout: pd.DataFrame, hours: float = 1.0) -> dict:
    """One diagnosis of `hours` of recording: wall seconds, real-time factor, seconds per step."""
    frame = long_recording(holdout, hours)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    diagnoser.diagnose(frame, "bench", timings)
    wall = time.perf_counter() - start
    return {
        "samples": len(frame),
        "wall_s": round(wall, 3),
        "real_time_factor": round(hours * 3600 / wall, 1),
        "steps_s": {k: round(v, 3) for k, v in timings.items()},
    }


def streaming_chunk_ms(
    diagnoser,
    holdout: pd.DataFrame,
    history_hours=HOURS,
    chunk_s: float = 1.0,
    chunks: int = 60,
) -> dict:
    """Milliseconds per streamed chunk of `chunk_s` after each length of history: median and p90 of `chunks`.

    The history goes in 10-minute chunks (a chunk's cost does not depend on how the past came in); the
    timed chunks follow it on the same time base.
    """
    from aerofdi.diagnoser.streaming import StreamingDiagnoser

    per_chunk = round(chunk_s * SAMPLE_RATE_HZ)
    frame = long_recording(holdout, max(history_hours) + chunks * chunk_s / 3600 * len(history_hours))
    stream, fed, result = StreamingDiagnoser(diagnoser, "bench"), 0, {}
    for hours in sorted(history_hours):
        target = round(hours * 3600 * SAMPLE_RATE_HZ)
        while fed < target:
            step = min(round(600 * SAMPLE_RATE_HZ), target - fed)
            stream.feed(frame.iloc[fed : fed + step])
            fed += step
        seconds = []
        for _ in range(chunks):
            start = time.perf_counter()
            stream.feed(frame.iloc[fed : fed + per_chunk])
            seconds.append(time.perf_counter() - start)
            fed += per_chunk
        ms = 1000 * np.array(seconds)
        result[f"{hours:g}h"] = {
            "median_ms": round(float(np.median(ms)), 2),
            "p90_ms": round(float(np.percentile(ms, 90)), 2),
            "predicted_rows": stream.predicted_rows,  # of the last chunk: its rows, not the history's
        }
    return result


def diagnosis_speed(root: Path, hours=HOURS) -> dict:
    """Seconds per step for each length, the real-time factor, and the distance from the FLOP floor."""
    import torch

    from aerofdi.channels import SENSORS
    from aerofdi.config import load_params
    from aerofdi.diagnoser.files import load_diagnoser, settings_from_params

    params = load_params(root / paths.PARAMS)
    torch.set_num_threads(1)  # the lengths on one thread (issue 16's figure), then the hour on every core
    settings = settings_from_params(
        params.residuals, params.diagnoser, params.predictor.predict, params.contract
    )
    diagnoser = load_diagnoser(root / paths.MODELS, settings)
    holdout = recordings_to_time(root)
    s, p = diagnoser.settings, diagnoser.settings.predict
    per_sample = predictor_flops_per_sample(diagnoser.predictor, p.chunk, p.warmup)
    per_sample_cnn = sum(cnn_flops_per_sample(diagnoser.cnns[x], s.stride) for x in SENSORS)
    gflops = matmul_gflops()
    diagnoser.diagnose(long_recording(holdout, 0.05), "warm-up")
    lengths = {f"{h:g}h": _timed_hour(diagnoser, holdout, h) for h in hours}
    threads, cores = torch.get_num_threads(), os.cpu_count() or 1
    torch.set_num_threads(cores)  # the hour again with every core, as `aerofdi diagnose` runs by default
    every_core = _timed_hour(diagnoser, holdout)
    torch.set_num_threads(threads)
    streaming = streaming_chunk_ms(diagnoser, holdout, hours)
    longest = lengths[f"{max(hours):g}h"]  # the steadiest rates
    n, per_hour = longest["samples"], 3600 * SAMPLE_RATE_HZ
    return {
        "lengths": lengths,
        "every_core": {"threads": cores, "1h": every_core},
        "streaming_1s_chunk": streaming,
        "flops_per_sample_predictor": round(per_sample),
        "flops_per_sample_cnns": round(per_sample_cnn),
        "matmul_gflops": round(gflops, 1),
        "hour_floor_s": round(per_hour * (per_sample + per_sample_cnn) / (gflops * 1e9), 3),
        "achieved_gflops": {
            "predictor": round(n * per_sample / longest["steps_s"]["predictor"] / 1e9, 1),
            "cnns": round(n * per_sample_cnn / longest["steps_s"]["cnns"] / 1e9, 1),
        },
    }
