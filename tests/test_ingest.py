"""Ingestion and normalisation: a rig without ambient inputs runs on the standard day, and scales finitely."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aerofdi.channels import AMBIENT, INPUTS, SENSORS, STANDARD_DAY, healthy_mask
from aerofdi.config import SplitParams
from aerofdi.data.contract import validate_recording
from aerofdi.data.ingest import IngestError, read_source, split_summary
from aerofdi.data.normalise import CHANNELS, Scaler, fit_scaler
from aerofdi.data.recordings import write_recording
from test_contract import on_a_day, rig_frame

ALL_TRAIN = SplitParams(val=0.0, test=0.0, holdout=0.0, salt="test")


@pytest.fixture(scope="module")
def contract(params):
    return params.contract


def test_ingest_takes_a_file_without_ambient_at_the_standard_day_and_says_so(contract, tmp_path):
    write_recording(on_a_day(rig_frame(seed=1)), tmp_path / "warm.tdms")
    write_recording(rig_frame(seed=2), tmp_path / "plain.csv")
    write_recording(rig_frame(seed=3).assign(T2=270.0), tmp_path / "only_t2.parquet")
    splits, manifest = read_source(tmp_path, contract, ALL_TRAIN)
    train = splits["train"].set_index("recording")
    assert (train.loc["plain", "T2"] == STANDARD_DAY["T2"]).all()
    assert (train.loc["plain", "P2"] == STANDARD_DAY["P2"]).all()
    assert (train.loc["only_t2", "T2"] == 270.0).all() and (
        train.loc["only_t2", "P2"] == STANDARD_DAY["P2"]
    ).all()
    np.testing.assert_allclose(train.loc["warm", "T2"], on_a_day(rig_frame(seed=1))["T2"])
    assert train[list(AMBIENT)].notna().all().all() and train["T2"].dtype == np.float64
    assert {e["recording"]: e["standard_day"] for e in manifest} == {
        "only_t2": ["P2"],
        "plain": ["T2", "P2"],
        "warm": [],
    }
    summary = split_summary(manifest)
    assert summary["train"]["standard_day"] == 2 and summary["train"]["recordings"] == 3
    json.dumps(manifest)  # the stage writes it as JSON
    assert set(AMBIENT) <= set(splits["val"].columns)  # an empty split has the columns too


def test_ingest_refuses_implausible_ambient_naming_the_setting(contract, tmp_path):
    write_recording(on_a_day(rig_frame(), t2=400.0), tmp_path / "hot.csv")
    with pytest.raises(IngestError, match=r"hot.csv: column T2, row 0: .* set by contract.plausible.T2"):
        read_source(tmp_path, contract, ALL_TRAIN)


def test_a_channel_that_never_varies_scales_by_one_not_to_nan(contract):
    frame = validate_recording(rig_frame(rows=1000), "rig.csv", contract)  # no T2, P2: the standard day
    scaler = fit_scaler(frame, healthy_mask(frame))
    assert scaler.std["T2"] == scaler.std["P2"] == 1.0  # not the 6e-14 rounding leaves
    assert scaler.mean["T2"] == pytest.approx(STANDARD_DAY["T2"])
    normalised = scaler.transform(frame)
    assert np.isfinite(normalised[list(CHANNELS)].to_numpy()).all()
    np.testing.assert_allclose(normalised[list(AMBIENT)], 0.0, atol=1e-12)
    assert all(0 < scaler.std[c] != 1.0 for c in (*INPUTS, *SENSORS))  # the varying channels keep theirs
    assert np.isclose(scaler.to_physical(normalised)["T2"], STANDARD_DAY["T2"]).all()


def test_a_scaler_saved_before_the_ambient_inputs_is_refused(tmp_path):
    old = {"mean": dict.fromkeys((*INPUTS, *SENSORS), 0.0), "std": dict.fromkeys((*INPUTS, *SENSORS), 1.0)}
    (tmp_path / "scaler.json").write_text(json.dumps(old))
    with pytest.raises(ValueError, match=r"scaler lacks channels \['P2', 'T2'\]"):
        Scaler.from_json(tmp_path / "scaler.json")
