"""The per-sensor fault classifier: a LeNet-style 1-D CNN on residual windows (paper §3.5, Table 4).

Trained with the class-weighted cross-entropy of Eq. 16 (weights inverse to the training frequencies)
and Adam for a fixed number of optimiser steps. Validation runs every `val_every` steps; the weights of
the best validation balanced accuracy are kept (the first best on ties), optionally with early stopping.

Input scaling: residuals are already z-scored per sensor, so the default feeds the window as it is
(`raw`), keeping the level that tells a bias. `window` standardises each window and hands its mean and
log-std to the fully connected layer instead. On the virtual rig's physics-only residuals (2000 steps,
seed 7) raw had the higher validation balanced accuracy on 5 of the 6 sensors (P31 the exception).

Features head (`cnn.features`): the fully connected layer also sees the random forest's handcrafted
features of the window (`classifier.features`: spread, extremes, kurtosis, isolated outliers against
the healthy noise, dominant frequency...), standardised on the training windows and asinh-compressed.
They are computed inside the forward pass, so a saved CNN carries their scales and needs nothing else.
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
from torch import nn
from torch.utils.data import DataLoader, TensorDataset

from aerofdi.channels import CLASSES
from aerofdi.classifier.features import FEATURES, features_of, healthy_scales
from aerofdi.classifier.metrics import balanced_accuracy, confusion_matrix
from aerofdi.classifier.params import ClassifierParams, CNNParams

WEIGHTS_FILE = "cnn.pt"
HPARAMS_FILE = "cnn.json"
# 4: the temperature; 3: eight classes (stuck), the roughness feature; 2: the cnn section whole
FORMAT = "aerofdi-cnn/4"
EPS = 1e-6


class ModelFileError(ValueError):
    """A saved classifier that cannot be read back; the message names the file."""


class LeNet1d(nn.Module):
    """conv(k) -> ReLU -> pool -> conv(k) -> ReLU -> pool -> FC -> ReLU -> dropout -> FC to the classes.

    Built from the `classifier.cnn` section whole, with the shape of its input and output and the
    features' `classifier.outlier_k`. scaling "window" standardises each window and appends its mean
    and log-std to the flattened features, so the convolutions see the shape and the fully connected
    layer still sees the level. features=True appends the window's handcrafted features too
    (`classifier.features`, standardised by `calibrate_features` on the training windows).
    """

    def __init__(self, params: CNNParams, window: int, n_classes: int, outlier_k: float):
        super().__init__()
        self.params, self.window, self.n_classes, self.outlier_k = params, window, n_classes, outlier_k
        length = window
        for _ in params.filters:
            length = (length - params.kernel + 1) // params.pool
        if length < 1:
            raise ValueError(f"window {window} too short for {len(params.filters)} conv/pool blocks")
        self.conv_length = length  # per channel, after the blocks
        layers, channels = [], 1
        for f in params.filters:
            layers += [nn.Conv1d(channels, f, params.kernel), nn.ReLU(), nn.MaxPool1d(params.pool)]
            channels = f
        self.features = nn.Sequential(*layers, nn.Flatten())
        extra = (2 if params.scaling == "window" else 0) + (len(FEATURES) if params.features else 0)
        if params.features:  # the features' scales, set from the training windows by `calibrate_features`
            self.register_buffer("feature_scales", torch.ones(2))  # healthy spread and noise
            self.register_buffer("feature_mean", torch.zeros(len(FEATURES)))
            self.register_buffer("feature_std", torch.ones(len(FEATURES)))
        # Divides the logits when predicting (not in training): set on validation by `fit_temperature`.
        self.register_buffer("temperature", torch.ones(()))
        self.head = nn.Sequential(
            nn.Linear(channels * length + extra, params.hidden),
            nn.ReLU(),
            nn.Dropout(params.dropout),
            nn.Linear(params.hidden, n_classes),
        )

    @property
    def arch(self) -> dict:
        """What rebuilds the network (cnn.json): the section whole, and what is not a setting of it."""
        return {
            "cnn": self.params.model_dump(mode="json"),
            "window": self.window,
            "n_classes": self.n_classes,
            "outlier_k": self.outlier_k,
        }

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.convolved(x), *self.extras(x)], dim=1))

    def convolved(self, x: torch.Tensor) -> torch.Tensor:
        """The flattened output of the convolution blocks."""
        if self.params.scaling == "window":
            mean, std = x.mean(dim=-1, keepdim=True), x.std(dim=-1, keepdim=True)
            x = (x - mean) / (std + EPS)
        return self.features(x)

    def extras(self, x: torch.Tensor) -> list[torch.Tensor]:
        """What the fully connected layer sees beside the convolutions: level, spread, features."""
        out = []
        if self.params.scaling == "window":
            std = x.std(dim=-1)
            out += [x.mean(dim=-1), torch.log(std + EPS)]
        if self.params.features:
            f = self.raw_features(x)
            out.append(torch.asinh((f - self.feature_mean) / self.feature_std))  # asinh: circuits' extremes
        return out

    def raw_features(self, x: torch.Tensor) -> torch.Tensor:
        """The handcrafted features of windows x (n, 1, L), before standardisation."""
        spread, noise = self.feature_scales
        return features_of(x[:, 0, :], spread, noise, self.outlier_k)

    @torch.no_grad()
    def calibrate_features(self, X: np.ndarray, y: np.ndarray) -> None:
        """The features' healthy scales and standardisation, from the training windows."""
        self.feature_scales.copy_(torch.tensor(healthy_scales(X, y)))
        f = self.raw_features(torch.as_tensor(np.asarray(X), dtype=torch.float32))
        self.feature_mean.copy_(f.mean(dim=0))
        self.feature_std.copy_(f.std(dim=0).clamp_min(EPS))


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

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def training_step(self, batch, batch_idx):
        x, y = batch
        loss = weighted_cross_entropy(self(x), y, self.weights)
        self.log("train/loss", loss, on_step=True, on_epoch=False)
        return loss

    def validation_step(self, batch, batch_idx):
        x, y = batch
        logits = self(x)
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


def _loader(X: np.ndarray, y: np.ndarray, batch_size: int, seed: int | None) -> DataLoader:
    data = TensorDataset(torch.as_tensor(X, dtype=torch.float32), torch.as_tensor(y, dtype=torch.long))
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
        module.net.calibrate_features(X_train, y_train)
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
        module, _loader(X_train, y_train, params.batch_size, params.seed), _loader(X_val, y_val, 1024, None)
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
    target = torch.as_tensor(np.asarray(y_val), dtype=torch.int64)

    def nll(log_t: float) -> float:
        return float(torch.nn.functional.cross_entropy(log_p / np.exp(log_t), target))

    best = minimize_scalar(nll, bounds=(np.log(0.05), np.log(20.0)), method="bounded").x
    net.temperature.fill_(float(np.exp(best)))
    return float(net.temperature)


@torch.no_grad()
def predict_cnn(net: LeNet1d, X: np.ndarray, batch_size: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """Predicted class index and the softmax probabilities (n, n_classes) of each window, at its temperature."""
    net.eval()
    probs = [
        torch.softmax(
            net(torch.as_tensor(X[i : i + batch_size], dtype=torch.float32)) / net.temperature, dim=1
        )
        for i in range(0, len(X), batch_size)
    ]
    p = torch.cat(probs).numpy() if probs else np.empty((0, len(CLASSES)), np.float32)
    return p.argmax(axis=1), p


@torch.no_grad()
def predict_series(
    net: LeNet1d, series: np.ndarray, starts: np.ndarray, batch_size: int = 4096
) -> tuple[np.ndarray, np.ndarray]:
    """predict_cnn on the windows of `series` that begin at `starts`, without cutting them out first.

    With raw scaling the convolution blocks are shift-equivariant in steps of pool^blocks samples: for
    windows whose starts agree modulo that step, the blocks run once over the series, and the first
    fully connected layer, which sees a window's convolved features as one block, is itself a
    convolution over the result, strided by the windows' spacing. A diagnosis stride of 40 samples thus
    convolves each sample once instead of window / stride (12.5) times, and no window is copied. Each
    window still depends on its own samples only, so a non-finite sample outside it changes nothing.
    Equal to predict_cnn up to float rounding.
    """
    starts = np.asarray(starts, np.int64)
    window = net.window
    x = torch.tensor(np.asarray(series), dtype=torch.float32)
    if net.params.scaling != "raw" or not len(starts):  # a standardised window is not a slice of the series
        return predict_cnn(
            net, x[torch.from_numpy(starts[:, None] + np.arange(window))][:, None, :].numpy(), batch_size
        )
    net.eval()
    step = net.params.pool ** len(net.params.filters)
    blocks = net.features[:-1]  # without the final Flatten
    fc, rest = net.head[0], net.head[1:]
    convolved_inputs = fc.in_features - (len(FEATURES) if net.params.features else 0)
    kernel = fc.weight[:, :convolved_inputs].reshape(fc.out_features, -1, net.conv_length)
    p = np.empty((len(starts), net.n_classes), np.float32)
    for remainder in np.unique(starts % step):
        mine = np.flatnonzero(starts % step == remainder)
        first, last = int(starts[mine].min()), int(starts[mine].max())
        offsets = (starts[mine] - first) // step
        gaps = np.diff(np.unique(offsets))
        spacing = int(np.gcd.reduce(gaps)) if len(gaps) else 1
        convolved = blocks(x[first : last + window][None, None])  # (1, channels, positions)
        hidden = torch.nn.functional.conv1d(convolved, kernel, fc.bias, stride=spacing)[0]
        h = hidden[:, torch.from_numpy(offsets // spacing)].T  # (windows, fc outputs)
        if net.params.features:
            for b in range(0, len(mine), batch_size):
                cut = x[torch.from_numpy(starts[mine[b : b + batch_size]])[:, None] + torch.arange(window)]
                h[b : b + batch_size] += (
                    torch.cat(net.extras(cut[:, None, :]), dim=1) @ fc.weight[:, convolved_inputs:].T
                )
        p[mine] = torch.softmax(rest(h) / net.temperature, dim=1).numpy()
    return p.argmax(axis=1), p


def save_cnn(net: LeNet1d, directory: str | Path) -> None:
    """state_dict via torch.save (cnn.pt) and the section and shapes that rebuild it as JSON (cnn.json)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    torch.save(net.state_dict(), directory / WEIGHTS_FILE)
    (directory / HPARAMS_FILE).write_text(json.dumps({"format": FORMAT, "arch": net.arch}, indent=2) + "\n")


def load_cnn(directory: str | Path) -> LeNet1d:
    """Rebuild a saved CNN; a missing, corrupt or mismatched file is a ModelFileError naming it."""
    directory = Path(directory)
    hp_path, w_path = directory / HPARAMS_FILE, directory / WEIGHTS_FILE
    for path in (hp_path, w_path):
        if not path.is_file():
            raise ModelFileError(f"{path}: no such file")
    try:
        meta = json.loads(hp_path.read_text())
        if meta.get("format") != FORMAT:
            raise ValueError(
                f"format is {meta.get('format')!r}, expected {FORMAT!r} (saved by another aerofdi version: retrain it)"
            )
        arch = meta["arch"]
        net = LeNet1d(
            CNNParams.model_validate(arch["cnn"]), arch["window"], arch["n_classes"], arch["outlier_k"]
        )
    except (ValueError, TypeError, KeyError, AttributeError) as error:
        raise ModelFileError(f"{hp_path}: not a readable CNN description ({error})") from error
    try:
        state = torch.load(w_path, map_location="cpu", weights_only=True)
        net.load_state_dict(state)
    except Exception as error:  # torch raises several types for a damaged file
        raise ModelFileError(f"{w_path}: not a readable CNN state_dict ({error})") from error
    return net.eval()
