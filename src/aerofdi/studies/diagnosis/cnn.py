"""Stage `diagnosis_cnn@<source>-<sensor>`: the pipeline's CNN (`classifier`) on one residual source's windows."""

from __future__ import annotations

import tempfile
from collections.abc import Mapping

import typer

from aerofdi import paths
from aerofdi.classifier.cnn import predict_cnn
from aerofdi.classifier.params import ClassifierParams
from aerofdi.classifier.training import train_cnn
from aerofdi.classifier.windows import Windows
from aerofdi.config import load_params
from aerofdi.studies.diagnosis.evaluate import Method, run_row
from aerofdi.studies.threads import on_study_threads


def fit(windows: Mapping[str, Windows], classifier: ClassifierParams):
    """Trained as the classify stage trains, the best validation checkpoint kept; the files are not."""
    train, val = windows["train"], windows["val"]
    with tempfile.TemporaryDirectory(prefix="aerofdi-study-cnn-") as work:
        net, _ = train_cnn(train.X, train.y, val.X, val.y, classifier, work)
    return net


def main(source: str, sensor: str) -> None:
    params = load_params(paths.PARAMS)
    classifier = on_study_threads(params.classifier)
    method = Method(lambda w: fit(w, classifier), lambda net, w, _: predict_cnn(net, w.X)[0])
    run_row(f"{source}_cnn", source, sensor, method, augment=classifier.augment_signs)


if __name__ == "__main__":
    typer.run(main)
