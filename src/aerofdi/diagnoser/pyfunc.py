"""The diagnoser as one MLflow pyfunc model, registered with the aliases `challenger` and `champion`.

Input: one recording as a DataFrame in the rig-data contract (`time`, the inputs and the sensors as
float columns, any number of rows from one window up; `PLA` and the fault labels optional, ignored).
Output, chosen by the `output` param of `predict`:
- `windows` (default): one row per (sensor, window): start, end, their times, class and the eight
  class probabilities p_short_circuit ... p_normal;
- `samples`: one row per sample: per sensor the reading, the prediction (pred_, physical units), the
  residual (normalised), the sample's class and confidence, and the reconstructed signal;
- `intervals`: one row per fault interval: sensor, kind, start, end, times, confidence, detected_at
  (when its alarm was raised) and cleared_at (when it cleared; NaN: standing at the recording's end).

The model folder holds the diagnoser folder as its artifact (weights as state_dicts, loaded with
`weights_only=True`), the aerofdi source as code (the model runs the code it was trained with) and
pinned pip requirements, so logging never spends seconds inferring them. It is logged from code
(`model_code.py`), so it holds no pickle either.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from importlib.metadata import version
from pathlib import Path

import mlflow
import numpy as np
import pandas as pd
from mlflow.models import ModelSignature
from mlflow.types.schema import ColSpec, ParamSchema, ParamSpec, Schema

import aerofdi
from aerofdi.channels import AMBIENT, SENSORS, fault_column
from aerofdi.data.contract import REQUIRED
from aerofdi.diagnoser.core import PROBABILITIES, Diagnoser
from aerofdi.diagnoser.files import load_diagnoser, save_diagnoser
from aerofdi.tracking import CHALLENGER, CHAMPION

ARTIFACT = "diagnoser"
MODEL_CODE = Path(__file__).with_name("model_code.py")
OUTPUTS = ("windows", "samples", "intervals")
# Distributions the diagnoser imports at run time (aerofdi itself travels as code).
RUNTIME = (
    "torch",
    "mlflow",
    "numpy",
    "pandas",
    "scipy",
    "pyarrow",
    "pydantic",
    "PyYAML",
    "control",
)


class DiagnoserModel(mlflow.pyfunc.PythonModel):
    """`predict(recording, params={"output": ...})` -> the diagnosis table that `output` names."""

    def load_context(self, context) -> None:
        self.diagnoser = load_diagnoser(Path(context.artifacts[ARTIFACT]))

    def predict(self, context, model_input: pd.DataFrame, params: dict | None = None) -> pd.DataFrame:
        output = (params or {}).get("output", OUTPUTS[0])
        if output not in OUTPUTS:
            raise ValueError(f"output {output!r}: choose one of {', '.join(OUTPUTS)}")
        return getattr(self.diagnoser.diagnose(model_input, name="input"), output)


def signature() -> ModelSignature:
    """The rig-data contract as the input schema; the `windows` table as the output schema."""
    # MLflow drops the columns its schema does not name: a rig's T2, P2 would become the standard day.
    optional = [ColSpec("double", name, required=False) for name in ("PLA", *AMBIENT)]
    optional += [ColSpec("string", fault_column(s), required=False) for s in SENSORS]
    outputs = [
        ColSpec("string", "sensor"),
        ColSpec("long", "start"),
        ColSpec("long", "end"),
        ColSpec("double", "start_time"),
        ColSpec("double", "end_time"),
        ColSpec("string", "class"),
    ]
    return ModelSignature(
        inputs=Schema([ColSpec("double", name) for name in REQUIRED] + optional),
        outputs=Schema(outputs + [ColSpec("float", p) for p in PROBABILITIES]),
        params=ParamSchema([ParamSpec("output", "string", OUTPUTS[0])]),
    )


def input_example(diagnoser: Diagnoser) -> pd.DataFrame:
    """One window of a steady engine at the training means: the shortest recording the model takes."""
    settings = diagnoser.settings
    rows = np.arange(settings.window)
    frame = pd.DataFrame({"time": rows / settings.contract.sample_rate_hz})
    for name in REQUIRED[1:]:
        frame[name] = diagnoser.scaler.mean[name]
    return frame


def pip_requirements() -> list[str]:
    """The runtime distributions at their installed versions (without a local tag such as +cpu)."""
    return [f"{name}=={version(name).split('+')[0]}" for name in RUNTIME]


def log_diagnoser(
    diagnoser: Diagnoser, registered_model: str, description: str = "", tags: Mapping[str, str] | None = None
) -> dict:
    """Log the diagnoser to the active run, register a version with `description` and `tags`, alias it;
    what was registered.

    Every version becomes `challenger`; the first version of the name also becomes `champion`
    (promoting a later one is the retraining gate's decision).
    """
    with tempfile.TemporaryDirectory(prefix="aerofdi-diagnoser-") as work:
        folder = save_diagnoser(diagnoser, Path(work) / ARTIFACT)
        info = mlflow.pyfunc.log_model(
            name="diagnoser",
            python_model=str(MODEL_CODE),
            artifacts={ARTIFACT: str(folder)},
            code_paths=[str(Path(aerofdi.__file__).parent)],
            pip_requirements=pip_requirements(),
            signature=signature(),
            input_example=input_example(diagnoser),
            registered_model_name=registered_model,
        )
    version_ = str(info.registered_model_version)
    client = mlflow.MlflowClient()
    if description:
        client.update_model_version(registered_model, version_, description=description)
    for key, value in (tags or {}).items():
        client.set_model_version_tag(registered_model, version_, key, value)
    aliases = [CHALLENGER] + ([CHAMPION] if version_ == "1" else [])
    for alias in aliases:
        client.set_registered_model_alias(registered_model, alias, version_)
    return {
        "name": registered_model,
        "version": version_,
        "aliases": aliases,
        "run_id": info.run_id,
        "model_uri": f"models:/{registered_model}/{version_}",
        "logged_model_uri": info.model_uri,
    }
