"""Stage `simulate`: the virtual rig writes its scenario's recordings as rig files (data/raw/virtual)."""

from __future__ import annotations

import json

from aerofdi import paths
from aerofdi.config import load_params
from aerofdi.stages import atomic_dir, run


def main() -> None:
    params = load_params(paths.PARAMS)
    with atomic_dir(paths.VIRTUAL_RAW) as out:
        if params.ingest.source != "virtual":
            (out / "README.md").write_text("ingest.source is a rig directory: no virtual recordings.\n")
            return
        from aerofdi.rig.scenario import write_scenario

        plans = write_scenario(
            params.rig, params.faults, params.contract, params.ingest.split, out, progress=_progress
        )
        scenario = [
            {
                "recording": p.recording_id,
                "split": p.split,
                "seed": p.seed,
                "engine_hours": round(p.hours, 3),
                "faults": [f.to_dict() for f in p.faults],
            }
            for p in plans
        ]
        (out / "scenario.json").write_text(json.dumps(scenario, indent=1) + "\n")


def _progress(done: int, total: int) -> None:
    print(f"simulate: {done}/{total} recordings", flush=True)  # once a batch


if __name__ == "__main__":
    run("simulate", main, (ValueError,))
