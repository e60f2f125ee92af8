"""Stage `diagnosis_maps@<source>`: PCA and t-SNE maps of each sensor's test windows of one residual source.

Apart from the windows, so that the windows' stage keeps only cached outputs (DVC's run-cache can then
restore it on another machine) while the figures stay in git beside the report.
"""

from __future__ import annotations

import typer

from aerofdi.atomic import atomic_dir
from aerofdi.channels import SENSORS
from aerofdi.classifier.plots import plot_pca, plot_tsne
from aerofdi.studies import layout
from aerofdi.studies.diagnosis.windows import load_windows


def main(source: str) -> None:
    with atomic_dir(layout.DIAGNOSIS_FIGURES / source) as figures:
        for sensor in SENSORS:
            test = load_windows(layout.windows_dir(source) / sensor)["test"]
            title = f"{sensor}, {source} residual windows (test)"
            plot_pca(test.own, test.y, figures / f"{sensor}_pca.png", f"PCA: {title}")
            plot_tsne(test.own, test.y, figures / f"{sensor}_tsne.png", f"t-SNE: {title}", max_points=1500)


if __name__ == "__main__":
    typer.run(main)
