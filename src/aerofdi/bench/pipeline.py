"""What `dvc repro` costs: wall time and peak memory per stage from a clean state, and with nothing changed.

One `dvc repro`, as a user runs it: a stage at a time (`--single-item`) would add DVC's start and its
reading of the pipeline to every stage (seconds each).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path


def scratch_clone(root: Path, target: Path) -> Path:
    """The working tree's tracked and unignored files in a fresh folder, with no DVC outputs or cache."""
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=root, capture_output=True, text=True, check=True
    ).stdout.split()
    for name in files:
        if (root / name).is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(root / name, target / name)
    subprocess.run(["git", "init", "-q"], cwd=target, check=True)
    return target


def pipeline(clone: Path) -> dict:
    """`dvc repro` from a clean state as a user runs it, one command, each stage's share of its wall time
    and its peak memory; then a `dvc repro` with nothing changed."""
    dvc = [sys.executable, "-m", "dvc"]
    wall, stages = _watched([*dvc, "repro"], clone)
    noop, ran = _watched([*dvc, "repro"], clone)
    return {
        "stages": stages,
        "total_wall_s": round(wall, 2),
        "peak_mib": max((s["peak_mib"] for s in stages.values()), default=0.0),
        "noop_repro_s": round(noop, 2),
        "noop_ran_nothing": not ran,
    }


RUNNING = re.compile(r"^Running stage '(?P<stage>[^']+)':")


def stage_spans(starts: list[tuple[float, str]], end: float) -> dict[str, float]:
    """Each stage's wall seconds from the times its "Running stage" line came: until the next one, the last
    until `end`. What DVC does before the first stage (reading the pipeline) counts to none."""
    ends = [t for t, _ in starts[1:]] + [end]
    return {stage: round(stop - t, 2) for (t, stage), stop in zip(starts, ends)}


def _watched(command: list[str], cwd: Path, period_s: float = 0.25) -> tuple[float, dict]:
    """Wall seconds of the command; per stage it runs, wall seconds and the peak resident memory (MiB) of its
    processes together (DVC's own aside), sampled every `period_s` (a peak shorter than that can be
    missed; pages the processes share count in each)."""
    import psutil  # dvc's own dependency

    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    start = time.perf_counter()
    proc = subprocess.Popen(
        command,
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        encoding="utf-8",
        errors="replace",  # an undecodable byte must not stop the reader and fill the pipe
    )
    lines: list[str] = []
    starts: list[tuple[float, str]] = []
    reader = threading.Thread(target=_read_stages, args=(proc.stdout, lines, starts, start), daemon=True)
    reader.start()
    peaks: dict[str, float] = {}
    root = psutil.Process(proc.pid)
    try:
        while proc.poll() is None:
            if starts:  # the stage's processes together: a stage may run workers side by side
                rss = sum(_rss(p) for p in root.children(recursive=True))
                peaks[starts[-1][1]] = max(peaks.get(starts[-1][1], 0.0), rss / 2**20)
            time.sleep(period_s)
    except BaseException:
        proc.kill()
        raise
    wall = time.perf_counter() - start
    reader.join()
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{''.join(lines)}")
    spans = stage_spans(starts, wall)
    return wall, {s: {"wall_s": w, "peak_mib": round(peaks.get(s, 0.0), 1)} for s, w in spans.items()}


def _read_stages(stream, lines: list[str], starts: list[tuple[float, str]], start: float) -> None:
    """Collects the output, and the time each stage's "Running stage" line came."""
    for line in stream:
        lines.append(line)
        match = RUNNING.match(line)
        if match:
            starts.append((time.perf_counter() - start, match["stage"]))


def _rss(process) -> int:
    """Resident bytes of a process, 0 once it has ended."""
    import psutil

    try:
        return process.memory_info().rss
    except psutil.Error:
        return 0
