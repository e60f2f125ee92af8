"""Commands as the tests run them: in a folder, with this interpreter's tools first on PATH."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path


def sh(cwd: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    env["DVC_NO_ANALYTICS"] = "1"
    result = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)
    if check and result.returncode != 0:
        raise AssertionError(f"{args} failed:\n{result.stdout}\n{result.stderr}")
    return result


def copy_repo(source: Path, target: Path) -> Path:
    """A copy of a scratch repository, git, DVC cache and MLflow store included, to change freely.

    The store's runs keep their artifacts where the source logged them (MLflow addresses them by
    absolute path); the copy's new runs add theirs there too, each under its own run id.
    """
    shutil.copytree(source, target, symlinks=True)
    return target


_BOX = str.maketrans("", "", "│╭╮╰╯─")


def words(text: str) -> str:
    """`text` as one line of words, without the box that typer draws around an error."""
    return " ".join(text.translate(_BOX).split())
