"""Physics simulation speed: the modal ZOH implementation against `control.forced_response` on one
operating point, and the scheduled (several points blended) simulation the pipeline runs by default."""

from __future__ import annotations

import time

import numpy as np

from aerofdi.channels import INPUTS, SAMPLE_RATE_HZ

DT = 1.0 / SAMPLE_RATE_HZ


def physics_simulation(model, n_samples: int = 1_000_000, seed: int = 0) -> dict:
    """Samples per second of the ZOH modal simulation against `control.forced_response` on the same inputs."""
    import control

    from aerofdi.physics.linear_model import LinearEngineModel, discretise, to_control
    from aerofdi.physics.simulation import simulate

    rng = np.random.default_rng(seed)
    point = model.points[0]
    u = (
        point.u0
        + 0.01 * np.abs(point.u0 + 1) * np.cumsum(rng.standard_normal((n_samples, len(INPUTS))), 0) / 300
    )
    discrete = discretise(model, DT)
    single = LinearEngineModel((discrete.points[0],), dt=DT)  # forced_response runs one LTI system
    t_ours, ours = _timed(simulate, single, u)
    system = to_control(discrete.points[0], DT)
    start = time.perf_counter()
    theirs = control.forced_response(system, U=(u - point.u0).T, X0=_equilibrium_deviation(discrete, u[0]))
    t_theirs = time.perf_counter() - start
    gap = np.abs(ours - (point.y0 + np.asarray(theirs.outputs).T)).max()
    scheduled = {}
    if len(discrete.points) > 1:  # the pipeline's model: its points blended by the schedule
        t_scheduled, _ = _timed(simulate, discrete, u)
        scheduled = {
            "scheduled_points": len(discrete.points),
            "scheduled_samples_per_s": round(n_samples / t_scheduled),
        }
    return scheduled | {
        "samples": n_samples,
        "ours_samples_per_s": round(n_samples / t_ours),
        "forced_response_samples_per_s": round(n_samples / t_theirs),
        "speedup": round(t_theirs / t_ours, 1),
        "max_abs_difference": float(gap),
    }


def _timed(run, model, u):
    """Seconds and outputs of one simulation, after a short one that warms the code path."""
    run(model, u[:1000], DT)
    start = time.perf_counter()
    out = run(model, u, DT)
    return time.perf_counter() - start, out


def _equilibrium_deviation(discrete, u_first):
    from aerofdi.physics.linear_model import solve_steady

    p = discrete.points[0]
    return solve_steady(np.eye(p.A.shape[0]) - p.A, p.B @ (u_first - p.u0))
