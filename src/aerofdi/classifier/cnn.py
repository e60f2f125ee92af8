"""The per-sensor fault classifier: a LeNet-style 1-D CNN on residual windows (paper §3.5, Table 4).

This module is the network, its prediction and its files, in torch alone (a diagnosis loads it without
Lightning); `classifier.training` trains it.

Input scaling: residuals are already z-scored per sensor, so the default feeds the window as it is
(`raw`), keeping the level that tells a bias. `window` standardises each window and hands its mean and
log-std to the fully connected layer instead. On the virtual rig's physics-only residuals (2000 steps,
seed 7) raw had the higher validation balanced accuracy on 5 of the 6 sensors (P31 the exception).

Features head (`cnn.features`): the fully connected layer also sees the random forest's handcrafted
features of the window (`classifier.features`: spread, extremes, kurtosis, isolated outliers against
the healthy noise, dominant frequency...), standardised on the training windows and asinh-compressed.
They are computed inside the forward pass, so a saved CNN carries their scales and needs nothing else.

Context (`cnn.context`, `classifier.params.Context`): the convolutions also see, over the window, the
other five sensors' residuals (asinh-compressed in the forward pass) or the sensor's own prediction; the
features head still reads the sensor's own residual alone.
"""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path

import numpy as np
import torch
from torch import nn

from aerofdi.channels import CLASSES, SENSORS
from aerofdi.classifier.features import FEATURES, features_of, healthy_scales
from aerofdi.classifier.params import CNNParams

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
        layers, channels = [], self.in_channels
        for f in params.filters:
            layers += [nn.Conv1d(channels, f, params.kernel), nn.ReLU(), nn.MaxPool1d(params.pool)]
            channels = f
        self.features = nn.Sequential(*layers, nn.Flatten())
        extra = (2 * self.in_channels if params.scaling == "window" else 0) + (
            len(FEATURES) if params.features else 0
        )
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
    def in_channels(self) -> int:
        """Series per window: the sensor's residual and its context (`windows.input_series`)."""
        return 1 + {"none": 0, "residuals": len(SENSORS) - 1, "prediction": 1}[self.params.context]

    @property
    def arch(self) -> dict:
        """What rebuilds the network (cnn.json): the section whole, and what is not a setting of it."""
        return {
            "cnn": self.params.model_dump(mode="json"),
            "window": self.window,
            "n_classes": self.n_classes,
            "outlier_k": self.outlier_k,
        }

    def forward(self, x: torch.Tensor, raw_features: torch.Tensor | None = None) -> torch.Tensor:
        """Logits of windows x (n, in_channels, L); `raw_features`, their `raw_features(x)` where computed once for
        many passes (training: they depend on the window and the calibrated scales alone)."""
        return self.head(torch.cat([self.convolved(x), *self.extras(x, raw_features)], dim=1))

    def compressed(self, x: torch.Tensor) -> torch.Tensor:
        """x (..., in_channels, L) as the convolutions read it: the context channels asinh-compressed."""
        if self.params.context != "residuals":
            return x
        return torch.cat([x[..., :1, :], torch.asinh(x[..., 1:, :])], dim=-2)

    def convolved(self, x: torch.Tensor) -> torch.Tensor:
        """The flattened output of the convolution blocks."""
        return self.features(self.scaled(x))

    def scaled(self, x: torch.Tensor) -> torch.Tensor:
        """x (..., in_channels, L) as the convolution blocks read it: compressed, and with `window`
        scaling each window standardised."""
        x = self.compressed(x)
        if self.params.scaling == "window":
            mean, std = x.mean(dim=-1, keepdim=True), x.std(dim=-1, keepdim=True)
            x = (x - mean) / (std + EPS)
        return x

    def levels(self, x: torch.Tensor) -> list[torch.Tensor]:
        """With `window` scaling, each window's level and log-spread, which its standardised
        convolutions no longer see; nothing otherwise."""
        if self.params.scaling != "window":
            return []
        compressed = self.compressed(x)
        return [compressed.mean(dim=-1), torch.log(compressed.std(dim=-1) + EPS)]

    def extras(self, x: torch.Tensor, raw_features: torch.Tensor | None = None) -> list[torch.Tensor]:
        """What the fully connected layer sees beside the convolutions: level, spread, features."""
        out = self.levels(x)
        if self.params.features:
            f = self.raw_features(x) if raw_features is None else raw_features
            out.append(torch.asinh((f - self.feature_mean) / self.feature_std))  # asinh: circuits' extremes
        return out

    def raw_features(self, x: torch.Tensor) -> torch.Tensor:
        """The handcrafted features of windows x (n, in_channels, L) of the own residual, before standardisation."""
        spread, noise = self.feature_scales
        return features_of(x[:, 0, :], spread, noise, self.outlier_k)

    @torch.no_grad()
    def calibrate_features(self, X: np.ndarray, y: np.ndarray) -> torch.Tensor:
        """The features' healthy scales and standardisation, from the training windows; returns those
        windows' raw features (training feeds them in rather than computing them at every step)."""
        self.feature_scales.copy_(torch.tensor(healthy_scales(np.asarray(X)[:, :1], y)))
        f = self.raw_features(torch.as_tensor(np.asarray(X), dtype=torch.float32))
        self.feature_mean.copy_(f.mean(dim=0))
        self.feature_std.copy_(f.std(dim=0).clamp_min(EPS))
        return f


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
    """predict_cnn on the windows of `series` (samples,) or (in_channels, samples) that begin at `starts`,
    without cutting them out first.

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
    x = x[None] if x.ndim == 1 else x
    if x.shape[0] != net.in_channels:
        raise ValueError(f"the series has {x.shape[0]} channels, the CNN reads {net.in_channels}")
    # A standardised window is not a slice of the series; and one window (a stream's feed) gains nothing
    # from sharing convolutions, while their bookkeeping costs it a third more than the network alone.
    if net.params.scaling != "raw" or len(starts) < 2:
        cut = x[:, torch.from_numpy(starts[:, None] + np.arange(window))]  # (channels, windows, L)
        return predict_cnn(net, cut.transpose(0, 1).numpy(), batch_size)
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
        convolved = blocks(net.compressed(x[None, :, first : last + window]))  # (1, channels, positions)
        hidden = torch.nn.functional.conv1d(convolved, kernel, fc.bias, stride=spacing)[0]
        h = hidden[:, torch.from_numpy(offsets // spacing)].T  # (windows, fc outputs)
        if net.params.features:
            for b in range(0, len(mine), batch_size):
                cut = x[0, torch.from_numpy(starts[mine[b : b + batch_size]])[:, None] + torch.arange(window)]
                h[b : b + batch_size] += (
                    torch.cat(net.extras(cut[:, None, :]), dim=1) @ fc.weight[:, convolved_inputs:].T
                )
        p[mine] = torch.softmax(rest(h) / net.temperature, dim=1).numpy()
    return p.argmax(axis=1), p


class CNNBank:
    """Several CNNs of one architecture run as one network, each on its own window: a stream's feed
    brings one window per sensor, and six passes of a small network cost six times its fixed cost per
    operation (about 1.3 ms a pass on a 2-core machine) for little arithmetic. Their convolutions run
    grouped and their fully connected layers as batched products, layer by layer as each network is
    built (a layer this does not know leaves the networks unbanked: `of` gives None). Equal to each
    network on its window up to float rounding. The weights are stacked when the bank is made: a
    network changed in place afterwards is not seen.
    """

    @torch.no_grad()  # the stacks are copies for predicting: no gradient history (they deep-copy)
    def __init__(self, nets: list[LeNet1d]):
        self.nets, first = nets, nets[0]
        if any(type(net) is not LeNet1d or net.arch != first.arch for net in nets):
            raise ValueError("a bank holds LeNet1d networks of one architecture")
        self.features = [_stacked(layers) for layers in zip(*(net.features for net in nets))]
        self.head = [_stacked(layers) for layers in zip(*(net.head for net in nets))]
        if first.params.features:
            spread, noise = torch.stack([net.feature_scales for net in nets]).T[:, :, None]
            self.scales = spread, noise
            self.feature_mean = torch.stack([net.feature_mean for net in nets])
            self.feature_std = torch.stack([net.feature_std for net in nets])
        self.temperature = torch.stack([net.temperature for net in nets])[:, None]

    @classmethod
    def of(cls, nets: list[LeNet1d]) -> CNNBank | None:
        """The bank of `nets`, or None where they cannot share one (architectures or layers)."""
        try:
            return cls(nets)
        except ValueError:
            return None

    @torch.no_grad()
    def probabilities(self, x: torch.Tensor) -> torch.Tensor:
        """Softmax probabilities (networks, n_classes) at each network's temperature of its window x[i]
        (networks, in_channels, L): what `predict_cnn` gives each network for its one window."""
        first, g = self.nets[0], len(self.nets)
        h = first.scaled(x).reshape(1, -1, x.shape[-1])  # the networks' channels side by side
        for layer in self.features:
            h = layer(h, g)
        parts = [h, *first.levels(x)]
        if first.params.features:
            f = features_of(x[:, 0, :], *self.scales, first.outlier_k)
            parts.append(torch.asinh((f - self.feature_mean) / self.feature_std))
        h = torch.cat(parts, dim=1)
        for layer in self.head:
            h = layer(h, g)
        return torch.softmax(h / self.temperature, dim=1)


def _stacked(layers: tuple[nn.Module, ...]):
    """One layer of every network of a bank as a function of (its input, the number of networks): the
    input side by side, (1, networks x channels, L), through the convolution blocks; one row a network,
    (networks, width), through the fully connected layers. Partials of module functions, so that a
    diagnoser that has banked its CNNs still pickles (the benchmark sends it to its workers)."""
    first = layers[0]
    if isinstance(first, nn.Conv1d | nn.Linear) and first.bias is None:
        raise ValueError("a bank stacks layers with a bias")
    if isinstance(first, nn.Conv1d):
        if (first.groups, first.stride, first.padding, first.dilation) != (1, (1,), (0,), (1,)):
            raise ValueError("a bank stacks plain convolutions: no groups, stride, padding or dilation")
        return partial(_grouped, torch.cat([c.weight for c in layers]), torch.cat([c.bias for c in layers]))
    if isinstance(first, nn.Linear):
        return partial(
            _batched, torch.stack([c.weight for c in layers]), torch.stack([c.bias for c in layers])
        )
    if isinstance(first, nn.Flatten):
        return _flattened
    if isinstance(first, nn.Dropout):  # off when predicting
        return _unchanged
    if isinstance(first, nn.ReLU | nn.MaxPool1d):  # no weights: the same for every network
        return partial(_shared, first)
    raise ValueError(f"a bank cannot stack {type(first).__name__} layers")


def _grouped(weight: torch.Tensor, bias: torch.Tensor, h: torch.Tensor, g: int) -> torch.Tensor:
    return torch.nn.functional.conv1d(h, weight, bias, groups=g)


def _batched(weight: torch.Tensor, bias: torch.Tensor, h: torch.Tensor, g: int) -> torch.Tensor:
    # einsum: on one thread 0.3 ms for the first layer of six CNNs, where baddbmm took 2.4
    return torch.einsum("gi,goi->go", h, weight) + bias


def _flattened(h: torch.Tensor, g: int) -> torch.Tensor:
    return h.reshape(g, -1)


def _unchanged(h: torch.Tensor, g: int) -> torch.Tensor:
    return h


def _shared(layer: nn.Module, h: torch.Tensor, g: int) -> torch.Tensor:
    return layer(h)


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
