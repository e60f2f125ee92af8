"""The benchmark's reference rows: a forest in the diagnoser's place of the CNN, and the physics prediction
in place of the predictor; the rows scored end to end are in test_pipeline's tiny benchmark."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from aerofdi.benchmark.rows import ForestDiagnoser, PhysicsPrediction, reference_diagnoser
from aerofdi.benchmark.run import metric_names
from aerofdi.channels import CLASSES, NORMAL
from aerofdi.classifier.forest import fit_rf
from aerofdi.classifier.params import RFParams
from aerofdi.classifier.windows import CLASS_INDEX, residual_column
from aerofdi.diagnoser.core import DiagnoserSettings
from aerofdi.predictor.data import PHYSICS_SLICE
from aerofdi.predictor.params import PredictParams

WINDOW = 40


@pytest.fixture(scope="module")
def forest_diagnoser(params):
    """A forest that tells a bias of +1 from noise, in the N1 place of a diagnoser with no other parts."""
    rng = np.random.default_rng(3)
    X = rng.normal(0, 0.1, (200, 1, WINDOW))
    y = np.full(200, CLASS_INDEX[NORMAL])
    X[100:] += 1.0
    y[100:] = CLASS_INDEX["bias"]
    forest = fit_rf(X, y, RFParams(n_estimators=20), outlier_k=3.0, seed=0)
    settings = DiagnoserSettings(window=WINDOW, stride=10, predict=PredictParams(), contract=params.contract)
    return ForestDiagnoser(None, None, None, {}, settings, forests={"N1": forest})


def test_a_forest_row_classifies_the_windows_at_their_starts_with_every_class_a_column(forest_diagnoser):
    series = np.random.default_rng(4).normal(0, 0.1, 400)
    series[200:] += 1.0
    starts = np.arange(0, 400 - WINDOW + 1, 10)
    residuals = pd.DataFrame({residual_column("N1"): series})
    classes, p = forest_diagnoser.window_probabilities("N1", residuals, starts)
    assert p.shape == (len(starts), len(CLASSES)) and np.allclose(p.sum(axis=1), 1.0)
    learnt = [CLASS_INDEX[NORMAL], CLASS_INDEX["bias"]]
    assert not p[:, [i for i in range(len(CLASSES)) if i not in learnt]].any()  # never seen: probability 0
    assert (classes[starts + WINDOW <= 200] == CLASS_INDEX[NORMAL]).all()
    assert (classes[starts >= 200] == CLASS_INDEX["bias"]).all()
    assert forest_diagnoser.window_probabilities("N1", residuals, starts[:0])[1].shape == (0, len(CLASSES))
    assert forest_diagnoser.bank is None  # a stream's feed is classified by the forests, not the model's CNNs


def test_the_physics_row_predicts_the_physics_inputs_themselves():
    x = torch.randn(2, 7, 12)
    assert torch.equal(PhysicsPrediction()(x), x[..., PHYSICS_SLICE])


def test_an_unknown_row_is_refused(forest_diagnoser, params):
    with pytest.raises(ValueError, match="unknown reference row 'physics_svm': one of physics_rf, pgnn_rf"):
        reference_diagnoser("physics_svm", forest_diagnoser, params)


def test_a_row_named_by_a_model_is_one_segment_of_a_metric_name_that_mlflow_takes():
    from mlflow.utils.validation import _validate_metric_name

    rows = [
        "pgnn_rf",
        "models:/aerofdi-diagnoser/9",
        "./models/",
        "../v9",
        "/abs/m",
        "models:/a@b",
        "models:/a_b",
        "..",
    ]
    names = metric_names(rows)
    assert names[:2] == ["pgnn_rf", "models_aerofdi-diagnoser_9"] and len(set(names)) == len(names)
    for name in names:
        assert "/" not in name
        _validate_metric_name(f"benchmark/{name}/model_minus_row/kappa")  # raises where MLflow would
