"""How a study's trainings use the cores: one process per core (studies/README.md), one thread each."""

from __future__ import annotations

from typing import TypeVar

from aerofdi.classifier.params import ClassifierParams
from aerofdi.predictor.params import PredictorParams

STUDY_THREADS = 1
Trained = TypeVar("Trained", PredictorParams, ClassifierParams)


def on_study_threads(section: Trained) -> Trained:
    """A predictor or classifier section with its trainer on STUDY_THREADS: the pipeline's defaults give
    its one stage at a time every core, which two study processes on two cores would fight over."""
    trainer = section.trainer.model_copy(update={"threads": STUDY_THREADS})
    return section.model_copy(update={"trainer": trainer})
