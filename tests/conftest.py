"""Shared fixtures: the repository's own params, read once."""

from __future__ import annotations

from pathlib import Path

import pytest

from aerofdi.config import Params, load_params

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def params() -> Params:
    return load_params(ROOT / "params.yaml")
