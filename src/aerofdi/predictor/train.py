"""Train the predictor: check the priors, fit with Lightning, keep the best validation checkpoint, save, measure.

A step budget replaces the paper's epochs: the paper trains on one long sequence, so its epoch is one
optimiser step; here each step is a batch of windows. Validation runs every `val_every` steps; the
checkpoint with the lowest `val/rmse` is the model saved (early stopping by selection), `last.ckpt`
is kept for resuming. The checkpoints live outside the output folder: Lightning writes absolute paths
into them, so inside it the same training would give other bytes in every other folder.
"""

from __future__ import annotations

import copy
import shutil
import time
import warnings
from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.utilities import rank_zero_only

from aerofdi import paths
from aerofdi.channels import healthy_mask
from aerofdi.data.normalise import Scaler
from aerofdi.physics.linear_model import LinearEngineModel
from aerofdi.predictor.data import (
    load_split,
    probe_batch,
    split_arrays,
    training_subset,
)
from aerofdi.predictor.loss import GainTable, check_priors, gain_table, sensor_weights
from aerofdi.predictor.metrics import inconsistency_metrics, rmse_metrics
from aerofdi.predictor.model import HPARAMS, WEIGHTS, Predictor, save_predictor
from aerofdi.predictor.module import PredictorDataModule, PredictorModule
from aerofdi.predictor.params import PredictorParams, resolve
from aerofdi.predictor.predict import predict_recordings

# Wall-clock figures among the metrics: they differ between identical runs, so they go to MLflow only.
TIMINGS = ("train_time_s", "predict_time_s", "predict_samples_per_s")
EVAL_SPLITS = ("val", "test")


def build_trainer(
    params: PredictorParams, checkpoint_dir: Path, loggers=None, callbacks=(), **overrides
) -> L.Trainer:
    """A Trainer from params.trainer, validating every `val_every` steps and keeping best.ckpt and last.ckpt."""
    t = params.trainer
    checkpoint = ModelCheckpoint(
        dirpath=Path(checkpoint_dir),
        filename="best",
        monitor="val/rmse",
        mode="min",
        save_top_k=1,
        save_last=True,
        enable_version_counter=False,
    )
    settings = dict(
        accelerator=t.accelerator,
        devices=t.devices,
        strategy=t.strategy,
        precision=t.precision,
        num_nodes=t.num_nodes,
        max_steps=params.steps,
        max_epochs=-1,
        val_check_interval=params.val_every,
        check_val_every_n_epoch=None,  # validate by step count, across epoch boundaries
        num_sanity_val_steps=0,
        deterministic=True,
        logger=loggers if loggers else t.default_logger,
        enable_progress_bar=t.progress_bar,
        enable_model_summary=False,
        log_every_n_steps=t.log_every_n_steps,
        callbacks=[checkpoint, *callbacks],
        default_root_dir=str(checkpoint_dir),
    )
    return L.Trainer(**(settings | overrides))


def train_predictor(
    params: PredictorParams,
    data_dir: Path,
    physics_dir: Path,
    scaler: Scaler,
    linear_model: LinearEngineModel,
    out_dir: Path,
    checkpoint_dir: Path = paths.PREDICTOR_CHECKPOINTS,
    loggers=None,
    resume: bool = False,
    callbacks=(),
) -> dict[str, float]:
    """Train, save `predictor.pt` + `predictor.json` in `out_dir`, and return the metrics.

    `resume` continues from `checkpoint_dir/last.ckpt` when there is one: step count, optimiser,
    schedule and best score; not the window order of the interrupted epoch. Under DDP only global rank 0
    writes the model and measures; the other ranks return an empty dict.
    """
    out_dir, checkpoint_dir = Path(out_dir), Path(checkpoint_dir)
    setup = resolve(params)
    table = gain_table(linear_model, scaler)
    if setup.mono:
        check_priors(setup.priors, table, force=setup.force_priors)
        if params.mono.start >= params.steps:
            warnings.warn(
                f"mono.start ({params.mono.start}) >= steps ({params.steps}): R_mono is never evaluated",
                stacklevel=2,
            )
    last = checkpoint_dir / "last.ckpt"
    if not resume and rank_zero_only.rank == 0:  # a DDP child starts this function again: leave it to rank 0
        shutil.rmtree(checkpoint_dir, ignore_errors=True)
    if params.trainer.threads:
        torch.set_num_threads(params.trainer.threads)
    L.seed_everything(params.seed, workers=True, verbose=False)
    frames = {s: load_split(data_dir, physics_dir, s, scaler) for s in ("train", *EVAL_SPLITS)}
    free = None
    if params.train_samples:
        if setup.consistency != "all":  # the label-free terms see every training input
            free = frames["train"]
        frames["train"] = training_subset(frames["train"], params.train_samples, params.train_segments)
    data = PredictorDataModule(frames["train"], frames["val"], params.window, free)
    module = PredictorModule(
        params, table.to_dict(), weights=sensor_weights(scaler, params.loss.reading_units)
    )
    trainer = build_trainer(params, checkpoint_dir, loggers, callbacks)
    started = time.perf_counter()
    day_metrics = {}
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", ".*does not have many workers.*"
        )  # in-memory data: workers cost more
        warnings.filterwarnings("ignore", ".*exists and is not empty.*")  # ours: emptied unless resuming
        resuming = resume and last.exists()
        if setup.residual:  # deterministic, so a resumed run fits the same one its checkpoint holds
            day = module.predictor.day
            day.fit(data.train_arrays.x, data.train_arrays.y, data.train_arrays.healthy)
        if not resuming:  # a resumed run has the score in its checkpoint, and the seed gives its state
            # Before the first step, so that selection can keep the untrained network: for a residual
            # PGNN the physics model on the recording's day, or the physics model alone where the day
            # correction does not lower the validation error.
            module.initial_rmse = _val_rmse(trainer, module, data)
            if setup.residual:
                fitted = day.coef.clone()
                day.clear()
                physics_rmse = _val_rmse(trainer, module, data)
                kept = module.initial_rmse <= physics_rmse
                # the residual PGNNs': the physics model alone, and whether the day correction was kept
                day_metrics = {"val/rmse_physics": physics_rmse, "day_kept": float(kept)}
                if kept:
                    day.coef.copy_(fitted)
                else:
                    module.initial_rmse = physics_rmse
        initial_state = copy.deepcopy(module.state_dict())
        trainer.fit(module, data, ckpt_path=str(last) if resuming else None)
    train_time = time.perf_counter() - started
    if not trainer.is_global_zero:
        return {}
    score = trainer.checkpoint_callback.best_model_score
    best = trainer.checkpoint_callback.best_model_path
    initial = module.initial_rmse
    kept_initial = score is None or initial <= float(score)
    if kept_initial:
        module.load_state_dict(initial_state)
    elif best:
        module.load_state_dict(torch.load(best, map_location="cpu", weights_only=True)["state_dict"])
    predictor = module.predictor.cpu().eval()
    save_predictor(predictor, out_dir / WEIGHTS, out_dir / HPARAMS)
    metrics = evaluate(predictor, {s: frames[s] for s in EVAL_SPLITS}, scaler, params, table)
    return {
        "train_time_s": train_time,
        "train_healthy_samples": float(healthy_mask(frames["train"]).sum()),
        "steps": float(trainer.global_step),
        "val/rmse_initial": float(initial),
        **day_metrics,
        "val/rmse_best": float(initial) if kept_initial else float(score),
        "kept_initial": float(kept_initial),
        **metrics,
    }


def _val_rmse(trainer: L.Trainer, module: PredictorModule, data: PredictorDataModule) -> float:
    return trainer.validate(module, data, verbose=False)[0]["val/rmse"]


def evaluate(
    predictor: Predictor, frames: dict, scaler: Scaler, params: PredictorParams, table: GainTable
) -> dict[str, float]:
    """RMSE and inconsistency (the params' priors, dropout off) per split; prediction time of the last split."""
    p, metrics = params.predict, {}
    predictor.eval()
    for split, frame in frames.items():
        if not len(frame):
            continue
        started = time.perf_counter()
        predictions = predict_recordings(predictor, frame, p.chunk, p.warmup, p.batch_chunks)
        elapsed = time.perf_counter() - started
        metrics["predict_time_s"], metrics["predict_samples_per_s"] = elapsed, len(frame) / elapsed
        metrics |= rmse_metrics(frame, predictions, scaler, split)
        w, m = params.window, params.mono
        arrays = split_arrays(frame)
        probes = probe_batch(arrays, w.length, w.burn_in, m.probe_windows)
        # The independent check: other windows (offset by half a window) and another probe.
        check = probe_batch(arrays, w.length, w.burn_in, m.probe_windows, offset=w.length // 2)
        net = lambda v: predictor(v, dropout=False)  # noqa: E731
        metrics |= inconsistency_metrics(net, probes, table, params.priors, m.levels, m.span, split)
        checked = inconsistency_metrics(net, check, table, params.priors, m.check_levels, m.check_span, split)
        metrics |= {f"{key}_check": value for key, value in checked.items()}
        trained = resolve(params).priors
        if trained and set(trained) != set(params.priors):  # the paper's variant: its own priors too
            own = inconsistency_metrics(net, check, table, trained, m.check_levels, m.check_span, split)
            metrics |= {f"{key}_check_trained_priors": value for key, value in own.items()}
    return metrics
