"""The physics study's table: a line for each linear model's own error and one per predictor trained on it."""

from __future__ import annotations

from aerofdi.studies.physics import HEADLINE, MONO_CHECK, comparison_table


def test_each_model_has_its_own_line_and_one_per_predictor_with_healthy_and_fault_error():
    def spread(mean: float) -> dict:
        return {"mean": mean, "std": 0.0, "n": 1}

    healthy, faults = f"{HEADLINE}_healthy", f"{HEADLINE}_during_faults"
    summary = {
        "1pt": {
            "points": [52.5],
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
    assert lines[0] == "| 1pt | 52.5 | physics | 0.3000 | 0.2900 | 0.3100 | – |"
    assert lines[1].startswith("| 1pt | 52.5 | lstm_hybrid | 0.2000 ± 0.0000 (1) | 0.1000 ± 0.0000 (1) | – |")
    assert lines[2] == (
        "| 1pt | 52.5 | pgnn_lstm | 0.0500 ± 0.0000 (1) | 0.0400 ± 0.0000 (1) | 0.0600 ± 0.0000 (1) "
        "| 0.000 ± 0.000 (1) |"
    )
