"""The `aerofdi` command line: the virtual rig's files pass the contract, a bad file is reported."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest
from typer.testing import CliRunner

from aerofdi.cli import app
from aerofdi.config import load_params
from aerofdi.data.recordings import read_recording, write_recording
from conftest import ROOT
from test_describe import another_engine

runner = CliRunner()
PARAMS = ["--params", str(ROOT / "params.yaml")]


def test_simulate_writes_files_that_validate(tmp_path):
    result = runner.invoke(
        app,
        [
            "simulate",
            "--out",
            str(tmp_path),
            "--recordings",
            "2",
            "--duration",
            "40",
            "--format",
            "parquet",
            "--seed",
            "4",
            *PARAMS,
        ],
    )
    assert result.exit_code == 0, result.output
    files = sorted(tmp_path.glob("*.parquet"))
    assert len(files) == 2
    frame = pd.read_parquet(files[0])
    assert len(frame) == 40 * 40 and {"time", "LM", "N1", "fault_N1", "true_N1"} <= set(frame)
    assert (frame.filter(like="fault_") != "normal").to_numpy().any()
    checked = runner.invoke(app, ["validate", str(tmp_path), *PARAMS])
    assert checked.exit_code == 0, checked.output
    assert "0 of 2 files failed" in checked.output


@pytest.mark.parametrize(("file_format", "suffix"), [("mf4", ".mf4"), ("mat73", ".mat")])
def test_simulate_writes_mdf4_and_mat73_files_that_validate(tmp_path, file_format, suffix):
    args = ["--recordings", "1", "--duration", "40", "--format", file_format, *PARAMS]
    result = runner.invoke(app, ["simulate", "--out", str(tmp_path), *args])
    assert result.exit_code == 0, result.output
    (path,) = tmp_path.iterdir()
    assert path.suffix == suffix and len(read_recording(path)) == 40 * 40
    checked = runner.invoke(app, ["validate", str(tmp_path), *PARAMS])
    assert checked.exit_code == 0, checked.output


def test_describe_writes_limits_under_which_another_engines_files_validate(tmp_path):
    folder, params_file = tmp_path / "rig", tmp_path / "params.yaml"
    runner.invoke(app, ["simulate", "--out", str(folder), "--recordings", "2", "--duration", "40", *PARAMS])
    for path in folder.iterdir():
        write_recording(another_engine(read_recording(path)), path)
    shutil.copyfile(ROOT / "params.yaml", params_file)
    assert runner.invoke(app, ["validate", str(folder), "--params", str(params_file)]).exit_code == 1

    printed = runner.invoke(app, ["describe", str(folder)])
    assert printed.exit_code == 0, printed.output
    assert "contract:\n  sensor_range:\n    N1: {min: " in printed.output
    assert params_file.read_text() == (ROOT / "params.yaml").read_text()  # printing writes nothing
    result = runner.invoke(app, ["describe", str(folder), "--params", str(params_file)])
    assert result.exit_code == 0, result.output
    assert f"wrote contract.sensor_range and contract.plausible to {params_file}" in result.output
    assert load_params(params_file).contract.plausible["PH"].max > 600
    checked = runner.invoke(app, ["validate", str(folder), "--params", str(params_file)])
    assert checked.exit_code == 0, checked.output


def test_describe_refuses_to_write_without_a_channel_to_base_limits_on(tmp_path):
    folder = tmp_path / "rig"
    runner.invoke(app, ["simulate", "--out", str(folder), "--recordings", "1", "--faults", "0", *PARAMS])
    path = next(folder.iterdir())
    pd.read_csv(path).drop(columns=["A2"]).to_csv(path, index=False)
    params_file = tmp_path / "params.yaml"
    shutil.copyfile(ROOT / "params.yaml", params_file)
    result = runner.invoke(app, ["describe", str(folder), "--params", str(params_file)])
    assert result.exit_code == 1
    assert "no healthy readings of A2: no limits proposed for them" in result.output
    assert params_file.read_text() == (ROOT / "params.yaml").read_text()


def test_validate_reports_every_problem_and_fails(tmp_path):
    runner.invoke(
        app,
        [
            "simulate",
            "--out",
            str(tmp_path),
            "--recordings",
            "1",
            "--duration",
            "20",
            "--faults",
            "0",
            "--format",
            "csv",
            *PARAMS,
        ],
    )
    path = next(tmp_path.glob("*.csv"))
    frame = pd.read_csv(path).drop(columns=["PH"])
    frame.loc[10, "T25"] = 9999.0
    frame.to_csv(path, index=False)
    result = runner.invoke(app, ["validate", str(path), *PARAMS])
    assert result.exit_code == 1
    assert f"{path}: column PH" in result.output
    assert "column T25, row 10" in result.output


def test_every_command_and_option_has_help():
    for command in ("simulate", "validate", "describe", "profile"):
        result = runner.invoke(app, [command, "--help"])
        assert result.exit_code == 0
    import click
    from typer.main import get_command

    group = get_command(app)
    for name, command in group.commands.items():
        assert command.help, name
        for param in command.params:
            if isinstance(param, click.Option) and param.name not in ("help",):
                assert param.help, f"{name} --{param.name}"
