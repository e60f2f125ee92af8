"""Training the predictor with Lightning: the LightningModule around a Predictor, and the DataModule.

Kept apart from `predictor.model` so that loading a trained predictor (a diagnosis) does not import
Lightning, which costs seconds at every `aerofdi diagnose`.
"""

from __future__ import annotations

from pathlib import Path

import lightning as L
import pandas as pd
import torch
from torch import Tensor
from torch.utils.data import DataLoader

from aerofdi.channels import SENSORS
from aerofdi.data.normalise import Scaler
from aerofdi.predictor.data import WindowDataset, WithFreeWindows, labelled, load_split, split_arrays
from aerofdi.predictor.loss import (
    Envelope,
    GainTable,
    balance_weight,
    level_offsets,
    masked_mse,
    monotonicity_penalty,
    physics_deviation,
    window_gains,
)
from aerofdi.predictor.model import Predictor
from aerofdi.predictor.params import PredictorParams, WindowParams


class PredictorModule(L.LightningModule):
    """Trains a Predictor on loss = MSE + w_phy * physics deviation + lambda * R_mono (see predictor.loss).

    Every setting comes from the `predictor:` section, through the variant's setup (`params.resolve`);
    the section and the gains are the module's hyperparameters, so a checkpoint rebuilds it.
    R_mono runs on the first `mono.share` of each batch's windows every `mono.every` steps, with dropout
    off, so that level differences measure the weights and not the dropout noise. Validation evaluates it
    on as many windows per batch, so that val/loss costs little more than val/rmse.
    """

    def __init__(
        self,
        params: PredictorParams | dict,
        gains: dict | None = None,
        envelope: Envelope | None = None,
        weights: list[float] | None = None,
    ):
        """`params` as the section or its JSON dump (a checkpoint's); `gains` is GainTable.to_dict();
        `envelope` the labelled training samples' (consistency "envelope" needs it to train); `weights`
        each sensor's in the MSE and in val/rmse (`loss.sensor_weights`; None: alike)."""
        super().__init__()
        self.predictor = Predictor(params, gains)
        self.register_buffer("weights", None if weights is None else torch.tensor(weights), persistent=False)
        self.params, self.resolved = self.predictor.params, self.predictor.resolved
        self.save_hyperparameters(self.predictor.description)
        self.priors = [(p.output, p.input, p.sign) for p in self.resolved.priors]  # none: no R_mono
        self.mono_windows = max(1, round(self.params.mono.share * self.params.window.batch_size))
        self.gain_table = GainTable.from_dict(gains) if gains else None
        if self.priors and self.gain_table is None:
            raise ValueError("priors need the physics model's gains")
        self.envelope = envelope
        self.best_rmse = float("inf")
        self.initial_rmse = float("inf")  # val/rmse before the first step (predictor.train)

    def setup(self, stage: str) -> None:
        """Under a Trainer the envelope comes from the PredictorDataModule's training samples."""
        datamodule = getattr(self.trainer, "datamodule", None)
        if self.envelope is None and isinstance(datamodule, PredictorDataModule):
            self.envelope = datamodule.envelope(self.params.loss.labels)

    def forward(self, x: Tensor, dropout: bool = True) -> Tensor:
        return self.predictor(x, dropout=dropout)

    def mono_due(self, step: int) -> bool:
        """Whether R_mono is evaluated at this optimiser step (from `mono.start`, every `mono.every`)."""
        mono = self.params.mono
        return step >= mono.start and step % mono.every == 0

    def loss_terms(
        self, batch: dict[str, Tensor], with_mono: bool
    ) -> tuple[Tensor, dict[str, Tensor], Tensor]:
        """(loss, its terms, prediction) of a batch; a plain PyTorch loop trains with this too (the benchmark).

        The label-free terms (physics deviation, R_mono) run on the batch's `free` windows when it has
        them (windows of the whole training split beside a capped supervised set), else on the batch.
        """
        x, y, scored = batch["x"], batch["y"], self.labelled(batch)
        y_hat = self(x)
        free = batch.get("free") or batch
        fx, f_valid = free["x"], free["valid"]
        f_hat = self(fx) if free is not batch else y_hat
        deviation = self.consistency_weight(fx, f_valid, self.labelled(free))
        terms = {
            "mse": masked_mse(y_hat, y, scored, self.weights),
            "phy": physics_deviation(f_hat, self.predictor.start(fx), deviation),
        }
        loss = terms["mse"] + self.resolved.w_phy * terms["phy"]
        if with_mono and self.priors:
            k, mono = min(len(fx), self.mono_windows), self.params.mono
            terms["lambda"] = balance_weight(y, y_hat, scored, self.params.loss.lam, self.params.loss.lam_max)
            terms["mono"] = monotonicity_penalty(
                lambda v: self(v, dropout=False),
                fx[:k],
                window_gains(self.gain_table, fx[:k]),
                self.priors,
                level_offsets(mono.levels, mono.span),
                f_valid[:k],
            )
            loss = loss + terms["lambda"] * terms["mono"]
        return loss, terms, y_hat

    def labelled(self, batch: dict[str, Tensor]) -> Tensor:
        """(B, L, 6) where each reading of the batch is a label of the MSE."""
        return labelled(batch["healthy"], batch["normal"], self.params.loss.labels)

    def consistency_weight(self, x: Tensor, valid: Tensor, labelled: Tensor) -> Tensor:
        """Weight of the physics deviation: every sample ("all", (B, L)), or per sensor (B, L, 6) its
        unlabelled readings, which a fault makes untrusted ("unlabelled"), or those of them outside that
        sensor's envelope."""
        kind = self.resolved.consistency
        if kind == "all":
            return valid
        unlabelled = valid[..., None] * (1.0 - labelled)
        if kind == "unlabelled":
            return unlabelled
        if self.envelope is None:
            raise ValueError('consistency "envelope" needs the labelled training samples\' envelope')
        return unlabelled * self.envelope.outside(x)

    def training_step(self, batch: dict[str, Tensor], batch_idx: int) -> Tensor:
        step = self.global_step
        loss, terms, _ = self.loss_terms(batch, self.mono_due(step))
        self.log("train/loss", loss, batch_size=len(batch["x"]))
        for name, value in terms.items():
            self.log(f"train/{name}", value, batch_size=len(batch["x"]))
        return loss

    def on_validation_epoch_start(self) -> None:
        self._val = torch.zeros(2 * len(SENSORS) + 2, dtype=torch.float64, device=self.device)

    def validation_step(self, batch: dict[str, Tensor], batch_idx: int) -> None:
        loss, _, y_hat = self.loss_terms(batch, with_mono=True)
        w = batch["normal"]  # each sensor scored where it is normal, as the metrics do
        sse = (((y_hat - batch["y"]) ** 2) * w).sum(dim=(0, 1))
        n = w.sum(dim=(0, 1))
        self._val += torch.cat([sse, n, (loss * len(y_hat))[None], y_hat.new_tensor([len(y_hat)])]).double()

    def on_validation_epoch_end(self) -> None:
        total = self.trainer.strategy.reduce(self._val, reduce_op="sum")
        p = len(SENSORS)
        mse = total[:p] / total[p : 2 * p].clamp_min(1)
        rmse = (mse if self.weights is None else mse * self.weights).sqrt().mean()  # in the MSE's units
        self.best_rmse = min(self.best_rmse, float(rmse))
        # Already summed over ranks: identical everywhere, so the sync is a no-op that keeps Lightning quiet.
        self.log("val/rmse", rmse.float(), sync_dist=True)
        self.log("val/rmse_best", torch.tensor(self.best_rmse), sync_dist=True)
        self.log("val/loss", (total[-2] / total[-1].clamp_min(1)).float(), sync_dist=True)

    def configure_optimizers(self):
        opt = self.params.optimiser
        optimiser = torch.optim.Adam(self.parameters(), lr=opt.lr)
        schedule = torch.optim.lr_scheduler.StepLR(optimiser, opt.period, opt.decay)
        return {"optimizer": optimiser, "lr_scheduler": {"scheduler": schedule, "interval": "step"}}

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["best_rmse"] = self.best_rmse
        checkpoint["initial_rmse"] = self.initial_rmse

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.best_rmse = checkpoint.get("best_rmse", float("inf"))
        self.initial_rmse = checkpoint.get("initial_rmse", float("inf"))


class PredictorDataModule(L.LightningDataModule):
    """Training windows (shuffled, with stride) and validation windows (each sample scored once) of two frames.

    `free`, when given, is the frame whose windows feed the label-free loss terms (the whole training
    split beside a capped `train`).
    """

    def __init__(
        self, train: pd.DataFrame, val: pd.DataFrame, window: WindowParams, free: pd.DataFrame | None = None
    ):
        super().__init__()
        self.window = window
        self.train_arrays, self.val_arrays = split_arrays(train), split_arrays(val)
        self.free_arrays = split_arrays(free) if free is not None else None
        if not self.train_arrays.healthy.any():
            raise ValueError("the training split has no sample with every sensor normal")
        if not len(self.val_arrays.x):
            raise ValueError("the validation split is empty: the checkpoint kept is chosen on it")

    @classmethod
    def from_dirs(
        cls, data_dir: Path, physics_dir: Path, scaler: Scaler, window: WindowParams
    ) -> PredictorDataModule:
        return cls(*(load_split(data_dir, physics_dir, s, scaler) for s in ("train", "val")), window)

    def envelope(self, labels: str) -> Envelope:
        """Per sensor, the range of its supervised training samples' inputs (consistency "envelope") under
        `loss.labels`."""
        a = self.train_arrays
        return Envelope.of(a.x, labelled(a.healthy, a.normal, labels))

    def setup(self, stage: str | None = None) -> None:
        w = self.window
        self.train_set = WindowDataset(self.train_arrays, w.length, w.stride, w.burn_in)
        if self.free_arrays is not None:
            self.train_set = WithFreeWindows(
                self.train_set, WindowDataset(self.free_arrays, w.length, w.stride, w.burn_in)
            )
        self.val_set = WindowDataset(self.val_arrays, w.length, w.length - w.burn_in, w.burn_in)

    def train_dataloader(self) -> DataLoader:
        # In memory and a slice per item: worker processes would cost more than they save on 2 cores.
        return DataLoader(self.train_set, batch_size=self.window.batch_size, shuffle=True, num_workers=0)

    def val_dataloader(self) -> DataLoader:
        return DataLoader(self.val_set, batch_size=self.window.val_batch_size, shuffle=False, num_workers=0)
