"""The rig-data contract: every breach is found and named by file, column and first bad row."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
import scipy.io
from asammdf import MDF, Signal
from nptdms import ChannelObject, TdmsWriter

from aerofdi.atomic import atomic_write, atomic_write_text
from aerofdi.channels import AMBIENT, SENSORS, STANDARD_DAY, fault_column
from aerofdi.config import ContractParams, load_params
from aerofdi.data.contract import (
    ContractError,
    absent_ambient,
    check_recording,
    format_report,
    recording_channels,
    validate_recording,
)
from aerofdi.data.recordings import (
    WRITE_FORMATS,
    find_recordings,
    load_recording,
    read_recording,
    recording_id,
    validate_files,
    write_recording,
)
from aerofdi.schema import Interval

FILE = "data/raw/rig-0001.csv"
NOMINAL = {
    "LM": 10.0, "D8": 440.0, "A1": -10.0, "A2": -15.0,
    "N1": 8000.0, "N2": 12500.0, "P31": 1400.0, "P6": 210.0, "T25": 370.0, "PH": 200.0,
}  # fmt: skip


@pytest.fixture(scope="module")
def contract() -> ContractParams:
    return load_params("/work/main/params.yaml").contract


def rig_frame(rows: int = 400, rate_hz: float = 40.0, seed: int = 0) -> pd.DataFrame:
    """A plausible recording: small noise around a steady operating point."""
    rng = np.random.default_rng(seed)
    frame = pd.DataFrame({"time": np.arange(rows) / rate_hz, "PLA": 52.5})
    for name, value in NOMINAL.items():
        frame[name] = value * (1 + 0.001 * rng.standard_normal(rows))
    return frame


def only_problem(problems):
    assert len(problems) == 1, problems
    return problems[0], str(problems[0])


def test_valid_frame_has_no_problems_and_gains_normal_labels(contract):
    frame = rig_frame()
    assert check_recording(frame, FILE, contract) == []
    out = validate_recording(frame, FILE, contract)
    assert all(out[name].dtype == np.float64 for name in ["time", *NOMINAL])
    assert all((out[fault_column(s)] == "normal").all() for s in SENSORS)


def test_every_missing_column_is_named(contract):
    problems = check_recording(rig_frame().drop(columns=["N1", "time"]), FILE, contract)
    assert sorted(p.column for p in problems) == ["N1", "time"]
    assert all(str(p).startswith(f"{FILE}: column ") and "missing" in str(p) for p in problems)


def test_non_numeric_value_is_named_with_its_row(contract):
    frame = rig_frame()
    frame["P31"] = frame["P31"].astype(object)
    frame.loc[[7, 9], "P31"] = "n/a"
    problem, message = only_problem(check_recording(frame, FILE, contract))
    assert (problem.column, problem.row) == ("P31", 7)
    assert message.startswith(f"{FILE}: column P31, row 7: ") and "'n/a'" in message
    assert "first of 2 rows" in message


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_is_named_with_its_first_row(contract, bad):
    frame = rig_frame()
    frame.loc[[123, 200, 300], "T25"] = bad
    _problem, message = only_problem(check_recording(frame, FILE, contract))
    assert message == f"{FILE}: column T25, row 123: NaN or inf (first of 3 rows)"


def test_time_going_back_is_named_at_the_row_it_fails(contract):
    frame = rig_frame()
    frame.loc[50, "time"] = frame.loc[49, "time"]
    problems = check_recording(frame, FILE, contract)
    backward = [p for p in problems if "not strictly increasing" in p.reason]
    assert (backward[0].column, backward[0].row) == ("time", 50)
    assert str(backward[0]).startswith(f"{FILE}: column time, row 50: ")


def test_20_hz_file_breaks_the_rate_with_measured_and_expected_step(contract):
    _problem, message = only_problem(check_recording(rig_frame(rate_hz=20.0), FILE, contract))
    assert message == (
        f"{FILE}: column time, row 1: time step 0.05 s, expected 0.025 s (40 Hz ± 2%), "
        "set by contract.sample_rate_hz, contract.rate_tolerance (first of 399 rows)"
    )


def test_jitter_within_tolerance_is_accepted(contract):
    frame = rig_frame()
    frame["time"] += np.random.default_rng(1).uniform(-1e-4, 1e-4, len(frame))  # 0.4 % of a step
    assert check_recording(frame, FILE, contract) == []


def test_implausible_reading_without_fault_label_is_a_problem(contract):
    frame = rig_frame()
    frame.loc[100:139, "N1"] = 12000.0  # above the plausible 11800 rpm
    _problem, message = only_problem(check_recording(frame, FILE, contract))
    assert message == (
        f"{FILE}: column N1, row 100: 12000 rpm outside plausible [3000, 11800] and no fault label, "
        "set by contract.plausible.N1 (first of 40 rows)"
    )


def test_healthy_reading_outside_the_measuring_range_names_that_setting(contract):
    wide = contract.model_copy(update={"plausible": contract.plausible | {"P6": Interval(min=0, max=900)}})
    frame = rig_frame()
    frame.loc[30, "P6"] = 650.0  # plausible by a wrong setting, beyond the 600 kPa the transducer reads
    _problem, message = only_problem(check_recording(frame, FILE, wide))
    assert message == (
        f"{FILE}: column P6, row 30: 650 kPa outside the measuring range [0, 600] and no fault label, "
        "set by contract.sensor_range.P6"
    )
    frame[fault_column("P6")] = "normal"
    frame.loc[30, fault_column("P6")] = "bias"  # a fault may read beyond the range
    assert check_recording(frame, FILE, wide) == []


def test_implausible_reading_with_fault_label_is_accepted(contract):
    frame = rig_frame()
    frame.loc[100:139, "N1"] = 12000.0
    frame[fault_column("N1")] = "normal"
    frame.loc[100:139, fault_column("N1")] = "open_circuit"
    assert check_recording(frame, FILE, contract) == []
    frame.loc[139, fault_column("N1")] = "normal"
    problem, message = only_problem(check_recording(frame, FILE, contract))
    assert (problem.column, problem.row) == ("N1", 139)
    assert "on a row labelled normal, set by contract.plausible.N1" in message


def test_implausible_input_is_a_problem_unless_plausibility_is_off(contract):
    frame = rig_frame()
    frame.loc[5, "LM"] = 25.0
    frame.loc[6, "N2"] = 2000.0
    assert {(p.column, p.row) for p in check_recording(frame, FILE, contract)} == {
        ("LM", 5),
        ("N2", 6),
    }
    assert check_recording(frame, FILE, contract, check_plausibility=False) == []
    assert len(validate_recording(frame, FILE, contract, check_plausibility=False)) == len(frame)


def test_unknown_label_is_named_with_its_row_and_value(contract):
    frame = rig_frame()
    frame[fault_column("PH")] = "normal"
    frame.loc[17, fault_column("PH")] = "erratic"  # a failure the classifiers do not know
    _problem, message = only_problem(check_recording(frame, FILE, contract))
    assert message.startswith(f"{FILE}: column fault_PH, row 17: unknown label 'erratic'")


def test_fewer_than_two_rows_is_a_problem(contract):
    _problem, message = only_problem(check_recording(rig_frame(rows=1), FILE, contract))
    assert message == f"{FILE}: 1 data rows: a recording needs at least 2"


def test_a_part_that_continues_a_recording_is_checked_from_the_row_before_it(contract):
    whole = rig_frame(rows=3)
    part = whole.iloc[2:]  # one row: a recording's part, not a recording
    channels = recording_channels(part, FILE, contract, after=whole["time"].iloc[1])
    assert channels["N1"].tolist() == part["N1"].tolist()
    with pytest.raises(ContractError) as late:  # its first step, from the row before, off the rate
        recording_channels(part, FILE, contract, after=whole["time"].iloc[0])
    (problem,) = late.value.problems
    assert (problem.column, problem.row) == ("time", 0) and "time step 0.05 s" in problem.reason
    with pytest.raises(ContractError, match="not strictly increasing: 0.05 s after 0.06 s"):
        recording_channels(part, FILE, contract, after=0.06)
    with pytest.raises(ContractError, match="1 data rows: a recording needs at least 2"):  # no `after`
        recording_channels(part, FILE, contract)
    with pytest.raises(ContractError, match="0 data rows: a part of a recording needs at least 1"):
        recording_channels(part.iloc[:0], FILE, contract, after=whole["time"].iloc[1])


def test_every_problem_of_every_file_is_in_one_report(contract, tmp_path):
    good, many, corrupt = tmp_path / "good.csv", tmp_path / "many.parquet", tmp_path / "bad.mat"
    write_recording(rig_frame(), good)
    broken = rig_frame().drop(columns="PH")
    broken.loc[3, "N2"] = np.nan
    broken.loc[8, "time"] = 0.0
    write_recording(broken, many)
    corrupt.write_bytes(b"not a MAT file at all" * 10)

    problems = validate_files([good, many, corrupt], contract)
    report = format_report(problems)
    assert problems[str(good)] == []
    assert f"{many}: column PH: missing required column" in report
    assert f"{many}: column N2, row 3: NaN or inf" in report
    assert f"{many}: column time, row 8: not strictly increasing" in report
    assert f"{corrupt}: cannot read as MAT" in report
    assert report.endswith("2 of 3 files failed the rig-data contract")
    with pytest.raises(ContractError) as raised:
        load_recording(many, contract)
    assert str(raised.value) == "\n".join(str(p) for p in problems[str(many)])


@pytest.mark.parametrize("file_format", list(WRITE_FORMATS))
def test_each_format_round_trips(contract, tmp_path, file_format):
    frame = rig_frame()
    frame["true_N1"] = frame["N1"]
    frame[fault_column("N1")] = "normal"
    frame.loc[100:150, fault_column("N1")] = "short_circuit"
    frame[fault_column("P6")] = "normal"
    path = tmp_path / "rig" / f"rig-0001{WRITE_FORMATS[file_format]}"
    write_recording(frame, path, file_format)
    back = validate_recording(read_recording(path), str(path), contract)
    pd.testing.assert_frame_equal(back, validate_recording(frame, FILE, contract), check_exact=True)


def test_mat73_is_hdf5_behind_matlabs_header(tmp_path):
    path = tmp_path / "rig.mat"
    write_recording(rig_frame(rows=5), path, "mat73")
    header = path.read_bytes()[:128]
    assert header.startswith(b"MATLAB 7.3 MAT-file") and header[124:] == b"\x00\x02IM"
    with h5py.File(path, "r") as content:
        assert content.userblock_size == 512
        assert content["N1"].shape == (1, 5)  # MATLAB's 5x1 column, dimensions reversed
        assert content["N1"].attrs["MATLAB_class"] == b"double"
    with pytest.raises(ValueError, match="cannot write 'mat73' to a '.csv' file"):
        write_recording(rig_frame(rows=5), tmp_path / "rig.csv", "mat73")


def test_mat_struct_fields_are_the_columns(contract, tmp_path):
    frame = rig_frame()
    fields = {name: frame[name].to_numpy() for name in frame.columns}
    fields[fault_column("T25")] = np.array(["normal"] * 200 + ["drift"] * 200, dtype=object)
    path = tmp_path / "rig.mat"
    scipy.io.savemat(path, {"rec": fields}, oned_as="column")
    out = load_recording(path, contract)
    assert list(out[fault_column("T25")].unique()) == ["normal", "drift"]
    np.testing.assert_array_equal(out["N1"], frame["N1"])


def matlab_v73(path: Path, fields: dict[str, object], strings: dict[str, list[str]]) -> None:
    """A v7.3 file laid out as MATLAB saves `save -v7.3 rig.mat rec` of a struct of columns and cellstrs."""
    with h5py.File(path, "w", userblock_size=512) as content:
        rec = content.create_group("rec")
        rec.attrs["MATLAB_class"] = np.bytes_("struct")
        for name, values in fields.items():
            data = np.asarray(values)
            rec.create_dataset(name, data=data.reshape(1, -1))  # n×1 in MATLAB, 1×n in HDF5
            rec[name].attrs["MATLAB_class"] = np.bytes_("double")
        refs = content.create_group("#refs#")
        for name, texts in strings.items():
            cells = []
            for i, text in enumerate(texts):
                char = refs.create_dataset(
                    f"{name}{i}", data=np.array([ord(c) for c in text], np.uint16)[:, None]
                )
                char.attrs["MATLAB_class"] = np.bytes_("char")
                cells.append(char.ref)
            rec.create_dataset(name, data=np.array(cells, dtype=h5py.ref_dtype)[None, :])
            rec[name].attrs["MATLAB_class"] = np.bytes_("cell")
    with open(path, "r+b") as out:
        out.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(124) + b"\x00\x02IM")


def test_a_mat73_struct_with_a_cellstr_reads_as_matlab_saved_it(contract, tmp_path):
    frame = rig_frame()
    path = tmp_path / "rig.mat"
    labels = ["normal"] * 300 + ["spike"] * 100
    matlab_v73(path, {name: frame[name] for name in frame.columns}, {fault_column("P31"): labels})
    out = load_recording(path, contract)
    assert list(out[fault_column("P31")]) == labels
    np.testing.assert_array_equal(out["N1"], frame["N1"])


def test_a_mat73_variable_of_another_class_is_named(tmp_path):
    path = tmp_path / "rig.mat"
    matlab_v73(path, {"N1": np.ones(3)}, {})
    with h5py.File(path, "r+") as content:
        content["rec"].create_dataset("note", data=np.zeros((1, 3), np.uint32))
        content["rec/note"].attrs["MATLAB_class"] = np.bytes_("string")
    with pytest.raises(ContractError) as raised:
        read_recording(path)
    assert str(raised.value) == (
        f"{path}: column note: MATLAB class string: expected a numeric, char or cellstr vector"
    )


def test_a_v73_header_without_hdf5_is_a_truncated_file(tmp_path):
    path = tmp_path / "rig.mat"
    path.write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(124) + b"\x00\x02IM" + bytes(384))
    with pytest.raises(ContractError) as raised:
        read_recording(path)
    assert str(raised.value) == f"{path}: MAT v7.3 header, but no HDF5 data after it"


def test_mdf4_time_is_the_master_and_two_groups_are_refused(tmp_path):
    frame = rig_frame(rows=50)
    timestamps = 3.0 + np.arange(50) / 40.0
    mdf = MDF(version="4.10")
    mdf.append([Signal(frame[c].to_numpy(), timestamps, name=c) for c in frame.columns if c != "time"])
    mdf.save(tmp_path / "daq.mf4")
    np.testing.assert_array_equal(read_recording(tmp_path / "daq.mf4")["time"], timestamps)
    mdf.append([Signal(np.ones(4), np.arange(4.0), name="CAN_speed")])
    mdf.save(tmp_path / "two.mf4")
    with pytest.raises(ContractError, match="2 MDF4 channel groups hold channels: a recording is one"):
        read_recording(tmp_path / "two.mf4")


def test_a_unit_that_is_not_the_contracts_is_named_with_its_channel(contract, tmp_path):
    frame = rig_frame()
    units = {"T25": "°C", "PH": "psi", "N1": "1/min", "N2": "RPM", "A1": "°", "LM": "mm"}
    with TdmsWriter(tmp_path / "rig.tdms") as writer:
        writer.write_segment(
            [
                ChannelObject(
                    "Engine", name, frame[name].to_numpy(), properties={"unit_string": units.get(name, "")}
                )
                for name in frame.columns
            ]
        )
    mdf = MDF(version="4.10")
    mdf.append(
        [
            Signal(frame[c].to_numpy(), frame["time"].to_numpy(), name=c, unit=units.get(c, ""))
            for c in frame.columns
            if c != "time"
        ]
    )
    mdf.save(tmp_path / "rig.mf4")
    problems = validate_files([tmp_path / "rig.tdms", tmp_path / "rig.mf4"], contract)
    for path, found in problems.items():  # 1/min is rpm, RPM too, ° is deg: not problems
        assert [str(p) for p in found] == [
            f"{path}: column T25: unit °C, expected K",
            f"{path}: column PH: unit psi, expected kPa",
        ]
    written = tmp_path / "ours.mf4"
    write_recording(frame, written)
    assert read_recording(written).attrs["units"]["T25"] == "K"


def test_corrupt_parquet_names_the_file(contract, tmp_path):
    path = tmp_path / "rig.parquet"
    path.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(ContractError) as raised:
        load_recording(path, contract)
    (problem,) = raised.value.problems
    assert problem.file == str(path) and problem.reason.startswith("cannot read as PARQUET: ")
    assert "Traceback" not in str(raised.value)


def test_unknown_suffix_is_a_contract_error(tmp_path):
    path = tmp_path / "rig.xlsx"
    path.write_bytes(b"")
    with pytest.raises(ContractError, match="unknown file type '.xlsx'"):
        read_recording(path)


def test_atomic_write_keeps_previous_file_when_writer_raises(tmp_path):
    path = tmp_path / "out" / "report.txt"
    atomic_write_text(path, "previous")
    with pytest.raises(RuntimeError), atomic_write(path) as temp:
        temp.write_text("half")
        raise RuntimeError("writer crashed")
    assert path.read_text() == "previous"
    assert [p.name for p in path.parent.iterdir()] == ["report.txt"]


def test_find_recordings_skips_hidden_and_dvc_files(tmp_path):
    for name in [
        "b.csv", "a/x.parquet", "holdout/rig-0003.mat", "notes.txt",
        "b.csv.dvc", ".hidden.csv", ".dvc/cache/c.csv", "a/.tmp/y.csv",
    ]:  # fmt: skip
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).touch()
    found = find_recordings(tmp_path)
    assert [recording_id(p, tmp_path) for p in found] == ["a/x", "b", "holdout/rig-0003"]
    assert all(isinstance(p, Path) for p in found)


def test_atomic_dir_replaces_whole_and_clears_what_a_killed_run_left(tmp_path):
    from aerofdi.atomic import atomic_dir

    target = tmp_path / "interim"
    (tmp_path / ".interim.dead1234").mkdir()  # a run killed with SIGKILL leaves its temp folder
    with atomic_dir(target) as out:
        (out / "train.parquet").write_text("new")
    assert (target / "train.parquet").read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["interim"]
    with pytest.raises(RuntimeError), atomic_dir(target) as out:
        (out / "train.parquet").write_text("half")
        raise RuntimeError("stage failed")
    assert (target / "train.parquet").read_text() == "new"


# --- the optional ambient inputs T2 and P2 ---------------------------------------------------------------


def on_a_day(frame: pd.DataFrame, t2: float = 300.0, p2: float = 95.0) -> pd.DataFrame:
    """`frame` with the fan-inlet conditions of a warm, low-pressure day."""
    return frame.assign(T2=t2 + 0.01 * np.arange(len(frame)) / len(frame), P2=p2)


def test_aerofdi_validate_accepts_files_with_the_ambient_inputs_and_files_without(tmp_path):
    from typer.testing import CliRunner

    from aerofdi.cli import app

    write_recording(on_a_day(rig_frame()), tmp_path / "with.tdms")  # K and kPa as the units it states
    write_recording(on_a_day(rig_frame()), tmp_path / "with.mf4")
    write_recording(rig_frame(), tmp_path / "without.csv")
    write_recording(rig_frame().assign(T2=280.0), tmp_path / "only_t2.parquet")
    result = CliRunner().invoke(app, ["validate", str(tmp_path), "--params", "/work/main/params.yaml"])
    assert result.exit_code == 0, result.output
    assert "0 of 4 files failed" in result.output


def test_ambient_outside_plausible_names_column_row_and_setting(contract):
    frame = on_a_day(rig_frame())
    frame.loc[12:13, "T2"] = 350.0  # 77 °C at the fan inlet
    problem, message = only_problem(check_recording(frame, FILE, contract))
    assert message == (
        f"{FILE}: column T2, row 12: 350 K outside plausible [223, 333], set by contract.plausible.T2 "
        "(first of 2 rows)"
    )
    frame = on_a_day(rig_frame())
    frame.loc[7, "P2"] = np.nan
    problem, message = only_problem(check_recording(frame, FILE, contract))
    assert (problem.column, problem.row) == ("P2", 7) and message.endswith("NaN or inf")
    assert check_recording(on_a_day(rig_frame(), p2=60.0), FILE, contract, check_plausibility=False) == []


def test_ambient_without_its_limits_in_the_params_names_the_setting(contract):
    older = contract.model_copy(
        update={"plausible": {k: v for k, v in contract.plausible.items() if k != "P2"}}
    )
    assert check_recording(rig_frame(), FILE, older) == []  # no P2, nothing to check
    _problem, message = only_problem(check_recording(on_a_day(rig_frame()), FILE, older))
    assert message == f"{FILE}: column P2: no limits to check it against: set contract.plausible.P2"


def test_ambient_in_another_unit_is_refused(contract, tmp_path):
    frame = on_a_day(rig_frame())
    with TdmsWriter(tmp_path / "rig.tdms") as writer:
        units = {"T2": "°C", "P2": "bar"}
        writer.write_segment(
            [
                ChannelObject("Engine", c, frame[c].to_numpy(), {"unit_string": units.get(c, "")})
                for c in frame
            ]
        )
    assert [
        str(p) for p in validate_files([tmp_path / "rig.tdms"], contract)[str(tmp_path / "rig.tdms")]
    ] == [
        f"{tmp_path / 'rig.tdms'}: column T2: unit °C, expected K",
        f"{tmp_path / 'rig.tdms'}: column P2: unit bar, expected kPa",
    ]


def test_an_absent_ambient_input_is_the_standard_day_and_a_present_one_is_kept(contract):
    without = validate_recording(rig_frame(), FILE, contract)
    assert (without["T2"] == STANDARD_DAY["T2"]).all() and (without["P2"] == STANDARD_DAY["P2"]).all()
    assert without["T2"].dtype == without["P2"].dtype == np.float64
    only_t2 = validate_recording(
        rig_frame().assign(T2="281.5"), FILE, contract
    )  # text that reads as a number
    assert (only_t2["T2"] == 281.5).all() and (only_t2["P2"] == STANDARD_DAY["P2"]).all()
    assert absent_ambient(rig_frame().assign(T2=281.5)) == ["P2"]
    both = on_a_day(rig_frame())
    pd.testing.assert_frame_equal(
        validate_recording(both, FILE, contract)[list(AMBIENT)], both[list(AMBIENT)]
    )
