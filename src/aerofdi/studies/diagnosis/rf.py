"""Stage `diagnosis_rf@<source>-<sensor>`: the random forest (`studies.rf`) on handcrafted window features."""

from __future__ import annotations

import numpy as np
import typer

from aerofdi import paths
from aerofdi.classifier.forest import fit_rf
from aerofdi.config import load_params
from aerofdi.studies.diagnosis.evaluate import Method, run_row


def main(source: str, sensor: str) -> None:
    params = load_params(paths.PARAMS)
    rf, outlier_k, seed = params.studies.rf, params.classifier.outlier_k, params.classifier.seed
    method = Method(
        lambda w: fit_rf(w["train"].own, w["train"].y, rf, outlier_k, seed),
        lambda model, w, _: model.predict(w.own).astype(np.int64),
    )
    run_row(f"{source}_rf", source, sensor, method, augment=params.classifier.augment_signs)


if __name__ == "__main__":
    typer.run(main)
