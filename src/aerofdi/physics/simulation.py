"""Fast simulation of a linear engine model over measured inputs (ZOH): modal IIR filters in C.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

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
    u = np.asarray(u, dtype=float)
    if u.ndim != 2:
        raise LinearModelError(f"u: shape {u.shape}, expected (T, {len(INPUTS)})")
    x = None if x_init is None else np.asarray(x_init, dtype=float)[None]
    return simulate_batch(model, u[None], dt, x)[0]


def simulate_batch(
    model: LinearEngineModel, u: np.ndarray, dt: float, x_init: np.ndarray | None = None
) -> np.ndarray:
    """`simulate` for R equal-length recordings at once: u (R, T, 4), x_init (R, n) or (n,) -> (R, T, 6)."""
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
        return np.empty((u.shape[0], 0, len(SENSORS)))
    model = discretise(model, dt)
    if len(model.points) == 1:
        return _simulate_point(model.points[0], u, x_init)
    return _simulate_scheduled(model, u, x_init)


def _simulate_point(p: OperatingPoint, u: np.ndarray, x_init: np.ndarray | None) -> np.ndarray:
    """Modal form: A = V diag(lam) V^-1, so each mode is a first-order IIR filter that lfilter runs in C.

    A complex pair runs as one complex filter (its twin is the conjugate). Time is cut into chunks that
    stay in cache, the filter states carried across. About 1.5e7 samples/s on one core for 4 states.
    """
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
    return y


def _simulate_recursion(p: OperatingPoint, u: np.ndarray, x_init: np.ndarray | None) -> np.ndarray:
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
    return p.y0 + states @ p.C.T + du @ p.D.T


def _blender(model: LinearEngineModel):
    """blend(s) -> (x0, y0, u0, [[A, B], [C, D]]) of the points blended at schedule values s (any shape)."""
    sv = schedule_values(model)
    n, m, p = model.n_states, len(INPUTS), len(SENSORS)
    # One packed row per point, so a blend is one multiply-add.
    packed = np.stack([
        np.concatenate([q.x0, q.y0, q.u0, np.block([[q.A, q.B], [q.C, q.D]]).ravel()]) for q in model.points
    ])
    step = np.diff(packed, axis=0)

    def blend(s: np.ndarray):
        i = np.clip(np.searchsorted(sv, s, side="right") - 1, 0, len(sv) - 2)
        a = np.clip((s - sv[i]) / (sv[i + 1] - sv[i]), 0.0, 1.0)
        q = packed[i] + a[..., None] * step[i]
        mat = q[..., n + p + m:].reshape(*np.shape(s), n + p, n + m)
        return q[..., :n], q[..., n:n + p], q[..., n + p:n + p + m], mat

    return blend


def _simulate_scheduled(model: LinearEngineModel, u: np.ndarray, x_init: np.ndarray | None) -> np.ndarray:
    """Linear-parameter-varying recursion over the discrete points blended by the scheduling variable s.

    x[k+1] = x0(s) + A(s)(x[k] - x0(s)) + B(s)(u[k] - u0(s))
    y[k] = y0(s) + C(s)(x[k] - x0(s)) + D(s)(u[k] - u0(s)),  s = u[k, j] or x[k, i].

    A Python loop over samples, vectorised across the R recordings. Scheduled by an input, the blends are
    vectorised and only the state update is in the loop: about 4e5 samples/s for one recording, 1.7e6 for
    32. Scheduled by a state, the blend is in the loop too: about 5e4 samples/s for one, 1e6 for 32.
    """
    kind, col = schedule_source(model)
    blend = _blender(model)
    n = model.n_states
    x = x_init.copy() if x_init is not None else _scheduled_equilibrium(model, u[:, 0], blend, kind, col)
    y = np.empty(u.shape[:2] + (len(SENSORS),))
    if kind == "input":
        x = x[..., None]
        chunk = max(64, _CHUNK // u.shape[0])
        for start in range(0, u.shape[1], chunk):
            x0, y0, u0, mat = blend(u[:, start:start + chunk, col])
            du = u[:, start:start + chunk] - u0
            # x[k+1] = A x[k] + c[k], c = x0 + [A B] [-x0; du]
            c = x0[..., None] + mat[..., :n, :] @ np.concatenate([-x0, du], axis=-1)[..., None]
            a = mat[..., :n, :n]
            xs = np.empty(c.shape)
            for k in range(c.shape[1]):
                xs[:, k] = x
                x = a[:, k] @ x + c[:, k]
            v = np.concatenate([xs[..., 0] - x0, du], axis=-1)[..., None]
            y[:, start:start + chunk] = y0 + (mat[..., n:, :] @ v)[..., 0]
        return y
    v = np.empty((u.shape[0], n + len(INPUTS), 1))
    for k in range(u.shape[1]):
        x0, y0, u0, mat = blend(x[:, col])
        v[:, :n, 0] = x - x0
        v[:, n:, 0] = u[:, k] - u0
        out = (mat @ v)[..., 0]
        y[:, k] = y0 + out[:, n:]
        x = x0 + out[:, :n]
    return y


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
    sv = schedule_values(model)
    result = []
    for u_r in u_first:
        gap = lambda s: at(np.array([s]), u_r[None])[0, col] - s  # noqa: E731
        if gap(sv[0]) <= 0:
            s = sv[0]
        elif gap(sv[-1]) >= 0:
            s = sv[-1]
        else:
            s = scipy.optimize.brentq(gap, sv[0], sv[-1], xtol=1e-300, rtol=1e-15)
        result.append(at(np.array([s]), u_r[None])[0])
    return np.array(result)
