"""What `aerofdi diagnose` shows of a Diagnosis: the fault-interval table and one figure per recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from aerofdi.atomic import atomic_write
from aerofdi.channels import FAULT_TYPES, SENSORS, UNITS, UNKNOWN, prediction_column
from aerofdi.classifier.windows import residual_column
from aerofdi.diagnoser.core import Diagnosis

COLOURS = dict(zip((*FAULT_TYPES, UNKNOWN), colormaps["tab10"].colors[1:]))
FIGURE_COLUMNS = 1000  # envelope bins per line: about the pixels of one axis at the figure's size and dpi


def envelope(
    time: np.ndarray, values: np.ndarray, bins: int = FIGURE_COLUMNS
) -> tuple[np.ndarray, np.ndarray]:
    """The line as drawn: each bin's minimum and maximum, in time order, where the samples outnumber the
    pixels. Every spike and step stays visible, and a long recording draws as fast as a short one."""
    n = len(values)
    if n <= 2 * bins:
        return time, values
    edges = np.linspace(0, n, bins + 1).astype(int)
    low, high = np.minimum.reduceat(values, edges[:-1]), np.maximum.reduceat(values, edges[:-1])
    at_low, at_high = time[edges[:-1]], time[edges[1:] - 1]
    return np.column_stack([at_low, at_high]).ravel(), np.column_stack([low, high]).ravel()


def format_intervals(diagnosis: Diagnosis, name: str) -> str:
    """Per sensor, each fault interval: type, start, end, confidence, when its alarm was raised and
    when it cleared ("standing": not by the recording's end)."""
    lines = [
        name,
        f"  {'sensor':6} {'fault':13} {'start s':>9} {'end s':>9} {'confidence':>10} {'detected s':>10}"
        f" {'cleared s':>9}",
    ]
    for sensor in SENSORS:
        mine = diagnosis.intervals[diagnosis.intervals["sensor"] == sensor]
        if mine.empty:
            lines.append(f"  {sensor:6} {'no fault':13}")
        for row in mine.itertuples(index=False):
            detected = "-" if np.isnan(row.detected_at) else f"{row.detected_at:.2f}"
            cleared = "standing" if np.isnan(row.cleared_at) else f"{row.cleared_at:.2f}"
            lines.append(
                f"  {sensor:6} {row.kind:13} {row.start_time:9.2f} {row.end_time:9.2f} "
                f"{row.confidence:10.2f} {detected:>10} {cleared:>9}"
            )
    return "\n".join(lines)


def plot_diagnosis(diagnosis: Diagnosis, path: Path, title: str = "") -> Path:
    """Per sensor: reading and prediction (left), residual (right), the detected faults shaded on both.

    Drawn on a bare Agg figure: pyplot's import and figure manager are a tenth of `aerofdi diagnose`.
    """
    samples, time = diagnosis.samples, diagnosis.samples["time"].to_numpy()
    fig = Figure(figsize=(14, 2.1 * len(SENSORS)))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(SENSORS), 2, sharex=True, squeeze=False)
    shown = set()
    for (left, right), sensor in zip(axes, SENSORS):
        left.plot(*envelope(time, samples[sensor].to_numpy()), lw=0.6, color="0.35", label="reading")
        left.plot(*envelope(time, samples[prediction_column(sensor)].to_numpy()), lw=0.8, color="tab:blue")
        right.plot(*envelope(time, samples[residual_column(sensor)].to_numpy()), lw=0.6, color="0.35")
        left.set_ylabel(f"{sensor} [{UNITS[sensor]}]")
        right.set_ylabel(f"{sensor} residual [z]")
        for row in diagnosis.intervals[diagnosis.intervals["sensor"] == sensor].itertuples(index=False):
            for ax in (left, right):
                ax.axvspan(row.start_time, row.end_time, color=COLOURS[row.kind], alpha=0.3, lw=0)
            shown.add(row.kind)
    kinds = [k for k in COLOURS if k in shown]
    patches = [Rectangle((0, 0), 1, 1, color=COLOURS[k], alpha=0.3) for k in kinds]
    fig.suptitle(title)
    fig.legend(
        [*axes[0][0].get_lines(), *patches],
        ["reading", "PGNN prediction", *kinds],
        loc="upper center",
        bbox_to_anchor=(0.5, 0.975),
        ncol=2 + len(kinds),
        frameon=False,
    )
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.subplots_adjust(
        left=0.06, right=0.99, bottom=0.05, top=0.93, wspace=0.18, hspace=0.12
    )  # tight_layout: 0.6 s
    path = Path(path)
    with atomic_write(path) as temp:
        fig.savefig(temp, dpi=110, format="png")
    return path
