"""Thin DVC stage entry points: read params, call the pipeline's functions, write outputs atomically."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

from aerofdi.atomic import atomic_dir

RESTORE_HINT = (
    "Nothing was written. DVC removed this stage's previous outputs before running it; "
    "`dvc checkout` restores them from its cache."
)


def run(stage: str, body: Callable[[], None], expected: tuple[type[Exception], ...]) -> None:
    """Run a stage; an expected failure (bad data, bad model) prints its report, not a traceback."""
    try:
        body()
    except expected as error:
        print(f"aerofdi {stage}: {error}\n{RESTORE_HINT}", file=sys.stderr)
        sys.exit(1)


def write_json(path: Path, payload: dict) -> None:
    from aerofdi.atomic import atomic_write_text

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(payload, indent=2, sort_keys=True) + "\n")


__all__ = ["atomic_dir", "run", "write_json", "RESTORE_HINT"]
