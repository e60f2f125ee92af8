"""The networks (Table 3's LSTM and a per-time-step MLP), the LightningModule that trains them, and their files."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import lightning as L
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from aerofdi.atomic import atomic_write, atomic_write_text
from aerofdi.channels import SENSORS
from aerofdi.predictor.data import PHYSICS_SLICE, input_columns
from aerofdi.predictor.loss import (
    GainTable,
    balance_weight,
    level_offsets,
    masked_mse,
    monotonicity_penalty,
    physics_deviation,
    window_gains,
)
from aerofdi.predictor.params import NetworkParams, PredictorParams, resolve

# 3: twelve features (the ambient inputs T2 and P2), the PGNNs residual; 2: the predictor section whole
FORMAT = "aerofdi-predictor/3"
# Why an older file cannot be read, by its format.
OLD_FORMATS = {
    "aerofdi-predictor/2": "ten features, before the ambient inputs T2 and P2 (format 3 reads twelve)",
}


class PredictorNet(nn.Module):
    """Stacked layers, each followed by dropout, then a fully connected layer and the linear output.

    `lstm` stacks LSTMs (the method); `mlp` applies the same widths to each time step alone, with no
    memory (the pgnn_dnn baseline).
    """

    def __init__(self, kind: str, n_in: int, network: NetworkParams, n_out: int = len(SENSORS)):
        super().__init__()
        if kind not in ("lstm", "mlp"):
            raise ValueError(f"unknown network {kind!r}")
        self.recurrent = kind == "lstm"
        sizes = [n_in, *network.hidden]
        layer = (lambda a, b: nn.LSTM(a, b, batch_first=True)) if self.recurrent else nn.Linear
        self.layers = nn.ModuleList(layer(a, b) for a, b in itertools.pairwise(sizes))
        self.rates = list(network.dropout)
        self.fc = nn.Linear(network.hidden[-1], network.fc)
        self.out = nn.Linear(network.fc, n_out)

    def forward(self, x: Tensor, dropout: bool = True) -> Tensor:
        h = x
        for layer, p in zip(self.layers, self.rates):
            h = layer(h)[0] if self.recurrent else torch.relu(layer(h))
            h = F.dropout(h, p, self.training and dropout)
        return self.out(torch.relu(self.fc(h)))


class PredictorModule(L.LightningModule):
    """Trains a network on loss = MSE + w_phy * physics deviation + lambda * R_mono (see predictor.loss).

    The PGNNs are residual: the network corrects the physics prediction, its output layer zero at the
    start, so an untrained PGNN is the physics model and training can only move it where data says so.

    Every setting comes from the `predictor:` section, through the variant's setup (`params.resolve`);
    the section is the module's hyperparameters, so the checkpoint and predictor.json rebuild it.
    R_mono runs on the first `mono.share` of each batch's windows every `mono.every` steps, with dropout
    off, so that level differences measure the weights and not the dropout noise. Validation evaluates it
    on as many windows per batch, so that val/loss costs little more than val/rmse.
    """

    def __init__(self, params: PredictorParams | dict, gains: dict | None = None):
        """`params` as the section or its JSON dump (a checkpoint's); `gains` is GainTable.to_dict()."""
        super().__init__()
        self.params = PredictorParams.model_validate(params)
        self.resolved = resolve(self.params)
        self.save_hyperparameters({"params": self.params.model_dump(mode="json"), "gains": gains})
        columns = input_columns(self.resolved.hybrid)
        self.net = PredictorNet(self.resolved.network, len(columns), self.params.network)
        if self.resolved.residual:  # the correction starts at zero: training starts from the physics
            nn.init.zeros_(self.net.out.weight)
            nn.init.zeros_(self.net.out.bias)
        self.register_buffer("columns", torch.tensor(columns, dtype=torch.long), persistent=False)
        self.priors = [(p.output, p.input, p.sign) for p in self.resolved.priors]  # none: no R_mono
        self.mono_windows = max(1, round(self.params.mono.share * self.params.window.batch_size))
        self.gain_table = GainTable.from_dict(gains) if gains else None
        if self.priors and self.gain_table is None:
            raise ValueError("priors need the physics model's gains")
        self.best_rmse = float("inf")
        self.initial_rmse = float("inf")  # val/rmse before the first step (predictor.train)

    def forward(self, x: Tensor, dropout: bool = True) -> Tensor:
        """Predicted sensors (B, T, 6) from the full hybrid features (B, T, 12): the network's output, or
        (residual) the physics prediction plus the network's correction."""
        y = self.net(x.index_select(-1, self.columns), dropout=dropout)
        return y + x[..., PHYSICS_SLICE] if self.resolved.residual else y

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
        x, y, healthy, valid = batch["x"], batch["y"], batch["healthy"], batch["valid"]
        y_hat = self(x)
        free = batch.get("free")
        fx, f_valid, f_healthy = (free["x"], free["valid"], free["healthy"]) if free else (x, valid, healthy)
        f_hat = self(fx) if free else y_hat
        # "unlabelled": where a fault makes the readings untrusted, the correction is kept at zero.
        deviation = f_valid if self.resolved.consistency == "all" else f_valid * (1.0 - f_healthy)
        terms = {
            "mse": masked_mse(y_hat, y, healthy),
            "phy": physics_deviation(f_hat, fx[..., PHYSICS_SLICE], deviation),
        }
        loss = terms["mse"] + self.resolved.w_phy * terms["phy"]
        if with_mono and self.priors:
            k, mono = min(len(fx), self.mono_windows), self.params.mono
            terms["lambda"] = balance_weight(
                y, y_hat, healthy, self.params.loss.lam, self.params.loss.lam_max
            )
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
        rmse = (total[:p] / total[p : 2 * p].clamp_min(1)).sqrt().mean()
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


# ---------------------------------------------------------------- files


class PredictorFileError(ValueError):
    """A saved predictor that cannot be read or does not fit its hyperparameters."""


def save_predictor(module: PredictorModule, weights: Path, hparams: Path) -> None:
    """The network's state_dict (torch.save) and the section and gains that rebuild it (JSON), atomically.

    torch.save writes through a file object: given a path, it names the archive inside after the file,
    here a randomly named temporary one, and the same weights would give other bytes.
    """
    with atomic_write(Path(weights)) as tmp, open(tmp, "wb") as f:
        torch.save(module.state_dict(), f)
    atomic_write_text(Path(hparams), json.dumps({"format": FORMAT, **module.hparams}, indent=2) + "\n")


def load_predictor(weights: Path, hparams: Path) -> PredictorModule:
    """Rebuild the module from its JSON and load the weights (weights_only), in eval mode."""
    try:
        raw = json.loads(Path(hparams).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise PredictorFileError(f"{hparams}: not a readable predictor hyperparameter file: {err}") from err
    found = raw.get("format") if isinstance(raw, dict) else None
    if found != FORMAT:
        why = OLD_FORMATS.get(found, "saved by another aerofdi version")
        raise PredictorFileError(f"{hparams}: format is {found!r}, expected {FORMAT!r} ({why}: retrain it)")
    try:
        module = PredictorModule(raw["params"], raw["gains"])
    except (TypeError, ValueError, KeyError) as err:  # pydantic's ValidationError is a ValueError
        raise PredictorFileError(f"{hparams}: hyperparameters do not build a predictor: {err}") from err
    try:
        state = torch.load(Path(weights), map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises several types for a truncated or foreign file
        raise PredictorFileError(f"{weights}: not a readable state_dict: {err}") from err
    try:
        module.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as err:
        raise PredictorFileError(
            f"{weights}: does not fit the network described by {hparams}: {err}"
        ) from err
    return module.eval()
