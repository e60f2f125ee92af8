"""A study report's provenance: what `dvc repro` itself rewrites (reports/, lock files) is not a code change."""

from __future__ import annotations

import subprocess

from aerofdi.studies.provenance import code_changed


def test_a_rewritten_report_or_lock_is_not_a_code_change_but_an_edited_module_is(tmp_path, monkeypatch):
    def git(*args: str) -> None:
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    for path in ("src/aerofdi/x.py", "reports/a.md", "dvc.lock", "params.yaml"):
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text("1\n")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "start")
    monkeypatch.chdir(tmp_path)
    assert not code_changed()
    (tmp_path / "reports/a.md").unlink()  # dvc repro removes a stage's outputs before it runs
    (tmp_path / "dvc.lock").write_text("2\n")
    assert not code_changed()
    (tmp_path / "params.yaml").write_text("2\n")
    assert code_changed()
