"""The line a study report opens with: the commit it was written at and the md5 of what it read."""

from __future__ import annotations

from pathlib import Path

from aerofdi.tracking import git_state, input_md5


def provenance(*inputs: Path) -> str:
    """`Written at commit <sha> (tree clean|dirty); <path> md5 <md5>, ...` (DVC's md5, a folder's `.dir`)."""
    state = git_state()
    tree = "dirty" if state["git.dirty"] == "true" else "clean"
    read = ", ".join(f"{path} md5 {md5[:10]}" for path, md5 in input_md5(*inputs).items())
    return f"Written at commit {state['git.commit'][:10]} (tree {tree}); {read}."
