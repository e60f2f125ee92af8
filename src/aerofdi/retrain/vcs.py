"""The `dvc` and `git` commands a retrain runs, in the repository root, with this environment's Python first
on PATH (the stages' `python -m ...` must find aerofdi also under cron or systemd)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

from aerofdi import paths
from aerofdi.retrain import RetrainError

RUNNING = re.compile(r"Running stage '([^']+)'")


def _env() -> dict[str, str]:
    return dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")


def _run(args: list[str], what: str) -> str:
    result = subprocess.run(args, capture_output=True, text=True, env=_env())
    if result.returncode != 0:
        raise RetrainError(
            f"{what} failed (exit {result.returncode}):\n{result.stdout}{result.stderr}".rstrip()
        )
    return result.stdout


def dvc(*args: str) -> str:
    return _run([sys.executable, "-m", "dvc", *args], f"dvc {' '.join(args)}")


def git(*args: str) -> str:
    return _run(["git", *args], f"git {' '.join(args)}")


def repro(progress: Callable[[str], None] = print) -> list[str]:
    """`dvc repro` with its output passed on line by line as it comes; the stages it ran."""
    process = subprocess.Popen(
        [sys.executable, "-m", "dvc", "repro"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        bufsize=1,
        env=_env(),
    )
    ran = []
    for line in process.stdout:
        progress(line.rstrip("\n"))
        ran += RUNNING.findall(line)
    if process.wait() != 0:
        raise RetrainError(
            f"dvc repro failed (exit {process.returncode}); its output is above. The files taken in "
            "stay taken in: fix the cause and run `aerofdi retrain` again to finish."
        )
    return ran


def stale_stages() -> list[str]:
    """The pipeline's stages `dvc repro` would run now (without new data); the studies are not its."""
    return sorted(json.loads(dvc("status", str(paths.PIPELINE), "--json") or "{}"))


def dvc_file(folder: Path) -> Path:
    """The `.dvc` file `dvc add` keeps beside a folder."""
    return folder.with_name(folder.name + ".dvc")


def track(folder: Path) -> None:
    """`dvc add` the rig folder: its `.dvc` file records (and the cache keeps) exactly the files taken in."""
    dvc("add", str(folder))


def push_if_remote(progress: Callable[[str], None] = print) -> bool:
    """`dvc push` to the default remote, if one is configured."""
    if (
        subprocess.run(
            [sys.executable, "-m", "dvc", "remote", "default"], capture_output=True, env=_env()
        ).returncode
        != 0
    ):
        progress("push: no default DVC remote configured, nothing pushed")
        return False
    progress("push: dvc push")
    dvc("push")
    return True


def pipeline_records(source: Path) -> list[Path]:
    """What a commit of the pipeline's state holds: dvc.lock, the rig folder's .dvc and .gitignore, the
    outputs DVC leaves to git (`cache: false`) and the retrain report."""
    from dvc.repo import Repo

    with Repo(".") as repo:
        uncached = [
            Path(out.fs_path).relative_to(Path.cwd().resolve())
            for out in repo.index.outs
            if not out.use_cache and Path(out.stage.path) == paths.PIPELINE.resolve()
        ]
    found = [
        Path("dvc.lock"),
        dvc_file(source),
        source.parent / ".gitignore",
        *uncached,
        paths.RETRAIN_REPORT,
    ]
    return [p for p in found if p.exists()]


def commit(files: Iterable[Path], message: str) -> str | None:
    """Commit exactly `files` (whatever else is staged stays staged); the new commit, None if nothing changed."""
    names = [str(f) for f in files]
    git("add", "--", *names)
    if subprocess.run(["git", "diff", "--cached", "--quiet", "--", *names]).returncode == 0:
        return None
    git("commit", "--quiet", "-m", message, "--", *names)
    return git("rev-parse", "--short", "HEAD").strip()
