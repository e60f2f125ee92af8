"""Frames rebuilt in one construction: what a streamed chunk of 41 rows can afford.

`DataFrame.assign` and `frame[c] = ...` copy the frame and then insert column by column; on a chunk of
a streamed recording that overhead, not the arithmetic, was most of its cost (9 ms to normalise 20
columns, 2 ms as one construction).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import numpy as np
import pandas as pd

# A frame, or its columns as arrays by name: what a reader of columns takes, so that a streamed chunk
# need not frame the rows it only reads (framing a 1-s chunk's residual window cost more than reading it).
Columns = pd.DataFrame | Mapping[str, np.ndarray]


def with_columns(frame: pd.DataFrame, columns: Mapping[str, np.ndarray | pd.Series]) -> pd.DataFrame:
    """`frame` with `columns` in place of its own of those names, the others appended; as `assign`."""
    merged = {c: columns[c] if c in columns else frame[c] for c in frame.columns}
    out = pd.DataFrame(merged | {c: v for c, v in columns.items() if c not in merged}, index=frame.index)
    out.attrs = copy.deepcopy(frame.attrs)  # as pandas copies them
    return out
