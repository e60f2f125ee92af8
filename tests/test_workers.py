"""Work spread over processes: the cores a process may use, and pools that run this checkout's code."""

from __future__ import annotations

from aerofdi import workers
from aerofdi.workers import available_cores, process_pool


def test_a_pool_runs_this_checkouts_code_though_a_stale_copy_of_the_package_is_first_on_the_path(
    tmp_path, monkeypatch
):
    """A model loaded from the registry puts its own copy of aerofdi first on sys.path (MLflow's code
    paths); a spawned worker must still import the one this process runs."""
    stale = tmp_path / "code"
    (stale / "aerofdi").mkdir(parents=True)
    (stale / "aerofdi" / "__init__.py").write_text("")  # an older copy: no aerofdi.workers in it
    monkeypatch.syspath_prepend(str(stale))
    with process_pool(2) as pool:
        assert pool.submit(available_cores).result() >= 1  # unpickled from the running package's module


def test_a_containers_cpu_quota_bounds_the_cores(tmp_path, monkeypatch):
    quota = tmp_path / "cpu.max"
    monkeypatch.setattr(workers, "CPU_QUOTA", quota)
    unbounded = available_cores()
    quota.write_text("150000 100000\n")  # one and a half cores: one whole
    assert available_cores() == 1
    quota.write_text("max 100000\n")
    assert available_cores() == unbounded
