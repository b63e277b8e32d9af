"""Time-stepping kernel of the vehicle/track model (numba when installed, numpy twin otherwise).

The kernel integrates the complex (state-space) modal coordinates ``eta`` of the damped track,
the wheelset displacements ``z`` and the contact forces ``F`` with the trapezoidal rule (Newmark
average acceleration), solving the small wheel/rail contact problem implicitly at every step.
The maths is written out in :func:`railvib_ros.track.simulate`; here it is only executed.

One JIT policy, in one place: :func:`jitted`. ``fastmath`` is off on purpose, so that the numba
kernel and its numpy twin agree to rounding (a test checks it) and the result does not depend on
whether numba is installed. Contact laws are integer codes (``LINEAR``, ``HERTZ``).
"""

from __future__ import annotations

import numpy as np

try:  # numba is optional; without it the numpy twin runs
    import numba as _numba
except ImportError:  # pragma: no cover - depends on the environment
    _numba = None

__all__ = ["HAVE_NUMBA", "LINEAR", "HERTZ", "jitted", "step_loop", "step_loop_numpy",
           "contact_points"]

HAVE_NUMBA = _numba is not None
LINEAR = 0  # F = kH delta (may go negative: the paper's linear contact)
HERTZ = 1   # F = C_H max(delta, 0)^{3/2}, loss of contact allowed

_NEWTON_MAX = 50

# Only re-association and fused multiply-add: lets LLVM vectorise the modal dot products (the
# hot reductions), changing results at the rounding level only. No 'nnan'/'ninf'/'afn', which
# would change the treatment of special values and of sqrt.
_FASTMATH = {"reassoc", "contract"}


def jitted(*args, **kwargs):
    """Compile with numba (nopython, no fastmath, cached) when available, else identity."""
    options = {"nopython": True, "nogil": True, "fastmath": _FASTMATH, "cache": True}
    options.update(kwargs)

    def decorate(func):
        if _numba is None:
            return func
        return _numba.jit(**options)(func)

    if len(args) == 1 and callable(args[0]):
        return decorate(args[0])
    return decorate


@jitted
def _solve_contact(law, d0, hmat, kh, ch, p_ref, f_guess, f_out):
    """Contact forces ``F`` (n_w,) with ``F = law(d0 - H F)``, in place into ``f_out``.

    Linear: ``(I + kh H) F = kh d0`` by Gaussian elimination without pivoting (``I + kh H`` is
    diagonally dominant: H holds the positive wheel and rail point flexibilities on its
    diagonal). Hertz: Newton iterations from ``f_guess`` on ``F - C_H <d0 - H F>^{3/2}``.
    """
    n = d0.shape[0]
    a = np.empty((n, n))
    rhs = np.empty(n)
    if law == 0:
        for i in range(n):
            for j in range(n):
                a[i, j] = kh * hmat[i, j]
            a[i, i] += 1.0
            rhs[i] = kh * d0[i]
        _gauss(a, rhs, f_out)
        return 0
    for i in range(n):
        f_out[i] = f_guess[i]
    delta = np.empty(n)
    step = np.empty(n)
    for it in range(_NEWTON_MAX):
        for i in range(n):
            s = d0[i]
            for j in range(n):
                s -= hmat[i, j] * f_out[j]
            delta[i] = s
        for i in range(n):
            if delta[i] > 0.0:
                fd = ch * delta[i] * np.sqrt(delta[i])
                dfd = 1.5 * ch * np.sqrt(delta[i])
            else:
                fd = 0.0
                dfd = 0.0
            rhs[i] = -(f_out[i] - fd)
            for j in range(n):
                a[i, j] = dfd * hmat[i, j]
            a[i, i] += 1.0
        _gauss(a, rhs, step)
        err = 0.0
        for i in range(n):
            f_out[i] += step[i]
            if abs(step[i]) > err:
                err = abs(step[i])
        if err <= 1e-11 * p_ref:
            break
    for i in range(n):  # the converged force is >= 0 up to rounding; clip the rounding
        if f_out[i] < 0.0:
            f_out[i] = 0.0
    return it


@jitted
def _gauss(a, b, x):
    """Solve the small system ``a x = b`` in place (a, b overwritten); no pivoting."""
    n = b.shape[0]
    for k in range(n):
        piv = a[k, k]
        for i in range(k + 1, n):
            f = a[i, k] / piv
            if f != 0.0:
                for j in range(k, n):
                    a[i, j] -= f * a[k, j]
                b[i] -= f * b[k]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= a[i, j] * x[j]
        x[i] = s / a[i, i]


@jitted
def step_loop(rr, ri, hr, hi, out_r, out_i, in_r, in_i, gfull, dofs, shapes, rough,
              loads, mass, kh, ch, law, dt, n_sub, eta_r, eta_i, b_r, b_i, z, zd, force,
              eta_out_r, eta_out_i, force_out, rough_out):
    """Run all steps (loops; compiled by numba when present).

    Parameters
    ----------
    rr, ri, hr, hi : (n,) float
        Real/imaginary parts of the trapezoidal amplification ``R`` and input gain ``h`` of
        each kept complex mode.
    out_r, out_i : (n_dof, n) float
        Displacement shape (rail DOF -> complex modal coordinates, weights included).
    in_r, in_i : (n_dof, n) float
        Input shape (force at a rail DOF -> complex modal rate).
    gfull : (period, n_dof) float
        One-step rail flexibility ``G[a, b] = Re(out diag(h) in^T)[a, b]``, m/N, stored as the
        first ``period`` rows of a block-circulant matrix: ``G[a, b] = gfull[a % period,
        (b - (a - a % period)) % n_dof]`` (``period = n_dof`` stores the full matrix).
    dofs : (n_steps + 1, n_w, 4) int
        Rail DOFs of the element under each wheel at each step.
    shapes : (n_steps + 1, n_w, 4) float
        Hermite shape values at the contact point.
    rough : (n_steps + 1, n_w) float
        Unevenness under each wheel, m (positive = bump).
    loads : (n_w,) N; mass : float, kg; kh : float, N/m; ch : float, N/m^1.5
    law : int
        ``LINEAR`` or ``HERTZ``.
    dt : float, s; n_sub : int
        Step and number of steps per output sample.
    eta_r, eta_i, b_r, b_i, z, zd, force : state, updated in place.
    eta_out_r, eta_out_i : (n_out, n); force_out, rough_out : (n_out, n_w)
        Outputs; row 0 must already hold the initial state.
    """
    n_steps = dofs.shape[0] - 1
    n_w = loads.shape[0]
    n = rr.shape[0]
    period = gfull.shape[0]
    n_dof = gfull.shape[1]
    c = dt * dt / (4.0 * mass)
    es_r = np.empty(n)
    es_i = np.empty(n)
    zs = np.empty(n_w)
    d0 = np.empty(n_w)
    hmat = np.empty((n_w, n_w))
    f_new = np.empty(n_w)
    p_ref = 0.0
    for j in range(n_w):
        p_ref = max(p_ref, abs(loads[j]))
    p_ref = max(p_ref, 1.0)
    for s in range(1, n_steps + 1):
        # free (force-at-end excluded) trapezoidal predictor of the track modes
        for m in range(n):
            er = eta_r[m]
            ei = eta_i[m]
            es_r[m] = rr[m] * er - ri[m] * ei + hr[m] * b_r[m] - hi[m] * b_i[m]
            es_i[m] = rr[m] * ei + ri[m] * er + hr[m] * b_i[m] + hi[m] * b_r[m]
        for j in range(n_w):
            zs[j] = z[j] + dt * zd[j] + c * (2.0 * loads[j] - force[j])
            w = 0.0
            for a in range(4):
                dof = dofs[s, j, a]
                acc = 0.0
                for m in range(n):
                    acc += out_r[dof, m] * es_r[m] - out_i[dof, m] * es_i[m]
                w += shapes[s, j, a] * acc
            d0[j] = zs[j] - w + rough[s, j]
            for k in range(n_w):
                g = 0.0
                for a in range(4):
                    da = dofs[s, j, a]
                    ra = da % period
                    for b in range(4):
                        cb = (dofs[s, k, b] - (da - ra)) % n_dof
                        g += shapes[s, j, a] * shapes[s, k, b] * gfull[ra, cb]
                hmat[j, k] = g
            hmat[j, j] += c
        _solve_contact(law, d0, hmat, kh, ch, p_ref, force, f_new)
        for j in range(n_w):
            zd[j] += dt / (2.0 * mass) * (2.0 * loads[j] - force[j] - f_new[j])
            z[j] = zs[j] - c * f_new[j]
            force[j] = f_new[j]
        for m in range(n):
            b_r[m] = 0.0
            b_i[m] = 0.0
        for j in range(n_w):
            for a in range(4):
                wgt = shapes[s, j, a] * force[j]
                dof = dofs[s, j, a]
                for m in range(n):
                    b_r[m] += wgt * in_r[dof, m]
                    b_i[m] += wgt * in_i[dof, m]
        for m in range(n):
            eta_r[m] = es_r[m] + hr[m] * b_r[m] - hi[m] * b_i[m]
            eta_i[m] = es_i[m] + hr[m] * b_i[m] + hi[m] * b_r[m]
        if s % n_sub == 0:
            k = s // n_sub
            for m in range(n):
                eta_out_r[k, m] = eta_r[m]
                eta_out_i[k, m] = eta_i[m]
            for j in range(n_w):
                force_out[k, j] = force[j]
                rough_out[k, j] = rough[s, j]
    return 0


def step_loop_numpy(rr, ri, hr, hi, out_r, out_i, in_r, in_i, gfull, dofs, shapes, rough,
                    loads, mass, kh, ch, law, dt, n_sub, eta_r, eta_i, b_r, b_i, z, zd, force,
                    eta_out_r, eta_out_i, force_out, rough_out):
    """Numpy twin of :func:`step_loop`: same arguments, same maths, vectorised per step."""
    R = rr + 1j * ri
    h = hr + 1j * hi
    out = out_r + 1j * out_i
    inp = in_r + 1j * in_i
    eta = eta_r + 1j * eta_i
    b = b_r + 1j * b_i
    n_steps = dofs.shape[0] - 1
    n_w = loads.shape[0]
    period, n_dof = gfull.shape
    c = dt * dt / (4.0 * mass)
    p_ref = max(float(np.max(np.abs(loads))) if n_w else 0.0, 1.0)
    f_new = np.empty(n_w)
    eye = np.eye(n_w)
    for s in range(1, n_steps + 1):
        es = R * eta + h * b
        zs = z + dt * zd + c * (2.0 * loads - force)
        dof = dofs[s]
        shp = shapes[s]
        w = np.einsum("ja,jam->j", shp, out[dof].real * es.real - out[dof].imag * es.imag)
        d0 = zs - w + rough[s]
        ra = dof % period
        cb = (dof[None, None, :, :] - (dof - ra)[:, :, None, None]) % n_dof
        hmat = np.einsum("ja,kb,jakb->jk", shp, shp, gfull[ra[:, :, None, None], cb]) + c * eye
        _solve_contact(law, d0, hmat, kh, ch, p_ref, force.copy(), f_new)
        zd += dt / (2.0 * mass) * (2.0 * loads - force - f_new)
        z[:] = zs - c * f_new
        force[:] = f_new
        b = np.einsum("ja,jam->m", shp * force[:, None], inp[dof])
        eta = es + h * b
        if s % n_sub == 0:
            k = s // n_sub
            eta_out_r[k] = eta.real
            eta_out_i[k] = eta.imag
            force_out[k] = force
            rough_out[k] = rough[s]
    eta_r[:] = eta.real
    eta_i[:] = eta.imag
    b_r[:] = b.real
    b_i[:] = b.imag
    return 0


@jitted
def contact_points(x, node_x, elem_len, circumference, dofs, shapes):
    """Rail DOFs and Hermite shape values of the element under each contact position.

    Parameters
    ----------
    x : (n_p,) m
        Positions along the circle (any real value; wrapped into [0, circumference)).
    node_x : (n_nodes,) m; elem_len : (n_nodes,) m
        Node positions and the length of the element starting at each node.
    circumference : float, m
    dofs : (n_p, 4) int, out
        (w, theta) of the element's first and second node (the last element ends on node 0).
    shapes : (n_p, 4) float, out
        Hermite shape values N1..N4 at the local coordinate.
    """
    n_nodes = node_x.shape[0]
    for i in range(x.shape[0]):
        xm = x[i] % circumference
        e = np.searchsorted(node_x, xm, side="right") - 1
        if e < 0:
            e = 0
        if e > n_nodes - 1:
            e = n_nodes - 1
        le = elem_len[e]
        xi = (xm - node_x[e]) / le
        if xi < 0.0:
            xi = 0.0
        if xi > 1.0:
            xi = 1.0
        e2 = (e + 1) % n_nodes
        dofs[i, 0] = 2 * e
        dofs[i, 1] = 2 * e + 1
        dofs[i, 2] = 2 * e2
        dofs[i, 3] = 2 * e2 + 1
        xi2 = xi * xi
        xi3 = xi2 * xi
        shapes[i, 0] = 1.0 - 3.0 * xi2 + 2.0 * xi3
        shapes[i, 1] = le * (xi - 2.0 * xi2 + xi3)
        shapes[i, 2] = 3.0 * xi2 - 2.0 * xi3
        shapes[i, 3] = le * (xi3 - xi2)
