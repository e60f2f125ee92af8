"""The pyfunc model for MLflow's models-from-code: the model folder then holds code and state_dicts, no pickle."""

from mlflow.models import set_model

from aerofdi.diagnoser.pyfunc import DiagnoserModel

set_model(DiagnoserModel())
