"""Training the per-sensor CNN (classifier.cnn) with Lightning, and fitting its temperature.

Trained with the class-weighted cross-entropy of Eq. 16 (weights inverse to the training frequencies)
and Adam for a fixed number of optimiser steps. Validation runs every `val_every` steps; the weights of
the best validation balanced accuracy are kept (the first best on ties), optionally with early stopping.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

import lightning as L
import numpy as np
import torch
from scipy.optimize import minimize_scalar
from torch.utils.data import DataLoader, TensorDataset

from aerofdi.channels import CLASSES
from aerofdi.classifier.cnn import LeNet1d, predict_cnn, save_cnn
from aerofdi.classifier.metrics import balanced_accuracy, confusion_matrix
from aerofdi.classifier.params import ClassifierParams


def class_weights(y: np.ndarray, n_classes: int, scheme: str) -> np.ndarray:
    """Eq. 16's w_i: N / (K_present x n_i), so the mean weight per training window is 1; absent classes 0."""
    counts = np.bincount(np.asarray(y, int), minlength=n_classes).astype(float)
    if scheme == "none":
        return np.ones(n_classes)
    if scheme != "inverse":
        raise ValueError(f"unknown class weighting {scheme!r}")
    present = counts > 0
    weights = np.zeros(n_classes)
    weights[present] = counts.sum() / (present.sum() * counts[present])
    return weights


def weighted_cross_entropy(logits: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Eq. 16: -(1/N) sum_n sum_i w_i t_ni ln y_ni (mean over windows, not over the weights)."""
    log_p = torch.log_softmax(logits, dim=1).gather(1, target[:, None])[:, 0]
    return -(weights[target] * log_p).mean()


class CNNClassifier(L.LightningModule):
    """LightningModule around LeNet1d: weighted cross-entropy, Adam, val/balanced_accuracy.

    Takes the `classifier:` section whole (its hyperparameters), the window length and the class weights.
    """

    def __init__(self, params: ClassifierParams | dict, window: int, weights: list[float]):
        super().__init__()
        self.params = ClassifierParams.model_validate(params)
        self.save_hyperparameters(
            {"params": self.params.model_dump(mode="json"), "window": window, "weights": list(weights)}
        )
        self.net = LeNet1d(self.params.cnn, window, len(CLASSES), self.params.outlier_k)
        self.register_buffer("weights", torch.tensor(weights, dtype=torch.float32))
        self._best = -np.inf
        self._val_true: list[torch.Tensor] = []
        self._val_pred: list[torch.Tensor] = []

    def forward(self, x: torch.Tensor, raw_features: torch.Tensor | None = None) -> torch.Tensor:
        return self.net(x, raw_features)

    def training_step(self, batch, batch_idx):
        x, features, y = batch
        loss = weighted_cross_entropy(self(x, features), y, self.weights)
        self.log("train/loss", loss, on_step=True, on_epoch=False)
        return loss

    def validation_step(self, batch, batch_idx):
        x, features, y = batch
        logits = self(x, features)
        self.log("val/loss", weighted_cross_entropy(logits, y, self.weights), on_epoch=True)
        self._val_true.append(y)
        self._val_pred.append(logits.argmax(dim=1))

    def on_validation_epoch_end(self):
        y, p = torch.cat(self._val_true).cpu().numpy(), torch.cat(self._val_pred).cpu().numpy()
        self._val_true.clear(), self._val_pred.clear()
        cm = confusion_matrix(y, p, self.net.n_classes)
        score = balanced_accuracy(cm)
        self._best = max(self._best, score)
        self.log("val/balanced_accuracy", score)
        self.log("val/balanced_accuracy_best", self._best)

    def configure_optimizers(self):
        return torch.optim.Adam(self.parameters(), lr=self.params.learning_rate)


class _BestAndHistory(L.Callback):
    """Records every validation check and keeps the weights of the best val/balanced_accuracy."""

    def __init__(self):
        self.checks: list[dict] = []
        self.best_score, self.best_step, self.best_state = -np.inf, None, None
        self._losses: list[float] = []

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        self._losses.append(float(outputs["loss"]))

    def on_validation_end(self, trainer, module):
        m = trainer.callback_metrics
        score = float(m["val/balanced_accuracy"])
        self.checks.append(
            {
                "step": trainer.global_step,
                "train/loss": float(np.mean(self._losses)) if self._losses else None,
                "val/loss": float(m["val/loss"]),
                "val/balanced_accuracy": score,
            }
        )
        self._losses = []
        if score > self.best_score:
            self.best_score, self.best_step = score, trainer.global_step
            self.best_state = copy.deepcopy(module.net.state_dict())


@torch.no_grad()
def head_features(net: LeNet1d, X: np.ndarray) -> torch.Tensor:
    """Each window's raw features for the features head (n, len(FEATURES)), or (n, 0) without one.

    They depend on the window and the scales calibrated before training alone, so training computes them
    once rather than at every step (a third of a step's time); the saved network still computes its own.
    """
    if not net.params.features:
        return torch.zeros((len(X), 0))
    return net.raw_features(torch.as_tensor(np.asarray(X), dtype=torch.float32))


def _loader(
    X: np.ndarray, y: np.ndarray, features: torch.Tensor, batch_size: int, seed: int | None
) -> DataLoader:
    # torch.tensor copies: the windows may be a read-only view of a memory-mapped file
    data = TensorDataset(torch.tensor(X, dtype=torch.float32), features, torch.tensor(y, dtype=torch.long))
    if seed is None:
        return DataLoader(data, batch_size=batch_size, shuffle=False)
    return DataLoader(
        data, batch_size=batch_size, shuffle=True, generator=torch.Generator().manual_seed(seed)
    )


def train_cnn(
    X_train: np.ndarray,
    y_train: np.ndarray,
    X_val: np.ndarray,
    y_val: np.ndarray,
    params: ClassifierParams,
    out_dir: str | Path,
    loggers=None,
    fast_dev_run: bool = False,
) -> tuple[LeNet1d, dict]:
    """Train one sensor's CNN; saves the best weights and the history to `out_dir`; returns both.

    The returned history adds the training's wall-clock `train_time_s`; the saved one has no time in it,
    so that the same training writes the same bytes.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if params.trainer.threads is not None:
        torch.set_num_threads(params.trainer.threads)
    L.seed_everything(params.seed, workers=True, verbose=False)
    weights = class_weights(y_train, len(CLASSES), params.class_weights)
    module = CNNClassifier(params, int(X_train.shape[-1]), weights.tolist())
    if params.cnn.features:
        train_features = module.net.calibrate_features(X_train, y_train)
    else:
        train_features = head_features(module.net, X_train)
    tracker = _BestAndHistory()
    callbacks: list[L.Callback] = [tracker]
    if params.patience is not None:
        callbacks.append(
            L.pytorch.callbacks.EarlyStopping("val/balanced_accuracy", mode="max", patience=params.patience)
        )
    trainer = L.Trainer(
        max_steps=params.max_steps,
        val_check_interval=params.val_every,
        check_val_every_n_epoch=None,
        accelerator=params.trainer.accelerator,
        devices=params.trainer.devices,
        deterministic=params.trainer.deterministic,
        logger=loggers if loggers else False,
        callbacks=callbacks,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        fast_dev_run=fast_dev_run,
        default_root_dir=out_dir,
    )
    started = time.perf_counter()
    trainer.fit(
        module,
        _loader(X_train, y_train, train_features, params.batch_size, params.seed),
        _loader(X_val, y_val, head_features(module.net, X_val), 1024, None),
    )
    elapsed = time.perf_counter() - started
    net = module.net.cpu().eval()
    if tracker.best_state is not None:
        net.load_state_dict(tracker.best_state)
    fit_temperature(net, X_val, y_val)
    history = {
        "checks": tracker.checks,
        "best_step": tracker.best_step,
        "val/balanced_accuracy_best": tracker.best_score if tracker.checks else None,
        "steps": trainer.global_step,
        "class_weights": dict(zip(CLASSES, weights.tolist())),
        "temperature": float(net.temperature),
    }
    save_cnn(net, out_dir)
    (out_dir / "history.json").write_text(json.dumps(history, indent=2) + "\n")
    return net, history | {"train_time_s": elapsed}


@torch.no_grad()
def fit_temperature(net: LeNet1d, X_val: np.ndarray, y_val: np.ndarray) -> float:
    """The temperature that minimises the validation windows' negative log-likelihood (1 without any).

    Dividing the logits by one number keeps every window's class and makes its probabilities mean
    what they say on validation (Guo et al. 2017); log-probabilities stand in for the logits, since a
    softmax ignores a shift per window.
    """
    net.temperature.fill_(1.0)
    if not len(y_val):
        return 1.0
    log_p = torch.log(torch.as_tensor(predict_cnn(net, X_val)[1], dtype=torch.float64).clamp_min(1e-30))
    target = torch.tensor(np.asarray(y_val), dtype=torch.int64)  # a copy: y_val may be read-only

    def nll(log_t: float) -> float:
        return float(torch.nn.functional.cross_entropy(log_p / np.exp(log_t), target))

    best = minimize_scalar(nll, bounds=(np.log(0.05), np.log(20.0)), method="bounded").x
    net.temperature.fill_(float(np.exp(best)))
    return float(net.temperature)
