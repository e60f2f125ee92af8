"""Another engine's rig files: `describe` proposes limits they pass, and only those settings change."""

from __future__ import annotations

import difflib
import re
import shutil

import pytest
import yaml

from aerofdi.channels import AMBIENT, INPUTS, SENSORS, fault_column
from aerofdi.config import load_params
from aerofdi.data.describe import (
    ChannelSummary,
    Description,
    describe_recordings,
    propose_limits,
    write_limits,
)
from aerofdi.data.recordings import (
    WRITE_FORMATS,
    find_recordings,
    read_recording,
    validate_files,
    write_recording,
)
from aerofdi.rig.faults import FaultEvent
from aerofdi.rig.scenario import RecordingPlan, simulate_scenario
from conftest import ROOT
from engines import another_engine


@pytest.fixture(scope="module")
def engine_files(tmp_path_factory, params):
    """Three of another engine's recordings, one per DAQ format, with circuit and bias faults labelled."""
    folder = tmp_path_factory.mktemp("other_engine")
    faults = [
        [FaultEvent("PH", "short_circuit", 20.0, 5.0), FaultEvent("N1", "bias", 30.0, 5.0, 0.1)],
        [FaultEvent("N2", "open_circuit", 20.0, 5.0)],
        [],
    ]
    plans = [RecordingPlan(f"other-{i}", "", 100 + i, events) for i, events in enumerate(faults)]
    rig = params.rig.model_copy(update={"duration_s": 45.0})
    frames = simulate_scenario(plans, rig, params.faults, params.contract)
    for (plan, frame), file_format in zip(frames, ("mf4", "mat73", "tdms")):
        path = folder / f"{plan.recording_id}{WRITE_FORMATS[file_format]}"
        write_recording(another_engine(frame), path, file_format)
    return find_recordings(folder)


@pytest.fixture
def params_file(tmp_path):
    path = tmp_path / "params.yaml"
    shutil.copyfile(ROOT / "params.yaml", path)
    return path


def test_another_engines_files_fail_the_virtual_rigs_limits_naming_each_setting(engine_files, params):
    problems = validate_files(engine_files, params.contract)
    assert all(problems.values())
    report = "\n".join(str(problem) for found in problems.values() for problem in found)
    for setting in ("contract.plausible.PH", "contract.sensor_range.PH", "contract.plausible.A2"):
        assert f"set by {setting}" in report


def test_describe_proposes_limits_they_pass_and_a_bad_file_still_fails(engine_files, params_file, tmp_path):
    write_limits(params_file, propose_limits(describe_recordings(engine_files)))
    contract = load_params(params_file).contract
    assert validate_files(engine_files, contract) == {str(path): [] for path in engine_files}
    assert contract.sensor_range["PH"].min == pytest.approx(350.0)  # what the short circuit read
    assert contract.plausible["A2"].max > 20

    frame = read_recording(engine_files[-1]).drop(columns=[fault_column(s) for s in SENSORS])
    frame.loc[200, "PH"] = 5000.0  # no label explains it
    bad = tmp_path / "bad.mf4"
    write_recording(frame, bad)
    assert [(p.column, p.row) for p in validate_files([bad], contract)[str(bad)]] == [("PH", 200)] * 2
    assert "5000 kPa outside plausible" in str(validate_files([bad], contract)[str(bad)][0])


def test_writing_the_limits_changes_their_lines_and_nothing_else(engine_files, params_file):
    before = params_file.read_text()
    write_limits(params_file, propose_limits(describe_recordings(engine_files)))
    after = params_file.read_text()
    channels = "|".join(SENSORS + INPUTS + AMBIENT)
    limit_line = re.compile(
        rf"    ({channels}): \{{min: -?[\d.]+, max: -?[\d.]+\}}( +#.*)?\n"
    )  # a comment in it goes
    changed = [
        line
        for line in difflib.ndiff(before.splitlines(True), after.splitlines(True))
        if line.startswith(("- ", "+ "))
    ]
    assert changed and all(limit_line.fullmatch(line[2:]) for line in changed), changed
    old, new = yaml.safe_load(before), yaml.safe_load(after)
    for key in ("sensor_range", "plausible"):
        assert list(new["contract"][key]) == list(old["contract"][key])  # same channels, same order
        del old["contract"][key], new["contract"][key]
    assert new == old


def test_a_flow_style_block_is_replaced_too(params_file):
    text = params_file.read_text()
    start = text.index("  plausible:")
    end = text.index("\n\n", start)
    params_file.write_text(text[:start] + "  plausible: {N1: {min: 1, max: 2}}" + text[end:])
    limits = {"plausible": {name: {"min": -1, "max": 1} for name in SENSORS + INPUTS}}
    write_limits(params_file, limits)
    assert all(interval.max == 1 for interval in load_params(params_file).contract.plausible.values())


def test_limits_that_would_not_load_leave_the_file_as_it_was(params_file):
    before = params_file.read_bytes()
    with pytest.raises(ValueError, match="contract limits missing for"):
        write_limits(params_file, {"plausible": {"N1": {"min": 0, "max": 1}}})
    assert params_file.read_bytes() == before
    assert [p.name for p in params_file.parent.iterdir()] == ["params.yaml"]


def test_plausible_is_the_healthy_range_widened_and_the_range_holds_it():
    channels = {
        "N1": ChannelSummary(healthy_min=1000.0, healthy_max=2000.0, short_circuit=0.0),
        "T25": ChannelSummary(healthy_min=300.0, healthy_max=310.0),
        "A2": ChannelSummary(healthy_min=-3.0, healthy_max=-3.0),  # a constant input
    }
    limits = propose_limits(Description(channels=channels))
    assert limits["plausible"]["N1"] == {"min": 900, "max": 2100}
    assert limits["sensor_range"]["N1"] == {"min": 0, "max": 3100}  # short circuit seen, no open circuit
    assert limits["plausible"]["T25"] == {"min": 299, "max": 311}
    assert limits["sensor_range"]["T25"] == {"min": 289, "max": 321}
    assert limits["plausible"]["A2"] == {"min": -3.3, "max": -2.7}
    assert "A2" not in limits["sensor_range"] and "N2" not in limits["plausible"]


def test_an_unreadable_file_is_listed_and_the_others_described(engine_files, tmp_path):
    broken = tmp_path / "broken.mf4"
    broken.write_bytes(b"not an MDF file")
    description = describe_recordings([*engine_files, broken])
    assert [problem.file for problem in description.unreadable] == [str(broken)]
    assert len(description.rows) == len(engine_files)
    assert description.channels["PH"].labels["short_circuit"] == 5 * 40


def test_ambient_limits_are_proposed_where_the_files_have_them_and_kept_where_they_do_not(
    engine_files, params_file
):
    limits = propose_limits(describe_recordings(engine_files))  # the virtual rig writes T2 and P2
    for name in AMBIENT:
        assert name in limits["plausible"] and name not in limits["sensor_range"]  # an input: no range
    t2 = describe_recordings(engine_files).channels["T2"]
    assert (
        limits["plausible"]["T2"]["min"] < t2.healthy_min <= t2.healthy_max < limits["plausible"]["T2"]["max"]
    )

    before = load_params(params_file).contract.plausible
    without = {key: {k: v for k, v in mapping.items() if k not in AMBIENT} for key, mapping in limits.items()}
    write_limits(params_file, without)  # a rig whose files lack T2, P2
    after = load_params(params_file).contract.plausible
    assert {name: after[name] for name in AMBIENT} == {name: before[name] for name in AMBIENT}
    assert after["N1"] != before["N1"]  # the proposal was written
