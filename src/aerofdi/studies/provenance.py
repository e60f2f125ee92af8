"""The line a study report opens with: the commit it was written at and the md5 of what it read."""

from __future__ import annotations

import subprocess
from pathlib import Path

from aerofdi.tracking import git_state, input_md5

# What decides a report's figures besides its DVC-tracked data. Not the rest of the tree: `dvc repro`
# rewrites the lock files and removes a stage's outputs (reports/) before it runs.
CODE = ("src", "params.yaml", "dvc.yaml", "studies/dvc.yaml", "pyproject.toml")


def provenance(*inputs: Path) -> str:
    """`Written at commit <sha> (code and params as committed); <path> md5 <md5>, ...` (DVC's md5)."""
    commit = git_state()["git.commit"][:10]
    state = "code or params changed since" if code_changed() else "code and params as committed"
    read = ", ".join(f"{path} md5 {md5[:10]}" for path, md5 in input_md5(*inputs).items())
    return f"Written at commit {commit} ({state}); {read}."


def code_changed() -> bool:
    """Whether a tracked file under CODE differs from the commit (True where git cannot tell)."""
    status = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no", "--", *CODE],
        capture_output=True,
        text=True,
        timeout=10,
    )
    return status.returncode != 0 or bool(status.stdout.strip())
