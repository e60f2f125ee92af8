"""Every stage lists as `deps` and `params` exactly what its command reads, so no output is ever stale.

The stages come from DVC itself (every dvc.yaml of the repository, foreach and matrix expanded, paths
resolved against the stage's wdir); only `src/` deps are checked, data and model deps are the stage's own.
"""

from __future__ import annotations

import shlex
import textwrap
from pathlib import Path

import pytest
from dvc.dependency.param import ParamsDependency
from dvc.repo import Repo

from aerofdi.stages.deps import StageDepsError, imported_modules, rewrite, stage_reads

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PARAMS = ROOT / "params.yaml"


def _stages() -> list:
    with Repo(str(ROOT)) as repo:
        return sorted(repo.index.stages, key=lambda s: s.addressing)


STAGES = _stages()


def command_module(cmd: str) -> str:
    """`python -m aerofdi.stages.classify N1` -> `aerofdi.stages.classify`."""
    words = shlex.split(cmd)
    if words[:2] != ["python", "-m"] or len(words) < 3:
        raise AssertionError(f"{cmd!r}: a stage's command must be `python -m <aerofdi module> ...`")
    return words[2]


def listed(stage) -> tuple[set[str], set[str]]:
    """The stage's `src/` deps (repo-relative; a folder ends in /) and its params keys of params.yaml."""
    files, keys = set(), set()
    for dep in stage.deps:
        path = Path(dep.fs_path)
        if isinstance(dep, ParamsDependency):
            named = dep.params or ["(the whole file)"]
            keys |= set(named) if path == PARAMS else {f"{path.relative_to(ROOT)}:{k}" for k in named}
        elif path.is_relative_to(SRC):
            files.add(path.relative_to(ROOT).as_posix() + ("/" if path.is_dir() else ""))
    return files, keys


def drift(what: str, expected: set[str], found: set[str]) -> list[str]:
    return [f"{what} missing: {sorted(expected - found)}"] * bool(expected - found) + [
        f"{what} extra: {sorted(found - expected)}"
    ] * bool(found - expected)


@pytest.mark.parametrize("stage", STAGES, ids=[s.addressing for s in STAGES])
def test_a_stage_depends_on_exactly_the_modules_it_imports_and_the_params_it_reads(stage):
    module = command_module(stage.cmd)
    reads = stage_reads(module, SRC)
    files, keys = listed(stage)
    problems = drift("deps", {p.relative_to(ROOT).as_posix() for p in reads.files}, files)
    problems += drift("params", set(reads.params), keys)
    assert not problems, (
        f"{stage.addressing} ({stage.path_in_repo}): "
        + "; ".join(problems)
        + f"\n`python -m aerofdi.stages.deps {module}` prints what it should list"
    )


def test_the_stages_depend_on_the_modules_whose_edits_left_them_stale():
    """Issue 17's drift: the CNN's features module, and the injector the residual stage calls."""
    assert SRC / "aerofdi/classifier/features.py" in stage_reads("aerofdi.stages.classify").files
    assert SRC / "aerofdi/rig/faults.py" in stage_reads("aerofdi.stages.residuals").files


def package(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return root


def test_imports_are_followed_into_functions_submodules_and_every_package_init(tmp_path):
    src = package(
        tmp_path,
        {
            "pkg/__init__.py": "",
            "pkg/sub/__init__.py": "from pkg import c\n",
            "pkg/sub/a.py": "from . import b\n",
            "pkg/sub/b.py": "import numpy\n",
            "pkg/c.py": "",
            "pkg/d.py": "NAME = 1\n",
            "pkg/lazy.py": "",
            "pkg/code.py": "",
            "pkg/unused.py": "",
            "pkg/main.py": """
                from pkg.sub import a
                from pkg.d import NAME

                CODE = Path(__file__).with_name("code.py")

                def run():
                    import pkg.lazy
            """,
        },
    )
    found = {
        name: path.relative_to(src).as_posix() for name, path in imported_modules("pkg.main", src).items()
    }
    assert found == {
        "pkg": "pkg/__init__.py",
        "pkg.main": "pkg/main.py",
        "pkg.sub": "pkg/sub/__init__.py",  # executed on the way to pkg.sub.a
        "pkg.c": "pkg/c.py",  # imported by that __init__
        "pkg.sub.a": "pkg/sub/a.py",  # `from pkg.sub import a` names a submodule
        "pkg.sub.b": "pkg/sub/b.py",  # a relative import
        "pkg.d": "pkg/d.py",
        "pkg.lazy": "pkg/lazy.py",  # imported inside a function
        "pkg.code": "pkg/code.py",  # named as a file beside it (MLflow's model code)
    }


STAGE = """
    from pkg.config import load_params
    from pkg.lib import fit

    def main():
        params = load_params("params.yaml")
        fit(params.rig, params.contract.sensor_range["N1"])
        p = params.predictor.predict
        report(2, settings=params)
        tiny = params.faults.model_copy(update={})

    def report(n, settings):
        return settings.tracking.registered_model, settings.predictor.predict.chunk
"""


def test_params_are_the_chains_read_on_load_params_also_in_the_modules_own_functions(tmp_path):
    src = package(
        tmp_path, {"pkg/__init__.py": "", "pkg/config.py": "", "pkg/lib.py": "", "pkg/stage.py": STAGE}
    )
    assert stage_reads("pkg.stage", src).params == {
        "rig",
        "contract.sensor_range",
        "predictor.predict",  # read whole through `p`, so its chunk is inside it
        "tracking.registered_model",
        "faults",  # a method called on a section reads the section
    }


REFUSED = """from pkg.config import load_params
from pkg.lib import fit

def main():
    params = load_params()
    {stage}
"""


@pytest.mark.parametrize(
    ("stage", "lib", "message"),
    [
        ("fit(params)", "def fit(params): ...", r"stage.py:6: the whole Params is used here"),
        (
            "fit(params.rig)",
            "def fit(rig, everything: Params | None): ...",
            r"lib.py:1: fit takes the whole Params",
        ),
        ("fit(params.rig)", "def fit(rig): return load_params()", r"lib.py:1: calls load_params itself"),
    ],
)
def test_a_stage_whose_reads_cannot_be_seen_is_refused(tmp_path, stage, lib, message):
    text = REFUSED.format(stage=stage)
    src = package(
        tmp_path, {"pkg/__init__.py": "", "pkg/config.py": "", "pkg/lib.py": lib, "pkg/stage.py": text}
    )
    with pytest.raises(StageDepsError, match=message):
        stage_reads("pkg.stage", src)


def test_rewrite_sets_the_module_deps_and_params_and_keeps_the_rest():
    stale = textwrap.dedent(
        """\
        stages:
          normalise:  # a comment that stays
            cmd: python -m aerofdi.stages.normalise
            deps:
              - data/interim
              - src/aerofdi/rig/engine.py
            params:
              - rig
            outs:
              - data/processed
        """
    )
    fixed = rewrite(stale, ROOT)
    reads = stage_reads("aerofdi.stages.normalise")
    assert "# a comment that stays" in fixed and "  - data/interim\n" in fixed and "data/processed" in fixed
    assert "rig/engine.py" not in fixed and "- src/aerofdi/data/normalise.py\n" in fixed
    assert fixed.count("      - src/") == len(reads.files)
    assert "params:" not in fixed  # normalise reads no params
    assert rewrite(fixed, ROOT) == fixed


@pytest.mark.parametrize("dvc_file", ["dvc.yaml", "studies/dvc.yaml"])
def test_the_dvc_files_are_what_rewrite_makes_of_them(dvc_file):
    text = (ROOT / dvc_file).read_text()
    assert rewrite(text, ROOT) == text, f"run `python -m aerofdi.stages.deps --write {dvc_file}`"
