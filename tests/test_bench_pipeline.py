"""`aerofdi bench`'s pipeline section: one `dvc repro`, its time and memory shared out to the stages it ran."""

from __future__ import annotations

import sys

from aerofdi.bench.pipeline import _watched, stage_spans


def test_each_stage_runs_until_the_next_begins_and_the_last_until_the_end():
    spans = stage_spans([(1.5, "simulate"), (4.0, "ingest"), (4.5, "classify@N1")], 10.0)
    assert spans == {"simulate": 2.5, "ingest": 0.5, "classify@N1": 5.5}
    assert stage_spans([], 3.0) == {}


def test_a_stage_gets_its_own_wall_time_and_the_memory_its_process_held(tmp_path):
    # A stand-in for dvc: announces two stages, each run by a child process; only the second holds 300 MB.
    script = (
        "import subprocess, sys\n"
        "print(\"Running stage 'small':\", flush=True)\n"
        "subprocess.run([sys.executable, '-c', 'import time; time.sleep(1.0)'])\n"
        "print(\"Running stage 'large':\", flush=True)\n"
        "subprocess.run([sys.executable, '-c', 'import time; b = bytearray(300 * 2**20); time.sleep(1.0)'])\n"
    )
    wall, stages = _watched([sys.executable, "-c", script], tmp_path, period_s=0.05)
    assert list(stages) == ["small", "large"]
    assert all(s["wall_s"] > 0.9 for s in stages.values())  # each slept 1 s in its own stage
    assert sum(s["wall_s"] for s in stages.values()) <= wall
    assert stages["large"]["peak_mib"] > 300 > stages["small"]["peak_mib"]
