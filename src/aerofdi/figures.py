"""Saving matplotlib figures the one way every stage and study does: headless, PNG, parent folder made."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Lay out, write and close `fig`; returns its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
