"""Stage `ingest`: validate every rig file of the source and split the dataset by recording."""

from __future__ import annotations

import json
from pathlib import Path

from aerofdi import paths
from aerofdi.config import SPLITS, load_params
from aerofdi.data.contract import ContractError
from aerofdi.data.ingest import IngestError, read_source, split_summary
from aerofdi.stages import atomic_dir, run, write_json


def source_dir(source: str) -> Path:
    """The folder of rig files: the virtual rig's output, or the user's directory."""
    return paths.VIRTUAL_RAW if source == "virtual" else Path(source)


def main() -> None:
    params = load_params(paths.PARAMS)
    splits, manifest = read_source(source_dir(params.ingest.source), params.contract, params.ingest.split)
    with atomic_dir(paths.INTERIM) as out:
        for split in SPLITS:
            splits[split].to_parquet(paths.split_file(out, split), index=False)
        (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    summary = split_summary(manifest)
    write_json(paths.METRICS / "ingest.json", summary)
    for split in SPLITS:
        s = summary.get(split, {"recordings": 0, "samples": 0, "standard_day": 0})
        standard = (
            f", {s['standard_day']} without T2/P2: taken at the standard day" if s["standard_day"] else ""
        )
        print(f"ingest: {split:8s} {s['recordings']:4d} recordings {s['samples']:9d} samples{standard}")


if __name__ == "__main__":
    run("ingest", main, (IngestError, ContractError))
