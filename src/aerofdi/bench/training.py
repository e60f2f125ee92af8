"""Predictor training speed: Lightning against a plain PyTorch loop, and the price of R_mono."""

from __future__ import annotations

import time
from pathlib import Path


def predictor_training(root: Path, steps: int = 100, repeats: int = 2) -> dict:
    """`pgnn_lstm` steps through Lightning and through a plain PyTorch loop on the same module and batches.

    Both skip validation and checkpoints (the same work: forward, loss, backward, Adam, schedule), on the
    pipeline's own training windows. The monotonicity loss is priced as the ratio of a step with the
    params' schedule (from step 0), and with R_mono on every window of every step, to a step without it. Runs are
    interleaved and each figure is the fastest of `repeats`: other load on the cores only adds time.
    """
    import lightning as L
    import torch

    from aerofdi import paths
    from aerofdi.config import load_params
    from aerofdi.data.normalise import Scaler
    from aerofdi.physics.model_file import load_linear_model
    from aerofdi.predictor.loss import gain_table, sensor_weights
    from aerofdi.predictor.module import PredictorDataModule, PredictorModule

    params = load_params(root / paths.PARAMS).predictor.model_copy(update={"variant": "pgnn_lstm"})
    if params.trainer.threads:
        torch.set_num_threads(params.trainer.threads)
    scaler = Scaler.from_json(root / paths.SCALER)
    table = gain_table(load_linear_model(root / paths.LINEAR_MODEL), scaler)
    data = PredictorDataModule.from_dirs(root / paths.PROCESSED, root / paths.PHYSICS, scaler, params.window)
    data.setup()

    def module(**mono):
        p = params.model_copy(update={"mono": params.mono.model_copy(update=mono)})
        L.seed_everything(params.seed, verbose=False)
        weights = sensor_weights(scaler, params.loss.reading_units)
        return PredictorModule(p, table.to_dict(), data.envelope(params.loss.labels), weights)

    def lightning(net) -> float:
        trainer = L.Trainer(
            accelerator="cpu",
            devices=1,
            max_steps=steps,
            limit_val_batches=0,
            logger=False,
            enable_checkpointing=False,
            enable_progress_bar=False,
            enable_model_summary=False,
            deterministic=True,
        )
        start = time.perf_counter()
        trainer.fit(net, train_dataloaders=data.train_dataloader())
        return time.perf_counter() - start

    def plain(net) -> float:
        optimiser = torch.optim.Adam(net.parameters(), lr=params.optimiser.lr)
        schedule = torch.optim.lr_scheduler.StepLR(optimiser, params.optimiser.period, params.optimiser.decay)
        net.train()
        start, step = time.perf_counter(), 0
        while step < steps:
            for batch in data.train_dataloader():
                loss, _, _ = net.loss_terms(batch, net.mono_due(step))
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                schedule.step()
                step += 1
                if step == steps:
                    break
        return time.perf_counter() - start

    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", ".*does not have many workers.*")
        runs = {
            "lightning": lambda: lightning(module(start=0)),  # the steady state: R_mono every `every` steps
            "plain": lambda: plain(module(start=0)),
            "no_mono": lambda: lightning(module(start=steps)),  # R_mono never due
            "mono_every_window": lambda: lightning(module(every=1, start=0, share=1.0)),
        }
        times = {name: float("inf") for name in runs}
        for _ in range(repeats):
            for name, go in runs.items():
                times[name] = min(times[name], go())
    t_lightning, t_plain, t_none, t_every = times.values()
    batch = params.window.batch_size
    steps_per_epoch = len(data.train_set) / batch
    return {
        "steps": steps,
        "train_windows": len(data.train_set),
        "lightning_s_per_step": round(t_lightning / steps, 4),
        "plain_s_per_step": round(t_plain / steps, 4),
        "lightning_overhead_pct": round(100 * (t_lightning / t_plain - 1), 1),
        "windows_per_s_lightning": round(steps * batch / t_lightning, 1),
        "windows_per_s_plain": round(steps * batch / t_plain, 1),
        "epoch_s_lightning": round(steps_per_epoch * t_lightning / steps, 1),
        "mono_cost_ratio": round(t_lightning / t_none, 2),
        "mono_every_window_cost_ratio": round(t_every / t_none, 2),
    }
