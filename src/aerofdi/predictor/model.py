"""The networks (Table 3's LSTM and a per-time-step MLP), the predictor around them, and their files."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from aerofdi.atomic import atomic_write, atomic_write_text
from aerofdi.channels import SENSORS
from aerofdi.predictor.ambient import DayCorrection
from aerofdi.predictor.data import PHYSICS_SLICE, input_columns
from aerofdi.predictor.params import NetworkParams, PredictorParams, resolve

# 4: the residual PGNNs' day correction; 3: twelve features (the ambient inputs T2 and P2), the PGNNs
# residual; 2: the predictor section whole
WEIGHTS = "predictor.pt"
HPARAMS = "predictor.json"
FORMAT = "aerofdi-predictor/4"
DAYLESS = "aerofdi-predictor/3"  # still read: its residual PGNNs predict as before, with no day correction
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
        return self.run(x, dropout)[0]

    def run(self, x: Tensor, dropout: bool = True, state: list | None = None) -> tuple[Tensor, list]:
        """The output over the rows x, with the recurrent layers run on from `state` (each one's (h, c);
        None: zero), and the state after them: a stream runs a pass on from feed to feed. An MLP's
        layers carry none: its state is [] and `state` is not read."""
        h, after = x, []
        for i, (layer, p) in enumerate(zip(self.layers, self.rates)):
            if self.recurrent:
                h, carried = layer(h, None if state is None else state[i])
                after.append(carried)
            else:
                h = torch.relu(layer(h))
            h = F.dropout(h, p, self.training and dropout)
        return self.out(torch.relu(self.fc(h))), after


class Predictor(nn.Module):
    """The predictor a diagnosis runs: the network on its input columns, plus the physics when residual.

    The PGNNs are residual: the network corrects the physics prediction moved to the recording's day
    (`ambient.DayCorrection`, fitted in closed form before training), its output layer zero at the start,
    so an untrained PGNN is that prediction and training can only move it where data says so.
    Built from the `predictor:` section (through the variant's setup, `params.resolve`) and the physics
    model's gains (`GainTable.to_dict()`, for R_mono in training); both are what predictor.json keeps.
    Needs no Lightning: loading one for a diagnosis imports torch alone (predictor.module trains it).
    """

    def __init__(self, params: PredictorParams | dict, gains: dict | None = None):
        super().__init__()
        self.params = PredictorParams.model_validate(params)
        self.resolved = resolve(self.params)
        self.gains = gains
        columns = input_columns(self.resolved.hybrid)
        self.net = PredictorNet(self.resolved.network, len(columns), self.params.network)
        if self.resolved.residual:  # the correction starts at zero: training starts from the physics
            nn.init.zeros_(self.net.out.weight)
            nn.init.zeros_(self.net.out.bias)
            self.day = DayCorrection()
        self.register_buffer("columns", torch.tensor(columns, dtype=torch.long), persistent=False)

    @property
    def description(self) -> dict:
        """What rebuilds it (predictor.json without the format): the section as JSON and the gains."""
        return {"params": self.params.model_dump(mode="json"), "gains": self.gains}

    def forward(self, x: Tensor, dropout: bool = True) -> Tensor:
        """Predicted sensors (B, T, 6) from the full hybrid features (B, T, 12): the network's output, or
        (residual) the physics prediction, its day correction and the network's correction."""
        return self.run(x, dropout)[0]

    def run(self, x: Tensor, dropout: bool = True, state: list | None = None) -> tuple[Tensor, list]:
        """`forward`, the network run on from `state`, and the state after x (`PredictorNet.run`)."""
        y, after = self.net.run(x.index_select(-1, self.columns), dropout, state)
        return (y + self.start(x) if self.resolved.residual else y), after

    def start(self, x: Tensor) -> Tensor:
        """What the network corrects and the physics loss holds it to: the physics prediction, on the
        recording's day for the residual PGNNs (held to the physics alone, the network would learn to
        undo the day correction wherever a fault leaves no label)."""
        physics = x[..., PHYSICS_SLICE]
        return physics + self.day(x) if self.resolved.residual else physics


# ---------------------------------------------------------------- files


class PredictorFileError(ValueError):
    """A saved predictor that cannot be read or does not fit its hyperparameters."""


def save_predictor(predictor: Predictor, weights: Path, hparams: Path) -> None:
    """The network's state_dict (torch.save) and the section and gains that rebuild it (JSON), atomically.

    torch.save writes through a file object: given a path, it names the archive inside after the file,
    here a randomly named temporary one, and the same weights would give other bytes.
    """
    with atomic_write(Path(weights)) as tmp, open(tmp, "wb") as f:
        torch.save(predictor.state_dict(), f)
    atomic_write_text(Path(hparams), json.dumps({"format": FORMAT, **predictor.description}, indent=2) + "\n")


def load_predictor(weights: Path, hparams: Path) -> Predictor:
    """Rebuild the predictor from its JSON and load the weights (weights_only), in eval mode."""
    try:
        raw = json.loads(Path(hparams).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise PredictorFileError(f"{hparams}: not a readable predictor hyperparameter file: {err}") from err
    found = raw.get("format") if isinstance(raw, dict) else None
    if found not in (FORMAT, DAYLESS):
        why = OLD_FORMATS.get(found, "saved by another aerofdi version")
        raise PredictorFileError(f"{hparams}: format is {found!r}, expected {FORMAT!r} ({why}: retrain it)")
    try:
        predictor = Predictor(raw["params"], raw["gains"])
    except (TypeError, ValueError, KeyError) as err:  # pydantic's ValidationError is a ValueError
        raise PredictorFileError(f"{hparams}: hyperparameters do not build a predictor: {err}") from err
    try:
        state = torch.load(Path(weights), map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises several types for a truncated or foreign file
        raise PredictorFileError(f"{weights}: not a readable state_dict: {err}") from err
    if found == DAYLESS and predictor.resolved.residual and isinstance(state, dict):
        state.setdefault("day.coef", predictor.day.coef)  # zero: the physics as it was
    try:
        predictor.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as err:
        raise PredictorFileError(
            f"{weights}: does not fit the network described by {hparams}: {err}"
        ) from err
    return predictor.eval()
