"""`aerofdi retrain`: all-or-nothing intake, one retrain at a time, and a gate that never promotes a worse model."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from datetime import date
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from nptdms import ChannelObject, TdmsWriter

from aerofdi.channels import SENSORS, fault_column
from aerofdi.data.contract import ContractError
from aerofdi.data.recordings import find_recordings, read_recording, write_recording
from aerofdi.retrain import RetrainError, intake
from aerofdi.retrain.gate import decide, paired_interval
from aerofdi.retrain.lock import RetrainLocked, lock_holder, retrain_lock
from aerofdi.retrain.params import RetrainParams
from aerofdi.retrain.score import (
    FALSE_ALARMS,
    ISOLATION,
    operator_metric,
    recording_confusions,
    recording_counts,
    sensor_metric,
    window_truth,
)
from shell import sh
from test_contract import rig_frame
from test_pipeline import set_params, tree_md5

ROOT = Path(__file__).resolve().parents[1]
TOLERANCES = RetrainParams(isolation_tolerance=0.05, false_alarm_tolerance=0.5)
ISOLATED, ALARMS = operator_metric(ISOLATION, "holdout"), operator_metric(FALSE_ALARMS, "holdout")


def scores(isolation: float, alarms: float = 1.0) -> dict[str, float]:
    return {ISOLATED: isolation, ALARMS: alarms}


# The gate's decision


def test_the_first_model_is_promoted():
    assert decide(scores(0.1), None, TOLERANCES).promote


def test_a_challenger_within_the_tolerances_is_promoted_and_an_isolation_drop_is_not():
    champion = scores(0.80)
    assert decide(scores(0.77, alarms=1.3), champion, TOLERANCES).promote
    assert decide(scores(0.75), champion, TOLERANCES).promote  # exactly at the tolerance
    rejected = decide(scores(0.74), champion, TOLERANCES)
    assert not rejected.promote and "isolation 0.800 -> 0.740, worse by more than 0.05" in rejected.reason


def test_more_false_alarms_block_promotion_though_isolation_rises():
    decision = decide(scores(0.95, alarms=2.0), scores(0.80, alarms=1.0), TOLERANCES)
    assert not decision.promote
    assert "false alarms per sensor-hour 1.000 -> 2.000, worse by more than 0.5" in decision.reason
    assert "isolation" not in decision.reason  # only what failed


def test_a_score_the_challenger_lost_counts_as_worse_and_one_the_champion_lacked_is_skipped():
    assert not decide(scores(math.nan), scores(0.80), TOLERANCES).promote
    assert decide(scores(0.80), scores(math.nan), TOLERANCES).promote


def _counts(isolated: list[float], alarms: list[float]) -> pd.DataFrame:
    n = len(isolated)
    frame = {"events": [10.0] * n, "detected": [10.0] * n, "isolated": isolated, "alarms": alarms}
    return pd.DataFrame(
        frame | {"hours": [1.0] * n}, index=pd.Index([f"r{i}" for i in range(n)], name="recording")
    )


def test_the_change_interval_resamples_the_same_recordings_for_both_and_narrows_with_more():
    same = _counts([8.0, 6.0, 9.0, 7.0], [0.0, 2.0, 1.0, 0.0])
    assert paired_interval(same, same) == {ISOLATION: [0.0, 0.0], FALSE_ALARMS: [0.0, 0.0]}
    rng = np.random.default_rng(0)
    widths = []
    for n in (8, 128):
        champion = _counts(
            list(rng.integers(5, 10, n).astype(float)), list(rng.poisson(1.0, n).astype(float))
        )
        better = champion.assign(isolated=np.minimum(champion["isolated"] + rng.integers(0, 3, n), 10.0))
        lo, hi = paired_interval(champion, better)[ISOLATION]
        assert lo <= 0.1 * (better.isolated.sum() - champion.isolated.sum()) / n <= hi  # the point change
        assert lo >= 0  # never worse in any recording
        widths.append(hi - lo)
    assert widths[1] < widths[0] / 2


def test_events_detected_isolated_and_false_alarms_are_counted_per_recording():
    frame = pd.DataFrame({fault_column(s): "normal" for s in SENSORS} | {"time": np.arange(400) / 40.0})
    frame.loc[100:199, fault_column("N1")] = "bias"
    intervals = pd.DataFrame(
        {
            "sensor": ["N1", "P6"],
            "kind": ["bias", "spike"],
            "start_time": [3.0, 7.0],
            "end_time": [4.0, 7.5],
            "detected_at": [3.2, 7.1],
            "confidence": 0.9,
            "recording": "a",
        }
    )
    counts = recording_counts({"a": frame, "b": frame.assign(**{fault_column("N1"): "normal"})}, [intervals])
    assert counts.loc["a", ["events", "detected", "isolated", "alarms"]].tolist() == [1, 1, 1, 1]
    assert counts.loc["b", ["events", "alarms"]].tolist() == [0, 0]
    assert counts.loc["b", "hours"] == pytest.approx(6 * 10.0 / 3600)


def test_the_gate_names_a_sensors_holdout_score_as_the_classify_stage_names_its_test_score():
    for sensor in SENSORS:
        written = json.loads((ROOT / f"reports/metrics/cnn_{sensor}.json").read_text())
        assert sensor_metric(sensor, "test") in written
        assert sensor_metric(sensor, "holdout") not in written  # the stage never scores the holdout


# Scoring windows against labels


def test_only_windows_inside_one_label_run_are_scored():
    labels = np.array(["normal"] * 100 + ["bias"] * 60 + ["normal"] * 40, dtype=object)
    truth = window_truth(labels, window=40, stride=20)
    assert truth.to_dict("list") == {
        "start": [0, 20, 40, 60, 100, 120, 160],
        "label": ["normal"] * 4 + ["bias"] * 2 + ["normal"],
    }


def test_a_diagnosis_is_scored_on_the_labelled_windows_of_each_sensor():
    frame = pd.DataFrame({fault_column(s): "normal" for s in SENSORS}, index=range(200))
    frame.loc[100:159, fault_column("N1")] = "bias"
    starts = [0, 20, 40, 60, 80, 100, 120, 140, 160]
    windows = pd.DataFrame([{"sensor": s, "start": w, "class": "normal"} for s in SENSORS for w in starts])
    windows.loc[(windows["sensor"] == "N1") & (windows["start"] == 100), "class"] = "bias"
    cms = recording_confusions(windows, frame, window=40, stride=20)
    assert cms["N1"].sum() == 7 and np.trace(cms["N1"]) == 6  # the window at 120 is called normal
    assert cms["P6"].sum() == 9 and np.trace(cms["P6"]) == 9  # healthy throughout: every window counts


# One retrain at a time


def test_a_second_retrain_is_refused_at_once_naming_the_first(tmp_path):
    lock = tmp_path / ".aerofdi/retrain.lock"
    with retrain_lock(lock) as stale:
        assert stale is None
        assert lock_holder(lock)["pid"] == os.getpid()
        with pytest.raises(RetrainLocked, match=f"PID {os.getpid()} on "), retrain_lock(lock):
            pass
    assert lock_holder(lock) is None and lock.read_text() == ""


def test_a_lock_left_by_a_killed_retrain_is_taken_over(tmp_path):
    lock = tmp_path / "retrain.lock"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    left = {"pid": int(dead.stdout), "host": "rig-pc", "started": "2026-01-05T03:00:00+00:00"}
    lock.write_text(json.dumps(left))
    with retrain_lock(lock) as stale:
        assert stale == left
        assert json.loads(lock.read_text())["pid"] == os.getpid()


def test_a_live_retrain_in_another_process_blocks_this_one(tmp_path):
    lock = tmp_path / "retrain.lock"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path; from aerofdi.retrain.lock import retrain_lock\n"
            f"with retrain_lock(Path({str(lock)!r})):\n    print('held', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RetrainLocked, match=f"PID {holder.pid} "), retrain_lock(lock):
            pass
    finally:
        holder.kill()
        holder.wait()
    with retrain_lock(lock) as stale:  # killed: its lock went with it
        assert stale["pid"] == holder.pid


# Intake


@pytest.fixture()
def dataset(tmp_path, monkeypatch) -> Path:
    """A repository folder with a rig source of two recordings (one in holdout/), as the working directory."""
    monkeypatch.chdir(tmp_path)
    source = tmp_path / "data/raw/rig"
    write_recording(rig_frame(seed=1), source / "rig-0001.csv")
    write_recording(rig_frame(seed=2), source / "holdout/rig-0002.csv")
    return Path("data/raw/rig")


def test_the_virtual_rig_and_a_folder_outside_data_raw_are_refused_with_what_to_do(dataset, tmp_path):
    with pytest.raises(RetrainError, match="set ingest.source in params.yaml to a folder under data/raw"):
        intake.rig_source("virtual")
    (tmp_path / "elsewhere").mkdir()
    with pytest.raises(RetrainError, match="not a folder under data/raw"):
        intake.rig_source("elsewhere")
    assert intake.rig_source(str(dataset)) == dataset


def test_every_bad_file_and_a_recording_id_clash_are_reported(tmp_path, params):
    incoming = tmp_path / "incoming"
    write_recording(rig_frame(seed=3), incoming / "a.csv")
    write_recording(rig_frame(seed=4), incoming / "a.parquet")  # both would be recording `a`
    bad = rig_frame(seed=5)
    bad.loc[7, "P6"] = np.nan
    write_recording(bad, incoming / "b.csv")
    files = find_recordings(incoming)
    problems = intake.check_incoming(files, incoming, params.contract)
    assert problems[str(incoming / "b.csv")][0].row == 7
    assert "same recording id 'a'" in problems[str(incoming / "a.parquet")][0].reason
    assert problems[str(incoming / "a.csv")] == []


def test_new_files_go_into_a_dated_batch_and_known_content_is_skipped(dataset, tmp_path):
    incoming = tmp_path / "incoming"
    incoming.mkdir()
    shutil.copy(dataset / "rig-0001.csv", incoming / "same.csv")  # the same content under another name
    write_recording(rig_frame(seed=6), incoming / "day2/new.csv")
    write_recording(rig_frame(seed=6), incoming / "twice.csv")  # and a file the batch brings twice
    plan = intake.plan_intake(find_recordings(incoming), dataset)
    assert [p.name for p, _ in plan.new] == ["new.csv"]
    assert incoming / "same.csv" in plan.known and incoming / "twice.csv" in plan.known
    name = intake.next_batch_name(dataset, date(2026, 12, 14))
    taken = intake.take_in(plan, incoming, dataset, name, progress=lambda line: None)
    assert name == "2026-12-14-1" and f"{intake.BATCHES}/2026-12-14-1/day2/new.csv" in taken
    assert (dataset / intake.BATCHES / name / "day2/new.csv").read_bytes() == (
        incoming / "day2/new.csv"
    ).read_bytes()
    manifest = json.loads((dataset / intake.MANIFEST).read_text())["files"]
    assert set(manifest) == {"rig-0001.csv", "holdout/rig-0002.csv", *taken}
    assert intake.next_batch_name(dataset, date(2026, 12, 14)) == "2026-12-14-2"
    assert (
        intake.plan_intake(find_recordings(incoming), dataset).new == []
    )  # the same batch again brings nothing


def test_an_intake_that_fails_midway_leaves_no_batch_and_a_killed_ones_leftover_is_removed(
    dataset, tmp_path, monkeypatch
):
    incoming = tmp_path / "incoming"
    for seed in (7, 8):
        write_recording(rig_frame(seed=seed), incoming / f"r{seed}.csv")
    plan = intake.plan_intake(find_recordings(incoming), dataset)
    manifest = dataset / intake.MANIFEST
    copies, copy = [], shutil.copyfile

    def failing_copy(src, dst):
        if copies:
            raise OSError("disk full")
        copies.append(copy(src, dst))

    monkeypatch.setattr("aerofdi.retrain.intake.shutil.copyfile", failing_copy)
    with pytest.raises(OSError, match="disk full"):
        intake.take_in(plan, incoming, dataset, "2026-12-14-1", progress=lambda line: None)
    assert list((dataset / intake.BATCHES).iterdir()) == [] and not manifest.exists()
    monkeypatch.setattr("aerofdi.retrain.intake.shutil.copyfile", copy)
    killed = dataset / intake.BATCHES / ".2026-12-14-1.x1y2"  # what a kill -9 during copying leaves
    killed.mkdir()
    (killed / "r7.csv").write_text("time,LM\n0.0,")
    assert intake.batch_names(dataset) == [] and len(find_recordings(dataset)) == 2
    intake.remove_leftovers(dataset, progress=lambda line: None)
    assert not killed.exists()
    intake.take_in(plan, incoming, dataset, "2026-12-14-1", progress=lambda line: None)
    assert intake.batch_names(dataset) == ["2026-12-14-1"]
    assert len(find_recordings(dataset / intake.BATCHES)) == 2


# TDMS, the NI data-acquisition format


def test_a_tdms_recording_reads_back_as_written_and_validates(tmp_path, params):
    frame = rig_frame(seed=9).assign(**{fault_column("N1"): "normal"})
    write_recording(frame, tmp_path / "rig.tdms")
    back = read_recording(tmp_path / "rig.tdms")
    pd.testing.assert_frame_equal(back, frame, check_dtype=False)
    assert intake.check_incoming([tmp_path / "rig.tdms"], tmp_path, params.contract) == {
        str(tmp_path / "rig.tdms"): []
    }


def test_tdms_time_comes_from_the_waveform_timing_and_two_groups_are_refused(tmp_path):
    frame = rig_frame(rows=50, seed=10)
    timing = {"wf_start_offset": 2.0, "wf_increment": 0.025}
    with TdmsWriter(tmp_path / "daq.tdms") as writer:
        writer.write_segment(
            [
                ChannelObject("Engine", c, frame[c].to_numpy(), properties=timing)
                for c in frame.columns
                if c != "time"
            ]
        )
    read = read_recording(tmp_path / "daq.tdms")
    np.testing.assert_allclose(read["time"], 2.0 + 0.025 * np.arange(50))
    with TdmsWriter(tmp_path / "two.tdms") as writer:
        writer.write_segment([ChannelObject(g, "N1", np.ones(3)) for g in ("run1", "run2")])
    with pytest.raises(ContractError, match="TDMS groups with channels: run1, run2"):
        read_recording(tmp_path / "two.tdms")


# End to end, in one scratch clone of the tiny profile whose rig folder starts with the frozen holdout set


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    """A clone whose first retrain took in the tiny scenario's training recordings: (clone, incoming, output)."""
    from aerofdi.bench import scratch_clone

    clone = scratch_clone(ROOT, tmp_path_factory.mktemp("clone"))
    first = tmp_path_factory.mktemp("incoming")
    with pytest.MonkeyPatch.context() as env:
        env.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{clone / 'mlflow.db'}")
        sh(clone, "aerofdi", "profile", "profiles/tiny.yaml")
        sh(clone, "git", "config", "user.email", "retrain@example.com")
        sh(clone, "git", "config", "user.name", "retrain test")
        sh(clone, sys.executable, "-m", "aerofdi.stages.simulate")  # balanced over sensors and fault types
        virtual = clone / "data/raw/virtual"
        (clone / "data/raw/rig").mkdir()
        shutil.move(virtual / "holdout", clone / "data/raw/rig/holdout")
        for path in virtual.glob("*.parquet"):
            shutil.move(path, first / path.name)
        shutil.rmtree(virtual)
        set_params(clone, ingest__source="data/raw/rig")
        yield clone, first, sh(clone, "aerofdi", "retrain", "--incoming", str(first))


def registry(clone: Path) -> dict:
    """Versions with their tags, aliases and the number of MLflow runs: what a no-op must leave alone."""
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{clone / 'mlflow.db'}")
    versions = client.search_model_versions("name = 'aerofdi-diagnoser'")
    model = client.get_registered_model("aerofdi-diagnoser")
    runs = client.search_runs([client.get_experiment_by_name("aerofdi").experiment_id])
    return {
        "versions": {str(v.version): v.tags for v in versions},
        "aliases": {alias: str(v) for alias, v in model.aliases.items()},
        "runs": len(runs),
        "retrain_runs": [r for r in runs if r.data.tags.get("aerofdi.kind") == "retrain"],
    }


def state(clone: Path) -> dict:
    """Everything a refused or empty retrain must leave as it was."""
    reg = registry(clone)
    return {
        "raw": tree_md5(clone / "data/raw"),
        "models": tree_md5(clone / "models"),
        "lock": (clone / "dvc.lock").read_text(),
        "report": (clone / "reports/retrain.json").read_text(),
        "versions": reg["versions"],
        "aliases": reg["aliases"],
        "runs": reg["runs"],
    }


def simulate(clone: Path, out: Path, recordings: int, seed: int) -> Path:
    sh(
        clone,
        "aerofdi",
        "simulate",
        "--out",
        str(out),
        "--recordings",
        str(recordings),
        "--duration",
        "60",
        "--faults",
        "1",
        "--seed",
        str(seed),
    )
    return out


def report(clone: Path) -> dict:
    return json.loads((clone / "reports/retrain.json").read_text())


@pytest.mark.slow
def test_the_first_retrain_takes_in_the_batch_and_promotes_the_first_model(repo):
    clone, first, out = repo
    batch = f"{date.today().isoformat()}-1"
    taken, holdout = len(find_recordings(first)), len(find_recordings(clone / "data/raw/rig/holdout"))
    assert taken > 40 and holdout > 10  # the tiny scenario's, every sensor and fault type in each split
    assert f"{taken} in {first}: {taken} taken in as batch {batch}" in out.stdout
    assert len(find_recordings(clone / "data/raw/rig/batches" / batch)) == taken
    tracked = yaml.safe_load((clone / "data/raw/rig.dvc").read_text())["outs"][0]
    assert tracked["nfiles"] == taken + holdout + 1  # the batch, the holdout set and intake.json
    assert "register" in out.stdout.split("stages:", 1)[1].splitlines()[0]
    reg = registry(clone)
    assert reg["aliases"] == {"champion": "1", "challenger": "1"}
    assert reg["versions"]["1"]["aerofdi.gate.decision"] == "promoted"
    assert "first model" in reg["versions"]["1"]["aerofdi.gate.reason"]
    decision = report(clone)
    assert decision["decision"] == "promoted" and decision["champion"] is None and decision["batch"] == batch
    assert set(decision["scores"]) == {"holdout", "batch"} and decision["recordings"] == {
        "holdout": holdout,
        "batch": taken,
    }
    (run,) = reg["retrain_runs"]
    assert run.data.tags["aerofdi.gate.decision"] == "promoted"
    assert 0 < run.data.metrics["challenger/diagnoser/holdout/balanced_accuracy"] <= 1
    assert 0 <= run.data.metrics["challenger/cnn_N1/holdout/balanced_accuracy"] <= 1  # the stage's name
    holdout_scores = decision["scores"]["holdout"]["challenger"]
    assert (
        holdout_scores[operator_metric("events", "holdout")] > 0
    )  # every labelled event, scored as an operator
    assert (
        0 <= run.data.metrics[f"challenger/{ISOLATED}"] <= 1 and run.data.metrics[f"challenger/{ALARMS}"] >= 0
    )
    assert "change_ci95" not in decision  # no champion to compare with


@pytest.mark.slow
def test_the_same_batch_again_is_a_no_op(repo):
    clone, first, _ = repo
    before = state(clone)
    out = sh(clone, "aerofdi", "retrain", "--incoming", str(first)).stdout
    assert "intake: nothing new" in out and "pipeline: up to date, no stage ran" in out
    assert "version 1 was promoted by an earlier retrain: nothing to decide" in out
    assert state(clone) == before


@pytest.mark.slow
def test_a_dry_run_says_what_would_happen_and_changes_nothing(repo, tmp_path):
    clone, _, _ = repo
    incoming = simulate(clone, tmp_path / "new", 2, seed=31)
    before = state(clone)
    out = sh(clone, "aerofdi", "retrain", "--incoming", str(incoming), "--dry-run").stdout
    assert f"would take in 2 of 2 files as data/raw/rig/batches/{date.today().isoformat()}-2" in out
    assert "would run dvc repro: ingest, physics" in out and "would gate the new version" in out
    assert state(clone) == before


@pytest.mark.slow
def test_a_batch_with_a_bad_file_is_refused_whole_and_changes_nothing(repo, tmp_path):
    clone, _, _ = repo
    incoming = simulate(clone, tmp_path / "bad", 3, seed=32)
    nan = incoming / "rig-032-0001.csv"
    frame = pd.read_csv(nan)
    frame.loc[57, "P6"] = np.nan
    frame.to_csv(nan, index=False)
    renamed = incoming / "rig-032-0002.csv"
    renamed.write_text(renamed.read_text().replace("T25", "T2X", 1))
    before = state(clone)
    result = sh(clone, "aerofdi", "retrain", "--incoming", str(incoming), check=False)
    assert result.returncode == 1
    assert (
        f"{nan}: column P6, row 57: NaN or inf" in result.stderr and f"{renamed}: column T25" in result.stderr
    )
    assert (
        "2 of 3 files failed the rig-data contract" in result.stderr
        and "Nothing was taken in" in result.stderr
    )
    assert state(clone) == before


@pytest.mark.slow
def test_a_retrain_while_another_runs_is_refused_at_once(repo, tmp_path):
    clone, first, _ = repo
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import time; from aerofdi import paths; from aerofdi.retrain.lock import retrain_lock\n"
            "with retrain_lock(paths.RETRAIN_LOCK):\n    print('held', flush=True); time.sleep(120)",
        ],
        cwd=clone,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        before = state(clone)
        result = sh(clone, "aerofdi", "retrain", "--incoming", str(first), check=False)
        assert result.returncode == 75
        assert f"another retrain is running: PID {holder.pid} on" in result.stderr
        assert state(clone) == before
    finally:
        holder.kill()
        holder.wait()


def gone_within(seconds: float, group: int) -> None:
    """Wait until no process of the group is left (killed ones may take a moment to be reaped)."""
    import time

    for _ in range(int(seconds * 10)):
        try:
            os.killpg(group, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    raise AssertionError(f"process group {group} still alive after {seconds} s")


@pytest.mark.slow
def test_a_retrain_killed_midway_is_followed_by_one_that_completes_commits_and_pushes(repo, tmp_path):
    import signal

    clone, first, _ = repo
    incoming = simulate(clone, tmp_path / "week2", 4, seed=33)
    set_params(
        clone, retrain__isolation_tolerance=1.0, retrain__false_alarm_tolerance=1000.0
    )  # the tiny models' noise may not block
    sh(clone, sys.executable, "-m", "dvc", "remote", "add", "-d", "local", str(tmp_path / "remote"))
    killed = subprocess.Popen(
        ["aerofdi", "retrain", "--incoming", str(incoming), "--commit"],
        cwd=clone,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    for line in killed.stdout:
        if "Running stage 'physics'" in line:  # taken in, the pipeline half way
            os.killpg(killed.pid, signal.SIGKILL)
            break
    assert killed.wait() == -signal.SIGKILL
    gone_within(30, killed.pid)  # all of it, dvc and the stage too, as after a power cut
    batches = clone / "data/raw/rig/batches"
    batch = f"{date.today().isoformat()}-2"
    assert len(find_recordings(batches / batch)) == 4
    assert json.loads((clone / ".aerofdi/retrain.lock").read_text())["pid"] == killed.pid
    half = batches / f".{date.today().isoformat()}-3.k1ll"  # and, say, a later intake killed while copying
    half.mkdir()
    (half / "rig-0000.csv").write_text("time,LM\n0.0,1")

    out = sh(clone, "aerofdi", "retrain", "--incoming", str(incoming), "--commit").stdout
    assert f"taking over from a retrain that is gone (PID {killed.pid}" in out and not half.exists()
    assert "intake: nothing new" in out and "Running stage 'train_predictor'" in out
    reg = registry(clone)
    assert reg["aliases"] == {"champion": "2", "challenger": "2"}
    assert reg["versions"]["2"]["aerofdi.gate.decision"] == "promoted"
    assert reg["versions"]["2"]["aerofdi.gate.champion"] == "1"
    assert report(clone)["batch"] == batch and report(clone)["recordings"]["batch"] == 4
    tracked = yaml.safe_load((clone / "data/raw/rig.dvc").read_text())["outs"][0]
    holdout = len(find_recordings(clone / "data/raw/rig/holdout"))
    assert tracked["nfiles"] == len(find_recordings(first)) + 4 + holdout + 1  # no leftover tracked
    message = sh(clone, "git", "log", "-1", "--format=%B").stdout
    assert message.startswith(f"retrain, batch {batch}: aerofdi-diagnoser v2 promoted to champion")
    committed = sh(clone, "git", "show", "--name-only", "--format=", "HEAD").stdout.split()
    assert {"dvc.lock", "data/raw/rig.dvc", "reports/retrain.json", "models/registered.json"} <= set(
        committed
    )
    assert "pushed" in out and any((tmp_path / "remote").rglob("*"))


@pytest.mark.slow
def test_a_worse_challenger_is_not_promoted(repo, tmp_path):
    clone, _, _ = repo
    defaults = RetrainParams()
    set_params(
        clone,
        classifier__max_steps=1,
        retrain__isolation_tolerance=defaults.isolation_tolerance,
        retrain__false_alarm_tolerance=defaults.false_alarm_tolerance,
    )
    empty = tmp_path / "empty"
    empty.mkdir()
    out = sh(clone, "aerofdi", "retrain", "--incoming", str(empty)).stdout
    assert "Running stage 'classify@N1'" in out and "Running stage 'train_predictor'" not in out
    reg = registry(clone)
    assert reg["aliases"] == {"champion": "2", "challenger": "3"}
    assert reg["versions"]["3"]["aerofdi.gate.decision"] == "rejected"
    decision = report(clone)
    assert decision["decision"] == "rejected" and decision["champion"] == "2"
    holdout = decision["scores"]["holdout"]
    drop = holdout["champion"][ISOLATED] - holdout["challenger"][ISOLATED]
    rise = holdout["challenger"][ALARMS] - holdout["champion"][ALARMS]
    assert drop > defaults.isolation_tolerance or rise > defaults.false_alarm_tolerance
    assert "worse by more than" in decision["reason"]
    assert set(decision["change_ci95"]) == {ISOLATION, FALSE_ALARMS}
    assert "decision: aerofdi-diagnoser version 3 rejected" in out
