"""Fast simulation of a linear engine model over measured inputs (ZOH): modal IIR filters in C."""

from __future__ import annotations

import numpy as np

from aerofdi.channels import INPUTS, SENSORS
from aerofdi.physics.linear_model import (
    LinearEngineModel,
    LinearModelError,
    OperatingPoint,
    discretise,
    schedule_source,
    schedule_values,
    solve_steady,
)

# Beyond this condition number of the eigenvector matrix the modal form loses digits: recurse instead.
_MAX_MODAL_COND = 1e8
_CHUNK = 4096  # samples per block: stays in cache, and small enough that BLAS runs single-threaded


def simulate(
    model: LinearEngineModel, u: np.ndarray, dt: float, x_init: np.ndarray | None = None
) -> np.ndarray:
    """The model's outputs (T, 6) for measured inputs u (T, 4), physical units, inputs held over each sample.

    y[k] depends on u[k] through D and on u[:k] through the state. The state starts at `x_init` (absolute,
    like x0) or, by default, at the model's equilibrium for u[0], so a recording that starts steady starts
    without a transient. A continuous model is discretised with zero-order hold first.
    """
    return simulate_from(model, u, dt, x_init)[0]


def simulate_from(
    model: LinearEngineModel, u: np.ndarray, dt: float, x_init: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """`simulate`, and the state (n,) after the last sample, from which the next samples go on.

    A recording simulated in pieces, each from the state the one before ended in, equals it simulated
    whole up to float rounding: what a stream needs, at a cost per piece that does not grow with the past.
    """
    u = np.asarray(u, dtype=float)
    if u.ndim != 2:
        raise LinearModelError(f"u: shape {u.shape}, expected (T, {len(INPUTS)})")
    x = None if x_init is None else np.asarray(x_init, dtype=float)[None]
    y, x_end = _simulate_states(model, u[None], dt, x)
    return y[0], x_end[0]


def simulate_batch(
    model: LinearEngineModel, u: np.ndarray, dt: float, x_init: np.ndarray | None = None
) -> np.ndarray:
    """`simulate` for R equal-length recordings at once: u (R, T, 4), x_init (R, n) or (n,) -> (R, T, 6)."""
    return _simulate_states(model, u, dt, x_init)[0]


def _simulate_states(
    model: LinearEngineModel, u: np.ndarray, dt: float, x_init: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """simulate_batch's outputs and the states (R, n) after the last sample."""
    u = np.asarray(u, dtype=float)
    if u.ndim != 3 or u.shape[2] != len(INPUTS):
        raise LinearModelError(f"u: shape {u.shape}, expected (R, T, {len(INPUTS)}) in order {list(INPUTS)}")
    if not np.all(np.isfinite(u)):
        raise LinearModelError("u: non-finite inputs")
    if x_init is not None:
        x_init = np.asarray(x_init, dtype=float)
        if x_init.shape not in ((model.n_states,), (u.shape[0], model.n_states)):
            raise LinearModelError(f"x_init: shape {x_init.shape}, expected ({model.n_states},) or (R, n)")
        x_init = np.broadcast_to(x_init, (u.shape[0], model.n_states))
    if u.shape[1] == 0:
        if x_init is None:
            raise LinearModelError("u: no samples, and no x_init to start from")
        return np.empty((u.shape[0], 0, len(SENSORS))), x_init.copy()
    model = discretise(model, dt)
    if len(model.points) == 1:
        return _simulate_point(model.points[0], u, x_init)
    return _simulate_scheduled(model, u, x_init)


def _simulate_point(
    p: OperatingPoint, u: np.ndarray, x_init: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Modal form: A = V diag(lam) V^-1, so each mode is a first-order IIR filter that lfilter runs in C.

    A complex pair runs as one complex filter (its twin is the conjugate). Time is cut into chunks that
    stay in cache, the filter states carried across. About 1.5e7 samples/s on one core for 4 states.
    scipy.signal is imported here, not with the module: it costs `aerofdi diagnose` 0.5-0.9 s, and a
    scheduled model (the pipeline's) never runs this path.
    """
    import scipy.signal

    lam, vec = np.linalg.eig(p.A)
    if np.linalg.cond(vec) > _MAX_MODAL_COND:
        return _simulate_recursion(p, u, x_init)
    # LAPACK returns exact conjugate pairs with conjugate eigenvectors: keep the one with imag >= 0,
    # real modes first.
    keep = np.flatnonzero(lam.imag >= 0)
    keep = keep[np.argsort(lam[keep].imag != 0, kind="stable")]
    w_rows = np.linalg.inv(vec)[keep]
    lam, vec = lam[keep], vec[:, keep]
    n_real = int(np.sum(lam.imag == 0))
    g = w_rows @ p.B  # mode inputs per unit du
    cv = p.C @ vec
    # Real modal state rows: [real modes, Re pairs, Im pairs]; buffer rows: those, then du.
    g_real = np.vstack([g[:n_real].real, g[n_real:].real, g[n_real:].imag])
    out_map = np.hstack([cv[:, :n_real].real, 2 * cv[:, n_real:].real, -2 * cv[:, n_real:].imag, p.D])
    k, n_pair = len(g_real), len(lam) - n_real
    if x_init is None:
        if np.any(np.abs(1 - lam) < 1e-12):
            raise LinearModelError("no equilibrium for u[0] (an integrating mode): pass x_init")
        z = ((u[:, 0] - p.u0) @ g.T) / (1 - lam)
    else:
        z = (x_init - p.x0) @ w_rows.T
    z_real = np.ascontiguousarray(z[:, :n_real].real)[..., None]
    z_pair = np.ascontiguousarray(z[:, n_real:])[..., None]
    r, t = u.shape[:2]
    late = [0.0, 1.0]  # lfilter numerator of z[k] = lam z[k-1] + w[k-1]
    y = np.empty((r, t, len(SENSORS)))
    buf = np.empty((r, k + len(INPUTS), min(t, _CHUNK)))
    for start in range(0, t, _CHUNK):
        stop = min(start + _CHUNK, t)
        b = buf[..., : stop - start]
        du = b[:, k:]
        np.subtract(u[:, start:stop].transpose(0, 2, 1), p.u0[:, None], out=du)
        np.matmul(g_real, du, out=b[:, :k])
        for i in range(n_real):
            b[:, i], z_real[:, i] = scipy.signal.lfilter(late, [1.0, -lam[i].real], b[:, i], zi=z_real[:, i])
        for j in range(n_pair):
            re, im = b[:, n_real + j], b[:, n_real + n_pair + j]
            a = [1.0, -lam[n_real + j]]
            zc, z_pair[:, j] = scipy.signal.lfilter(late, a, re + 1j * im, zi=z_pair[:, j])
            re[...], im[...] = zc.real, zc.imag
        np.matmul(b.transpose(0, 2, 1), out_map.T, out=y[:, start:stop])
    y += p.y0
    # The filters' states are the modes after the last sample; a pair's twin adds the conjugate.
    x_end = p.x0 + z_real[..., 0] @ vec[:, :n_real].real.T + 2 * (z_pair[..., 0] @ vec[:, n_real:].T).real
    return y, x_end


def _simulate_recursion(
    p: OperatingPoint, u: np.ndarray, x_init: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """The plain state recursion, for an A that is not diagonalisable. About 7e5 samples/s."""
    du = u - p.u0
    if x_init is None:
        e = solve_steady(np.eye(p.n_states) - p.A, p.B @ du[:, 0].T).T
    else:
        e = x_init - p.x0
    b_du = du @ p.B.T
    states = np.empty(b_du.shape)
    a_t = p.A.T
    for k in range(u.shape[1]):
        states[:, k] = e
        e = e @ a_t + b_du[:, k]
    return p.y0 + states @ p.C.T + du @ p.D.T, p.x0 + e


def _segment(values: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each schedule value's segment (the index of its lower point) and fraction along it, clamped at the ends."""
    i = np.clip(np.searchsorted(values, s, side="right") - 1, 0, len(values) - 2)
    return i, np.clip((s - values[i]) / (values[i + 1] - values[i]), 0.0, 1.0)


def _blender(model: LinearEngineModel):
    """blend(s) -> (x0, y0, u0, [[A, B], [C, D]]) of the points blended at schedule values s (any shape)."""
    sv = schedule_values(model)
    n, m, p = model.n_states, len(INPUTS), len(SENSORS)
    # One packed row per point, so a blend is one multiply-add.
    packed = np.stack(
        [np.concatenate([q.x0, q.y0, q.u0, np.block([[q.A, q.B], [q.C, q.D]]).ravel()]) for q in model.points]
    )
    step = np.diff(packed, axis=0)

    def blend(s: np.ndarray):
        i, a = _segment(sv, s)
        q = packed[i] + a[..., None] * step[i]
        mat = q[..., n + p + m :].reshape(*np.shape(s), n + p, n + m)
        return q[..., :n], q[..., n : n + p], q[..., n + p : n + p + m], mat

    return blend


def _affine_scan(a: np.ndarray, c: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The states of x[k+1] = a[k] x[k] + c[k] before each step, and the state after the last.

    a (R, T, n, n), c (R, T, n, 1), x (R, n, 1). Time is cut into blocks of about sqrt(T) steps. First,
    in every block at once (a loop over the block's length, vectorised across blocks), the product of its
    a's and its response from a zero state; then the blocks' starting states, one block at a time; then
    every state as product x start + response. About 2 sqrt(T) Python steps instead of T; equal to the
    step-by-step recursion up to float rounding (products of a stable system's matrices stay bounded).
    """
    r, t, n = c.shape[:3]
    length = max(1, int(np.sqrt(t)))
    blocks = -(-t // length)
    pad = blocks * length - t  # identity steps: they leave the state as it is
    if pad:
        a = np.concatenate([a, np.broadcast_to(np.eye(n), (r, pad, n, n))], axis=1)
        c = np.concatenate([c, np.zeros((r, pad, n, 1))], axis=1)
    a, c = a.reshape(r, blocks, length, n, n), c.reshape(r, blocks, length, n, 1)
    product, response = np.empty(a.shape), np.empty(c.shape)
    p, z = np.broadcast_to(np.eye(n), (r, blocks, n, n)), np.zeros((r, blocks, n, 1))
    for k in range(length):
        product[:, :, k], response[:, :, k] = p, z
        p, z = a[:, :, k] @ p, a[:, :, k] @ z + c[:, :, k]
    starts = np.empty((r, blocks, n, 1))
    for j in range(blocks):
        starts[:, j] = x
        x = p[:, j] @ x + z[:, j]
    states = product @ starts[:, :, None] + response
    return states.reshape(r, blocks * length, n, 1)[:, :t], x


def _simulate_scheduled(
    model: LinearEngineModel, u: np.ndarray, x_init: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Linear-parameter-varying recursion over the discrete points blended by the scheduling variable s.

    x[k+1] = x0(s) + A(s)(x[k] - x0(s)) + B(s)(u[k] - u0(s))
    y[k] = y0(s) + C(s)(x[k] - x0(s)) + D(s)(u[k] - u0(s)),  s = u[k, j] or x[k, i].

    Scheduled by an input, the blends are vectorised and the state update is a blocked scan
    (`_affine_scan`). Scheduled by a state, the blend depends on the state: a Python loop over samples,
    vectorised across the R recordings, about 5e4 samples/s for one, 1e6 for 32.
    """
    kind, col = schedule_source(model)
    blend = _blender(model)
    n = model.n_states
    x = x_init.copy() if x_init is not None else _scheduled_equilibrium(model, u[:, 0], blend, kind, col)
    if kind == "input":
        return _simulate_input_scheduled(model, u, x[..., None], col)
    y = np.empty(u.shape[:2] + (len(SENSORS),))
    v = np.empty((u.shape[0], n + len(INPUTS), 1))
    for k in range(u.shape[1]):
        x0, y0, u0, mat = blend(x[:, col])
        v[:, :n, 0] = x - x0
        v[:, n:, 0] = u[:, k] - u0
        out = (mat @ v)[..., 0]
        y[:, k] = y0 + out[:, n:]
        x = x0 + out[:, :n]
    return y, x


def _simulate_input_scheduled(
    model: LinearEngineModel, u: np.ndarray, x: np.ndarray, col: int
) -> tuple[np.ndarray, np.ndarray]:
    """`_simulate_scheduled` when an input schedules: every blend is a weighted sum over the points.

    Each sample's weights on the points (two neighbours, linear in s) are known before the run, so
    every term is a sum over the points of a matrix product over all samples at once, and only the
    state update, a time-varying recursion, is left: `_affine_scan`.
    """
    n, points = model.n_states, model.points
    sv = schedule_values(model)
    A, B, C, D = (np.stack([getattr(q, m) for q in points]) for m in "ABCD")
    X0, Y0, U0 = (np.stack([getattr(q, m) for q in points]) for m in ("x0", "y0", "u0"))
    y = np.empty(u.shape[:2] + (len(SENSORS),))
    chunk = max(1024, 4 * _CHUNK // u.shape[0])
    for start in range(0, u.shape[1], chunk):
        uc = u[:, start : start + chunk]
        sched = uc[..., col]
        i, frac = _segment(sv, sched)
        w = np.zeros(sched.shape + (len(points),))
        np.put_along_axis(w, i[..., None], (1 - frac)[..., None], axis=-1)
        np.put_along_axis(w, i[..., None] + 1, frac[..., None], axis=-1)
        x0, u0 = w @ X0, w @ U0
        du = uc - u0
        a = (w @ A.reshape(len(points), -1)).reshape(*sched.shape, n, n)
        # x[k+1] = a[k] x[k] + c[k], c = x0 + sum_p w_p (B_p du - A_p x0)
        c = x0 + sum(w[..., p, None] * (du @ B[p].T - x0 @ A[p].T) for p in range(len(points)))
        xs, x = _affine_scan(a, c[..., None], x)
        dx = xs[..., 0] - x0
        y[:, start : start + chunk] = w @ Y0 + sum(
            w[..., p, None] * (dx @ C[p].T + du @ D[p].T) for p in range(len(points))
        )
    return y, x[..., 0]


def _scheduled_equilibrium(model: LinearEngineModel, u_first: np.ndarray, blend, kind: str, col: int):
    """The blended model's equilibrium for each recording's first input (R, 4) -> (R, n)."""
    n = model.n_states

    def at(s: np.ndarray, u_r: np.ndarray) -> np.ndarray:
        x0, _, u0, mat = blend(s)
        lhs = np.eye(n) - mat[:, :n, :n]
        return x0 + solve_steady(lhs, mat[:, :n, n:] @ (u_r - u0)[..., None])[..., 0]

    if kind == "input":
        return at(u_first[:, col], u_first)
    # Scheduled by a state: find s with x_eq(s)[col] == s; a clamped end holds if x_eq there lies beyond it.
    # scipy.optimize is imported here, not with the module: it costs `aerofdi diagnose` 0.25-0.5 s, and a
    # model scheduled by an input (the pipeline's) never comes here.
    import scipy.optimize

    sv = schedule_values(model)
    result = []
    for u_r in u_first:
        gap = lambda s: at(np.array([s]), u_r[None])[0, col] - s  # noqa: E731, B023
        if gap(sv[0]) <= 0:
            s = sv[0]
        elif gap(sv[-1]) >= 0:
            s = sv[-1]
        else:
            s = scipy.optimize.brentq(gap, sv[0], sv[-1], xtol=1e-300, rtol=1e-15)
        result.append(at(np.array([s]), u_r[None])[0])
    return np.array(result)
