"""The physics study: its models (one made to err), its table, and issue 15's targets judged on each model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydantic import ValidationError

from aerofdi.physics.linear_model import LinearModelError, steady_state_gain
from aerofdi.physics.virtual import virtual_linear_model
from aerofdi.studies.params import PhysicsModel, PhysicsStudy
from aerofdi.studies.physics import comparison_table, model_targets
from aerofdi.studies.physics_model import made_to_err
from aerofdi.studies.targets import FAULTS, HEADLINE, HEALTHY, MONO_CHECK


def test_each_model_has_its_own_line_and_one_per_predictor_with_healthy_and_fault_error():
    def spread(mean: float) -> dict:
        return {"mean": mean, "std": 0.0, "n": 1}

    healthy, faults = f"{HEADLINE}_healthy", f"{HEADLINE}_during_faults"
    summary = {
        "1pt": {
            "points": [52.5],
            "gain": 0.5,
            "lag": 2,
            "physics": {HEADLINE: 0.3, healthy: 0.29, faults: 0.31},
            "pgnn_lstm": {
                HEADLINE: spread(0.05),
                healthy: spread(0.04),
                faults: spread(0.06),
                MONO_CHECK: spread(0),
            },
            "lstm_hybrid": {HEADLINE: spread(0.2), healthy: spread(0.1)},  # a metric missing: a dash
        }
    }
    lines = comparison_table(summary).splitlines()[2:]
    assert lines[0] == "| 1pt | 52.5 | 0.5, 2 | physics | 0.3000 | 0.2900 | 0.3100 | – |"
    assert lines[1].startswith(
        "| 1pt | 52.5 | 0.5, 2 | lstm_hybrid | 0.2000 ± 0.0000 (1) | 0.1000 ± 0.0000 (1) | – |"
    )
    assert lines[2] == (
        "| 1pt | 52.5 | 0.5, 2 | pgnn_lstm | 0.0500 ± 0.0000 (1) | 0.0400 ± 0.0000 (1) | 0.0600 ± 0.0000 (1) "
        "| 0.000 ± 0.000 (1) |"
    )


def test_a_model_made_to_err_has_its_gains_scaled_and_its_modes_slowed_at_every_point():
    model = virtual_linear_model([47.5, 57.5])
    poorer = made_to_err(model, gain=0.5, lag=2.0)
    for p, q in zip(model.points, poorer.points, strict=True):
        np.testing.assert_allclose(steady_state_gain(q, 0.0), 0.5 * steady_state_gain(p, 0.0), rtol=1e-9)
        rates = np.sort_complex(np.linalg.eigvals(p.A))
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(q.A)), rates / 2.0, rtol=1e-9)
        np.testing.assert_array_equal(q.y0, p.y0)  # the operating point itself is where it was
    assert made_to_err(model, 1.0, 1.0) == model
    with pytest.raises(LinearModelError, match="continuous-time"):
        made_to_err(dataclasses.replace(model, dt=0.025), 0.5, 2.0)


def test_a_physics_model_name_must_be_usable_as_a_folder_and_a_stage_name():
    assert set(PhysicsStudy().models) == {"1pt", "3pt", "5pt", "poorer"}
    with pytest.raises(ValidationError, match="letters, digits and _ only"):
        PhysicsStudy(models={"3pt-poor": PhysicsModel(points=3, gain=0.5, lag=2.0)})
    with pytest.raises(ValidationError):
        PhysicsModel(points=0, gain=1.0, lag=1.0)


def test_each_model_is_judged_against_its_own_physics_and_the_data_only_lstm_of_the_predictor_study():
    def run(variant: str, overall: float, healthy: float) -> dict:
        metrics = {HEADLINE: overall, HEALTHY: healthy, FAULTS: overall, MONO_CHECK: 0.0}
        return {"size": "full", "variant": variant, "metrics": metrics}

    models = {
        "3pt": {"metrics": {HEADLINE: 0.28, HEALTHY: 0.28, FAULTS: 0.28}},
        "poorer": {"metrics": {HEADLINE: 0.58, HEALTHY: 0.53, FAULTS: 0.63}},
    }
    runs = {"3pt": [run("pgnn_lstm", 0.04, 0.03)], "poorer": [run("pgnn_lstm", 0.45, 0.30)]}
    text = model_targets(models, runs, [run("lstm_data", 0.40, 0.04)])
    sections = dict(part.split("\n\n", 1) for part in text.split("### ")[1:])
    assert set(sections) == {"3pt", "poorer"}
    assert (
        "| full | below lstm_data, beyond the seed spread | worst seed 0.0400, lstm_data's best 0.4000 | met |"
        in (sections["3pt"])
    )
    poorer = sections["poorer"]  # under its own physics, but above the data-only LSTM
    assert (
        "| not worse than physics over all test samples, every seed | worst of 1 seeds 0.4500 against 0.5800 | met |"
        in poorer
    )
    assert (
        "| below lstm_data, beyond the seed spread | worst seed 0.4500, lstm_data's best 0.4000 | **not met** |"
        in poorer
    )
    assert "healthy ≤ 0.5 × physics | mean 0.57, worst seed 0.57 × physics | **not met** |" in poorer
