"""Stage `diagnosis_svm@<source>-<sensor>`: the RBF SVM (`studies.svm`) on one residual source's windows."""

from __future__ import annotations

import numpy as np
import typer

from aerofdi import paths
from aerofdi.classifier.svm import fit_svm
from aerofdi.config import load_params
from aerofdi.studies.diagnosis.evaluate import Method, run_row


def main(source: str, sensor: str) -> None:
    params = load_params(paths.PARAMS)
    svm, seed = params.studies.svm, params.classifier.seed
    method = Method(
        lambda w: fit_svm(w["train"].own, w["train"].y, svm, seed),
        lambda model, w, _: model.predict(w.own).astype(np.int64),
    )
    run_row(f"{source}_svm", source, sensor, method, augment=params.classifier.augment_signs)


if __name__ == "__main__":
    typer.run(main)
