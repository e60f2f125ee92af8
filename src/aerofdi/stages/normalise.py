"""Stage `normalise`: fit the z-score scaler on the healthy training samples and apply it to every split."""

from __future__ import annotations

import pandas as pd

from aerofdi import paths
from aerofdi.atomic import atomic_write_text
from aerofdi.channels import healthy_mask
from aerofdi.config import SPLITS
from aerofdi.data.normalise import fit_scaler
from aerofdi.stages import atomic_dir, run


def main() -> None:
    frames = {s: pd.read_parquet(paths.split_file(paths.INTERIM, s)) for s in SPLITS}
    scaler = fit_scaler(frames["train"], healthy_mask(frames["train"]))
    paths.MODELS.mkdir(exist_ok=True)
    atomic_write_text(paths.SCALER, scaler.to_json())
    with atomic_dir(paths.PROCESSED) as out:
        for split, frame in frames.items():
            scaler.transform(frame).to_parquet(paths.split_file(out, split), index=False)


if __name__ == "__main__":
    run("normalise", main, (ValueError,))
