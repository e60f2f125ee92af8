"""The typed config: params.yaml and the code's defaults are one source, and a misspelt key is an error."""

from __future__ import annotations

import copy
import re
import typing
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from pydantic import BaseModel, ValidationError

from aerofdi.config import Params, merge

RAW = yaml.safe_load((Path(__file__).resolve().parents[1] / "params.yaml").read_text())


def is_model(annotation) -> bool:
    """Whether a field's type is a typed section (checked key by key), not a value."""
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def sections(annotation, raw, path: tuple = ()) -> Iterator[tuple[tuple, type[BaseModel], dict]]:
    """Every mapping of params.yaml that a typed model reads (alone, in a list or a dict), depth first."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is list:
        for i, item in enumerate(raw):
            yield from sections(args[0], item, (*path, i))
    elif origin is dict:
        for key, item in raw.items():
            yield from sections(args[1], item, (*path, key))
    elif is_model(annotation):
        yield path, annotation, raw
        for name, field in annotation.model_fields.items():
            if name in raw:
                yield from sections(field.annotation, raw[name], (*path, name))


SECTIONS = list(sections(Params, RAW))


def dotted(path: tuple) -> str:
    return ".".join(map(str, path)) or "params.yaml"


def test_every_section_is_walked():
    walked = {dotted(path) for path, _, _ in SECTIONS}
    assert set(RAW) <= walked  # every top-level section
    assert {
        "predictor.loss",
        "predictor.priors.0",
        "contract.plausible.LM",
        "classifier.trainer",
        "studies.kalman",
    } <= walked


def test_params_yaml_and_the_typed_defaults_agree_on_every_setting():
    disagree = []
    for path, model, raw in SECTIONS:
        parsed = model.model_validate(raw)
        for name, field in model.model_fields.items():
            if name not in raw or field.is_required() or is_model(field.annotation):
                continue  # no default to disagree with, or a section compared key by key
            default = field.get_default(call_default_factory=True)
            if getattr(parsed, name) != default:
                disagree.append(f"{dotted((*path, name))}: params.yaml {raw[name]!r}, code {default!r}")
    assert not disagree, "\n".join(disagree)


@pytest.mark.parametrize("path", [p for p, _, _ in SECTIONS], ids=dotted)
def test_a_misspelt_key_in_any_section_is_an_error_that_names_it(path):
    raw = copy.deepcopy(RAW)
    mapping = raw
    for key in path:
        mapping = mapping[key]
    mapping["strid"] = 1
    where = re.escape(dotted((*path, "strid")))  # pydantic names the key by its path
    with pytest.raises(ValidationError, match=rf"{where}\n  Extra inputs are not permitted"):
        Params.model_validate(raw)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"residuals": {"baseline": {"seconds": 25}}}, "exceeds injection.warmup_s"),
        ({"rig": {"warmup_s": 10}}, "exceeds rig.warmup_s"),
    ],
)
def test_a_healthy_baseline_longer_than_the_fault_free_start_is_refused(overrides, message):
    with pytest.raises(ValidationError, match=message):
        Params.model_validate(merge(RAW, overrides))
    faults_from_elsewhere = merge(RAW, {**overrides, "ingest": {"source": "rig-files"}})
    if "rig" in overrides:  # the rig's warm-up binds only the virtual rig's faults
        Params.model_validate(faults_from_elsewhere)


def test_a_studys_trainings_run_on_one_thread_whatever_the_pipelines_default(params):
    """A study runs one process per core (studies/README.md); the pipeline's stages may take every core."""
    from aerofdi.studies.threads import on_study_threads

    wide = params.predictor.model_copy(
        update={"trainer": params.predictor.trainer.model_copy(update={"threads": 2})}
    )
    assert on_study_threads(wide).trainer.threads == 1 and wide.trainer.threads == 2
    assert on_study_threads(wide).model_copy(update={"trainer": wide.trainer}) == wide  # nothing else changes
    assert on_study_threads(params.classifier).trainer.threads == 1
