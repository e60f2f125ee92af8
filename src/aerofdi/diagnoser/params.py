"""Typed `diagnoser:` section of params.yaml: how the registered diagnoser windows a new recording."""

from __future__ import annotations

from pydantic import Field

from aerofdi.schema import Strict


class DiagnoserParams(Strict):
    """Windows start every `stride` samples (the window length is the classifiers' `residuals.window`)."""

    stride: int = Field(default=40, ge=1)  # 1 s at 40 Hz: a fed second completes one window
