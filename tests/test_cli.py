"""The `aerofdi` command line: the virtual rig's files pass the contract, a bad file is reported."""

from __future__ import annotations

import pandas as pd
from typer.testing import CliRunner

from aerofdi.cli import app
from conftest import ROOT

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
    for command in ("simulate", "validate", "profile"):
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
