"""Time-stepping kernel of the vehicle/track model (numba when installed, numpy twin otherwise).

The kernel integrates the complex (state-space) modal coordinates ``eta`` of the damped track,
the wheelset displacements ``z`` and the contact forces ``F`` with the trapezoidal rule (Newmark
average acceleration), solving the small wheel/rail contact problem implicitly at every step.
The maths is written out in :mod:`railvib_ros.track.model`; here it is only executed.

One JIT policy, in one place: :func:`jitted`. The whole step loop, the contact-point search and
the contact solve are one compiled function, because numba's compile time grows with the number
of functions and a fresh process must stay within a few seconds. Contact laws are integer codes
(``LINEAR``, ``HERTZ``). :func:`step_loop_numpy` is the numpy twin (same arguments, same maths,
vectorised per step); a test checks that the two agree to rounding, so the result does not
depend on whether numba is installed.

Per step the kernel needs the rail displacement under every wheel (a sum over the modes of
shape x modal state) and the modal input of the contact forces (a sum over the wheel DOFs of
input shape x force). On a uniform circle the shapes are Bloch waves, ``e^{2 pi i p b / N}``
times a bay-0 row for wavenumber p at bay b, so both sums go through per-wavenumber local sums
(one value per bay DOF and p) and one twiddle row per wheel node, refreshed only when the
wheel enters another element: O(period n + n_wheels N) per step instead of O(4 n_wheels n)
for n modes and N bays. The modes sit in slots ``k N + p`` (the k-th mode of wavenumber p,
zero padded), so that the local sums run over contiguous rows of p; and since the forces and
displacements are real, the twiddle sums run over p <= N / 2 only, the terms of p and N - p
folded together. The 4 x 4 blocks of the one-step flexibility between the elements under two
wheels are cached the same way. The twin expands the bay-0 rows to the whole circle and does
the plain matrix products, so it shares none of these sums.
The sums by wavenumber pay from about two coaches on: ``simulate`` passes the whole shapes
(one block) when the plain sums cost less (:func:`railvib_ros.track.model._bloch_sums_pay`).
"""

from __future__ import annotations

import numpy as np

try:  # numba is optional; without it the numpy twin runs
    import numba as _numba
except ImportError:  # pragma: no cover - depends on the environment
    _numba = None

__all__ = ["HAVE_NUMBA", "LINEAR", "HERTZ", "jitted", "step_loop", "step_loop_numpy",
           "contact_points_numpy"]

HAVE_NUMBA = _numba is not None
LINEAR = 0  # F = kH delta (may go negative: the paper's linear contact)
HERTZ = 1   # F = C_H max(delta, 0)^{3/2}, loss of contact allowed

NEWTON_MAX = 50       # Hertz contact: Newton iterations per step (converges in 2-5)
NEWTON_TOL = 1e-11    # on the force update, relative to the largest axle load

# Only re-association and fused multiply-add: lets LLVM vectorise the modal dot products (the
# hot reductions), changing results at the rounding level only. No 'nnan'/'ninf'/'afn', which
# would change the treatment of special values and of sqrt.
_FASTMATH = {"reassoc", "contract"}


def jitted(*args, **kwargs):
    """Compile with numba (nopython, nogil, re-association only, cached) when available.

    Without numba the function is returned unchanged.
    """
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
def step_loop(rr, ri, hr, hi, out_r, out_i, in_r, in_i, grows, blk_start, x0, step_x, node_x,
              elem_len, circumference, rough, loads, mass, kh, ch, law, dt, n_sub, eta_r, eta_i,
              b_r, b_i, z, zd, force, eta_out_r, eta_out_i, force_out, rough_out, gate, gap,
              vs_r, vs_i, vv_r, vv_i, vi_r, vi_i, g_rs, g_sr, gv_sr, g_ss, gv_ss, keq, ceq,
              vforce, vforce_out):
    """Run all steps (loops; compiled by numba when present).

    Parameters
    ----------
    rr, ri, hr, hi : (n,) float
        Real/imaginary parts of the trapezoidal amplification ``R`` and input gain ``h`` of
        each kept complex mode.
    out_r, out_i : (n_dof, n) or (period, n) float
        Displacement shape (rail DOF -> complex modal coordinates, weights included). On a
        uniform circle (``blk_start`` with more than one entry) only the rows of bay 0: mode
        ``m`` of Bloch wavenumber ``p`` has the shape ``e^{2 pi i p b / N}`` times its bay-0
        row at bay ``b`` (:func:`railvib_ros.track.fe.modal_cyclic`), and the kernel
        evaluates the sums over the modes as sums over ``p`` of per-wavenumber local sums.
    in_r, in_i : (n_dof, n) or (period, n) float
        Input shape (force at a rail DOF -> complex modal rate); bay 0 rows as ``out``, with
        ``e^{-2 pi i p b / N}``.
    grows : (period, n_dof) float
        First ``period`` rows of the one-step rail flexibility ``G = Re(out diag(h) in^T)``,
        m/N (rail displacement at the end of a step per unit end-of-step force). ``G`` is
        block-circulant with blocks of ``period`` DOFs (a uniform circle; ``period = n_dof``
        otherwise): ``G[b period + r, c] = grows[r, (c - b period) mod n_dof]``. Only these
        rows are passed: they stay in cache where the whole ``G`` (55 MB for 329 bays) would
        not, and the kernel reads n_wheels^2 x 16 entries of it per step.
    blk_start : (N + 1,) int
        Uniform circle of N bays: the modes of wavenumber p are ``blk_start[p]`` to
        ``blk_start[p + 1] - 1``. ``[0, n]`` (one block): the full shapes are given.
    x0 : (n_w,) m
        Contact positions at step 0 (unwrapped); at step s they are ``x0 + s * step_x``.
    step_x : float, m
        Distance run per step.
    node_x, elem_len : (n_nodes,) m
        Rail node positions on the circle and the length of the element starting at each.
    circumference : float, m
    rough : (n_steps + 1, n_w) float
        Unevenness under each wheel, m (positive = bump).
    loads : (n_w,) N; mass : (n_w,) kg; kh : (n_w,) N/m; ch : (n_w,) N/m^1.5
        Static load, unsprung mass, contact stiffness and Hertz constant of each wheel.
    law : int
        ``LINEAR`` or ``HERTZ``.
    dt : float, s; n_sub : int
        Step and number of steps per output sample.
    eta_r, eta_i, b_r, b_i, z, zd, force : state, updated in place.
    eta_out_r, eta_out_i : (n_out, n); force_out, rough_out : (n_out, n_w)
        Outputs; row 0 must already hold the initial state.
    gate : (n_steps + 1, n_v) float
        1 where voided sleeper ``iv`` acts at step s, else 0 (``n_v`` = 0: no voids).
    gap : (n_v,) m
        Void under each voided sleeper.
    vs_r, vs_i, vv_r, vv_i, vi_r, vi_i : (n_v, n) float
        Displacement, velocity and force-input shapes of the voided sleepers (all modes).
    g_rs : (n_dof, n_v); g_sr, gv_sr : (n_v, n_dof); g_ss, gv_ss : (n_v, n_v) float
        One-step gains, like ``grows``: rail DOF displacement per unit sleeper force, sleeper
        displacement (velocity) per unit rail DOF force and per unit sleeper force.
    keq, ceq : float
        Ballast stiffness and damping of a sleeper (as in the linear model), N/m, N s/m.
    vforce : (n_v,) state; vforce_out : (n_out, n_v) output
        The correction force on each voided sleeper, N downward: the linear ballast force
        ``keq u + ceq u'`` less the actual one (zero until the gap closes,
        ``keq (u - gap) + ceq u'`` >= 0 once it has), times the gate. It is an unknown of
        the same Newton system as the contact forces.
    """
    n_steps = rough.shape[0] - 1
    n_w = loads.shape[0]
    n_v = gap.shape[0]
    n_x = n_w + n_v
    n = rr.shape[0]
    n_nodes = node_x.shape[0]
    period = grows.shape[0]
    n_dof = grows.shape[1]
    n_blk = blk_start.shape[0] - 1
    cyclic = n_blk > 1
    # modal slots: on a uniform circle mode k of wavenumber p sits at slot k n_blk + p, with
    # zero padding where p has fewer than n_k modes, so that the sums by wavenumber run over
    # contiguous rows of p; otherwise slot = mode
    n_k = 1
    if cyclic:
        for p in range(n_blk):
            n_k = max(n_k, blk_start[p + 1] - blk_start[p])
    n_e = n_k * n_blk if cyclic else n
    slot = np.empty(n, dtype=np.int64)
    if cyclic:
        for p in range(n_blk):
            for m in range(blk_start[p], blk_start[p + 1]):
                slot[m] = (m - blk_start[p]) * n_blk + p
    else:
        for m in range(n):
            slot[m] = m
    sr_r = np.zeros(n_e)
    sr_i = np.zeros(n_e)
    sh_r = np.zeros(n_e)
    sh_i = np.zeros(n_e)
    et_r = np.zeros(n_e)
    et_i = np.zeros(n_e)
    bb_r = np.zeros(n_e)
    bb_i = np.zeros(n_e)
    svs_r = np.zeros((n_v, n_e))
    svs_i = np.zeros((n_v, n_e))
    svv_r = np.zeros((n_v, n_e))
    svv_i = np.zeros((n_v, n_e))
    svi_r = np.zeros((n_v, n_e))
    svi_i = np.zeros((n_v, n_e))
    for m in range(n):
        q = slot[m]
        sr_r[q] = rr[m]
        sr_i[q] = ri[m]
        sh_r[q] = hr[m]
        sh_i[q] = hi[m]
        et_r[q] = eta_r[m]
        et_i[q] = eta_i[m]
        bb_r[q] = b_r[m]
        bb_i[q] = b_i[m]
        for iv in range(n_v):
            svs_r[iv, q] = vs_r[iv, m]
            svs_i[iv, q] = vs_i[iv, m]
            svv_r[iv, q] = vv_r[iv, m]
            svv_i[iv, q] = vv_i[iv, m]
            svi_r[iv, q] = vi_r[iv, m]
            svi_i[iv, q] = vi_i[iv, m]
    # uniform circle: bay-0 shapes by slot, (n_k, period, n_blk); twiddles e^{2 pi i k / N};
    # per wheel node the row cos / sin(2 pi p b / N) of its bay b for p = 0 .. N // 2 only
    # (the rows of p and N - p are conjugate: the sums over p are folded onto the half)
    n_kc = n_k if cyclic else 0
    op_r = np.zeros((n_kc, period, n_blk))
    op_i = np.zeros((n_kc, period, n_blk))
    ip_r = np.zeros((n_kc, period, n_blk))
    ip_i = np.zeros((n_kc, period, n_blk))
    if cyclic:
        for p in range(n_blk):
            for m in range(blk_start[p], blk_start[p + 1]):
                k = m - blk_start[p]
                for lo in range(period):
                    op_r[k, lo, p] = out_r[lo, m]
                    op_i[k, lo, p] = out_i[lo, m]
                    ip_r[k, lo, p] = in_r[lo, m]
                    ip_i[k, lo, p] = in_i[lo, m]
    n_h = n_blk // 2 + 1
    n_fold = (n_blk - 1) // 2   # pairs (p, N - p), 1 <= p <= n_fold
    tw_r = np.empty(n_blk)
    tw_i = np.empty(n_blk)
    for k in range(n_blk):
        tw_r[k] = np.cos(2.0 * np.pi * k / n_blk)
        tw_i[k] = np.sin(2.0 * np.pi * k / n_blk)
    rc = np.empty((n_w, 2, n_h))
    rs = np.empty((n_w, 2, n_h))
    u_r = np.empty((period, n_blk))   # rail displacement by wavenumber (local DOF, p)
    u_i = np.empty((period, n_blk))
    fa = np.empty((period, n_h))      # folded: Re u_p + Re u_{N-p}, Im u_p - Im u_{N-p}
    fb = np.empty((period, n_h))
    f_r = np.empty((period, n_blk))   # contact forces by wavenumber
    f_i = np.empty((period, n_blk))
    # 4 x 4 blocks of the one-step flexibility between the elements under wheels j and k
    gblk = np.empty((n_w, n_w, 4, 4))
    elem = np.full(n_w, -1, dtype=np.int64)
    moved = np.zeros(n_w, dtype=np.bool_)
    one_bay = np.zeros(n_w, dtype=np.bool_)   # both nodes of the element in one bay
    loc = np.empty((n_w, 4), dtype=np.int64)  # DOF within its bay (period block)
    base = np.empty((n_w, 4), dtype=np.int64)  # first DOF of that bay
    c = np.empty(n_w)
    for j in range(n_w):
        c[j] = dt * dt / (4.0 * mass[j])
    es_r = np.empty(n_e)
    es_i = np.empty(n_e)
    zs = np.empty(n_w)
    d0 = np.empty(n_w)
    hmat = np.empty((n_w, n_w))
    a = np.empty((n_x, n_x))
    rhs = np.empty(n_x)
    f_new = np.empty(n_x)
    upd = np.empty(n_x)
    delta = np.empty(n_w)
    u0 = np.empty(n_v)
    v0 = np.empty(n_v)
    hv = np.empty((n_w, n_v))
    hs = np.empty((n_v, n_w))
    hsv = np.empty((n_v, n_w))
    dofs = np.empty((n_w, 4), dtype=np.int64)
    shp = np.empty((n_w, 4))
    p_ref = 1.0
    for j in range(n_w):
        p_ref = max(p_ref, abs(loads[j]))
    for s in range(1, n_steps + 1):
        # element under each wheel and its Hermite shape values
        for j in range(n_w):
            xm = x0[j] + s * step_x
            xm -= circumference * np.floor(xm / circumference)
            e = elem[j]
            if e >= 0 and node_x[e] <= xm:   # the wheel ran on: walk to its element
                while e + 1 < n_nodes and node_x[e + 1] <= xm:
                    e += 1
            else:  # first step, or back round the circle: bisection
                e = 0
                e_end = n_nodes
                while e_end - e > 1:
                    mid = (e + e_end) // 2
                    if node_x[mid] <= xm:
                        e = mid
                    else:
                        e_end = mid
            le = elem_len[e]
            xi = (xm - node_x[e]) / le
            if xi > 1.0:
                xi = 1.0
            moved[j] = e != elem[j]
            elem[j] = e
            if moved[j]:
                e2 = (e + 1) % n_nodes
                dofs[j, 0] = 2 * e
                dofs[j, 1] = 2 * e + 1
                dofs[j, 2] = 2 * e2
                dofs[j, 3] = 2 * e2 + 1
                for q in range(4):
                    loc[j, q] = dofs[j, q] % period
                    base[j, q] = dofs[j, q] - loc[j, q]
                one_bay[j] = base[j, 2] == base[j, 0]
                if cyclic:
                    for nd in range(2):
                        bay = base[j, 2 * nd] // period
                        idx = 0
                        for p in range(n_h):
                            rc[j, nd, p] = tw_r[idx]
                            rs[j, nd, p] = tw_i[idx]
                            idx += bay
                            if idx >= n_blk:
                                idx -= n_blk
            xi2 = xi * xi
            xi3 = xi2 * xi
            shp[j, 0] = 1.0 - 3.0 * xi2 + 2.0 * xi3
            shp[j, 1] = le * (xi - 2.0 * xi2 + xi3)
            shp[j, 2] = 3.0 * xi2 - 2.0 * xi3
            shp[j, 3] = le * (xi3 - xi2)
        # free trapezoidal predictor of the track modes (the end-of-step force left out)
        for m in range(n_e):
            er = et_r[m]
            ei = et_i[m]
            es_r[m] = sr_r[m] * er - sr_i[m] * ei + sh_r[m] * bb_r[m] - sh_i[m] * bb_i[m]
            es_i[m] = sr_r[m] * ei + sr_i[m] * er + sh_r[m] * bb_i[m] + sh_i[m] * bb_r[m]
        # flexibility blocks of the wheels that entered another element (rows and columns)
        for j in range(n_w):
            if not moved[j]:
                continue
            for k in range(n_w):
                for q in range(4):
                    for r in range(4):
                        cb = dofs[k, r] - base[j, q]
                        if cb < 0:
                            cb += n_dof
                        gblk[j, k, q, r] = grows[loc[j, q], cb]
                        cb = dofs[j, q] - base[k, r]
                        if cb < 0:
                            cb += n_dof
                        gblk[k, j, r, q] = grows[loc[k, r], cb]
        if cyclic:  # rail displacements by wavenumber, u_p = sum_k top_pk es_pk, folded
            for lo in range(period):
                ur = u_r[lo]
                ui = u_i[lo]
                for p in range(n_blk):
                    ur[p] = 0.0
                    ui[p] = 0.0
                for k in range(n_k):
                    o_r = op_r[k, lo]
                    o_i = op_i[k, lo]
                    for p in range(n_blk):
                        er = es_r[k * n_blk + p]
                        ei = es_i[k * n_blk + p]
                        ur[p] += o_r[p] * er - o_i[p] * ei
                        ui[p] += o_r[p] * ei + o_i[p] * er
                fa[lo, 0] = ur[0]
                fb[lo, 0] = 0.0
                for p in range(1, n_fold + 1):
                    fa[lo, p] = ur[p] + ur[n_blk - p]
                    fb[lo, p] = ui[p] - ui[n_blk - p]
                if n_h > n_fold + 1:  # even N: p = N / 2 pairs with itself
                    fa[lo, n_h - 1] = ur[n_h - 1]
                    fb[lo, n_h - 1] = 0.0
        # compression at the end of the step: delta = d0 - H F
        for j in range(n_w):
            zs[j] = z[j] + dt * zd[j] + c[j] * (2.0 * loads[j] - force[j])
            w = 0.0
            if cyclic and one_bay[j]:  # one twiddle row for the 4 DOFs of the element
                lo = loc[j, 0]
                a0 = 0.0
                a1 = 0.0
                a2 = 0.0
                a3 = 0.0
                for p in range(n_h):
                    cr = rc[j, 0, p]
                    sn = rs[j, 0, p]
                    a0 += cr * fa[lo, p] - sn * fb[lo, p]
                    a1 += cr * fa[lo + 1, p] - sn * fb[lo + 1, p]
                    a2 += cr * fa[lo + 2, p] - sn * fb[lo + 2, p]
                    a3 += cr * fa[lo + 3, p] - sn * fb[lo + 3, p]
                w = shp[j, 0] * a0 + shp[j, 1] * a1 + shp[j, 2] * a2 + shp[j, 3] * a3
            elif cyclic:  # the element ends on the first node of the next bay
                for nd in range(2):
                    lo = loc[j, 2 * nd]
                    a0 = 0.0
                    a1 = 0.0
                    for p in range(n_h):
                        cr = rc[j, nd, p]
                        sn = rs[j, nd, p]
                        a0 += cr * fa[lo, p] - sn * fb[lo, p]
                        a1 += cr * fa[lo + 1, p] - sn * fb[lo + 1, p]
                    w += shp[j, 2 * nd] * a0 + shp[j, 2 * nd + 1] * a1
            else:
                for q in range(4):
                    dof = dofs[j, q]
                    acc = 0.0
                    for m in range(n):
                        acc += out_r[dof, m] * es_r[m] - out_i[dof, m] * es_i[m]
                    w += shp[j, q] * acc
            d0[j] = zs[j] - w + rough[s, j]
            for k in range(n_w):
                g = 0.0
                for q in range(4):
                    gq = 0.0
                    for r in range(4):
                        gq += shp[k, r] * gblk[j, k, q, r]
                    g += shp[j, q] * gq
                hmat[j, k] = g
            hmat[j, j] += c[j]
        # voided sleepers: predicted displacement and velocity, couplings with the wheels
        for iv in range(n_v):
            acc = 0.0
            acv = 0.0
            for m in range(n_e):
                acc += svs_r[iv, m] * es_r[m] - svs_i[iv, m] * es_i[m]
                acv += svv_r[iv, m] * es_r[m] - svv_i[iv, m] * es_i[m]
            u0[iv] = acc
            v0[iv] = acv
            for j in range(n_w):
                g = 0.0
                gs = 0.0
                gv = 0.0
                for q in range(4):
                    g += shp[j, q] * g_rs[dofs[j, q], iv]
                    gs += shp[j, q] * g_sr[iv, dofs[j, q]]
                    gv += shp[j, q] * gv_sr[iv, dofs[j, q]]
                hv[j, iv] = g
                hs[iv, j] = gs
                hsv[iv, j] = gv
        # contact forces: linear (I + kh H) F = kh d0; Hertz by Newton from the last force;
        # the voided sleepers' forces are unknowns of the same Newton system
        n_iter = 1 if (law == 0 and n_v == 0) else NEWTON_MAX
        for j in range(n_w):
            f_new[j] = 0.0 if law == 0 else force[j]
        for iv in range(n_v):
            f_new[n_w + iv] = vforce[iv]
        for it in range(n_iter):
            for i in range(n_w):
                sd = d0[i]
                for j in range(n_w):
                    sd -= hmat[i, j] * f_new[j]
                for iv in range(n_v):
                    sd -= hv[i, iv] * f_new[n_w + iv]
                delta[i] = sd
            for i in range(n_w):
                if law == 0:
                    fd = kh[i] * delta[i]
                    dfd = kh[i]
                elif delta[i] > 0.0:
                    root = np.sqrt(delta[i])
                    fd = ch[i] * delta[i] * root
                    dfd = 1.5 * ch[i] * root
                else:
                    fd = 0.0
                    dfd = 0.0
                rhs[i] = fd - f_new[i]
                for j in range(n_w):
                    a[i, j] = dfd * hmat[i, j]
                for iv in range(n_v):
                    a[i, n_w + iv] = dfd * hv[i, iv]
                a[i, i] += 1.0
            for iv in range(n_v):
                gf = gate[s, iv]
                u = u0[iv]
                v = v0[iv]
                for j in range(n_w):
                    u += hs[iv, j] * f_new[j]
                    v += hsv[iv, j] * f_new[j]
                for k in range(n_v):
                    u += g_ss[iv, k] * f_new[n_w + k]
                    v += gv_ss[iv, k] * f_new[n_w + k]
                act = keq * (u - gap[iv]) + ceq * v
                if u > gap[iv] and act > 0.0:  # on the ballast: linear less actual = keq gap
                    phi = keq * gap[iv]
                    pu = 0.0
                    pv = 0.0
                else:                          # hanging: the whole linear force is removed
                    phi = keq * u + ceq * v
                    pu = keq
                    pv = ceq
                row = n_w + iv
                rhs[row] = gf * phi - f_new[row]
                for j in range(n_w):
                    a[row, j] = -gf * (pu * hs[iv, j] + pv * hsv[iv, j])
                for k in range(n_v):
                    a[row, n_w + k] = -gf * (pu * g_ss[iv, k] + pv * gv_ss[iv, k])
                a[row, row] += 1.0
            # Gaussian elimination without pivoting: I + f' H is diagonally dominant (the
            # voided-sleeper rows too: their one-step self-flexibility is ~1e-2 of 1/keq)
            for k in range(n_x):
                for i in range(k + 1, n_x):
                    fac = a[i, k] / a[k, k]
                    for j in range(k, n_x):
                        a[i, j] -= fac * a[k, j]
                    rhs[i] -= fac * rhs[k]
            err = 0.0
            for i in range(n_x - 1, -1, -1):
                sd = rhs[i]
                for j in range(i + 1, n_x):
                    sd -= a[i, j] * upd[j]
                upd[i] = sd / a[i, i]
            for i in range(n_x):
                f_new[i] += upd[i]
                err = max(err, abs(upd[i]))
            if err <= NEWTON_TOL * p_ref:
                break
        if law != 0:
            for i in range(n_w):  # converged force is >= 0 up to rounding: clip the rounding
                f_new[i] = max(f_new[i], 0.0)
        # wheels (trapezoidal) and track modes with the end-of-step forces
        for j in range(n_w):
            zd[j] += dt / (2.0 * mass[j]) * (2.0 * loads[j] - force[j] - f_new[j])
            z[j] = zs[j] - c[j] * f_new[j]
            force[j] = f_new[j]
        if cyclic:  # forces by wavenumber, f_p = sum_dofs e^{-i theta_p b} f, on p <= N / 2
            for lo in range(period):
                for p in range(n_h):
                    f_r[lo, p] = 0.0
                    f_i[lo, p] = 0.0
            for j in range(n_w):
                if one_bay[j]:
                    lo = loc[j, 0]
                    w0 = shp[j, 0] * force[j]
                    w1 = shp[j, 1] * force[j]
                    w2 = shp[j, 2] * force[j]
                    w3 = shp[j, 3] * force[j]
                    for p in range(n_h):
                        cr = rc[j, 0, p]
                        sn = rs[j, 0, p]
                        f_r[lo, p] += w0 * cr
                        f_i[lo, p] -= w0 * sn
                        f_r[lo + 1, p] += w1 * cr
                        f_i[lo + 1, p] -= w1 * sn
                        f_r[lo + 2, p] += w2 * cr
                        f_i[lo + 2, p] -= w2 * sn
                        f_r[lo + 3, p] += w3 * cr
                        f_i[lo + 3, p] -= w3 * sn
                else:
                    for nd in range(2):
                        lo = loc[j, 2 * nd]
                        w0 = shp[j, 2 * nd] * force[j]
                        w1 = shp[j, 2 * nd + 1] * force[j]
                        for p in range(n_h):
                            cr = rc[j, nd, p]
                            sn = rs[j, nd, p]
                            f_r[lo, p] += w0 * cr
                            f_i[lo, p] -= w0 * sn
                            f_r[lo + 1, p] += w1 * cr
                            f_i[lo + 1, p] -= w1 * sn
            # f_{N-p} = conj(f_p) (real forces); then b = in_p^T f_p, slot by slot
            for lo in range(period):
                for p in range(1, n_fold + 1):
                    f_r[lo, n_blk - p] = f_r[lo, p]
                    f_i[lo, n_blk - p] = -f_i[lo, p]
            for k in range(n_k):
                o = k * n_blk
                for p in range(n_blk):
                    bb_r[o + p] = 0.0
                    bb_i[o + p] = 0.0
                for lo in range(period):
                    i_r = ip_r[k, lo]
                    i_i = ip_i[k, lo]
                    fr = f_r[lo]
                    fi = f_i[lo]
                    for p in range(n_blk):
                        bb_r[o + p] += i_r[p] * fr[p] - i_i[p] * fi[p]
                        bb_i[o + p] += i_r[p] * fi[p] + i_i[p] * fr[p]
        else:
            for m in range(n):
                bb_r[m] = 0.0
                bb_i[m] = 0.0
            for j in range(n_w):
                for q in range(4):
                    wgt = shp[j, q] * force[j]
                    dof = dofs[j, q]
                    for m in range(n):
                        bb_r[m] += wgt * in_r[dof, m]
                        bb_i[m] += wgt * in_i[dof, m]
        for iv in range(n_v):
            vforce[iv] = f_new[n_w + iv]
            for m in range(n_e):
                bb_r[m] += vforce[iv] * svi_r[iv, m]
                bb_i[m] += vforce[iv] * svi_i[iv, m]
        for m in range(n_e):
            et_r[m] = es_r[m] + sh_r[m] * bb_r[m] - sh_i[m] * bb_i[m]
            et_i[m] = es_i[m] + sh_r[m] * bb_i[m] + sh_i[m] * bb_r[m]
        if s % n_sub == 0:
            k = s // n_sub
            for m in range(n):
                eta_out_r[k, m] = et_r[slot[m]]
                eta_out_i[k, m] = et_i[slot[m]]
            for j in range(n_w):
                force_out[k, j] = force[j]
                rough_out[k, j] = rough[s, j]
            for iv in range(n_v):
                vforce_out[k, iv] = vforce[iv]
    for m in range(n):
        eta_r[m] = et_r[slot[m]]
        eta_i[m] = et_i[slot[m]]
        b_r[m] = bb_r[slot[m]]
        b_i[m] = bb_i[slot[m]]
    return 0


def contact_points_numpy(x, node_x, elem_len, circumference):
    """Rail DOFs (n, 4), Hermite shape values (n, 4) and slopes (n, 4) at positions ``x``.

    Same rule as the search inside :func:`step_loop`: element ``e`` starts at node ``e``, the
    last element ends on node 0; ``x`` is wrapped into [0, circumference).
    """
    n_nodes = node_x.size
    xm = np.mod(np.asarray(x, dtype=float), circumference)
    e = np.clip(np.searchsorted(node_x, xm, side="right") - 1, 0, n_nodes - 1)
    le = elem_len[e]
    xi = np.clip((xm - node_x[e]) / le, 0.0, 1.0)
    e2 = (e + 1) % n_nodes
    dofs = np.stack([2 * e, 2 * e + 1, 2 * e2, 2 * e2 + 1], axis=-1)
    xi2 = xi * xi
    xi3 = xi2 * xi
    shp = np.stack([1.0 - 3.0 * xi2 + 2.0 * xi3, le * (xi - 2.0 * xi2 + xi3),
                    3.0 * xi2 - 2.0 * xi3, le * (xi3 - xi2)], axis=-1)
    slope = np.stack([(-6.0 * xi + 6.0 * xi2) / le, 1.0 - 4.0 * xi + 3.0 * xi2,
                      (6.0 * xi - 6.0 * xi2) / le, 3.0 * xi2 - 2.0 * xi], axis=-1)
    return dofs, shp, slope


def _contact_numpy(law, d0, hmat, kh, ch, p_ref, f_start):
    """Contact forces with ``F = law(d0 - H F)`` (numpy; same iteration as the kernel).

    ``kh``, ``ch``: (n_w,) per-wheel contact constants.
    """
    n_w = d0.size
    if law == LINEAR:
        return np.linalg.solve(np.eye(n_w) + kh[:, None] * hmat, kh * d0)
    f = f_start.copy()
    for _ in range(NEWTON_MAX):
        delta = d0 - hmat @ f
        pos = delta > 0.0
        root = np.sqrt(np.where(pos, delta, 0.0))
        fd = np.where(pos, ch * delta * root, 0.0)
        dfd = np.where(pos, 1.5 * ch * root, 0.0)
        upd = np.linalg.solve(np.eye(n_w) + dfd[:, None] * hmat, fd - f)
        f += upd
        if np.max(np.abs(upd)) <= NEWTON_TOL * p_ref:
            break
    return np.maximum(f, 0.0)


def _contact_void_numpy(law, d0, hmat, hv, u0, v0, hs, hsv, g_ss, gv_ss, gate, gap, keq, ceq,
                        kh, ch, p_ref, x_start):
    """Contact and voided-sleeper forces by Newton (numpy; same iteration as the kernel)."""
    n_w = d0.size
    x = x_start.copy()
    eye = np.eye(x.size)
    for _ in range(NEWTON_MAX):
        f, fv = x[:n_w], x[n_w:]
        delta = d0 - hmat @ f - hv @ fv
        if law == LINEAR:
            fd, dfd = kh * delta, kh
        else:
            pos = delta > 0.0
            root = np.sqrt(np.where(pos, delta, 0.0))
            fd = np.where(pos, ch * delta * root, 0.0)
            dfd = np.where(pos, 1.5 * ch * root, 0.0)
        u = u0 + hs @ f + g_ss @ fv
        v = v0 + hsv @ f + gv_ss @ fv
        on = (u > gap) & (keq * (u - gap) + ceq * v > 0.0)
        phi = np.where(on, keq * gap, keq * u + ceq * v)
        pu = np.where(on, 0.0, keq)
        pv = np.where(on, 0.0, ceq)
        jac = np.block([[dfd[:, None] * hmat, dfd[:, None] * hv],
                        [-gate[:, None] * (pu[:, None] * hs + pv[:, None] * hsv),
                         -gate[:, None] * (pu[:, None] * g_ss + pv[:, None] * gv_ss)]])
        upd = np.linalg.solve(eye + jac, np.concatenate([fd - f, gate * phi - fv]))
        x = x + upd
        if np.max(np.abs(upd)) <= NEWTON_TOL * p_ref:
            break
    if law != LINEAR:
        x[:n_w] = np.maximum(x[:n_w], 0.0)
    return x


def step_loop_numpy(rr, ri, hr, hi, out_r, out_i, in_r, in_i, grows, blk_start, x0, step_x,
                    node_x, elem_len, circumference, rough, loads, mass, kh, ch, law, dt, n_sub,
                    eta_r, eta_i, b_r, b_i, z, zd, force, eta_out_r, eta_out_i, force_out,
                    rough_out, gate, gap, vs_r, vs_i, vv_r, vv_i, vi_r, vi_i, g_rs, g_sr, gv_sr,
                    g_ss, gv_ss, keq, ceq, vforce, vforce_out):
    """Numpy twin of :func:`step_loop`: same arguments, same maths, vectorised per step.

    Bay-0 shapes of a uniform circle are expanded to the whole circle first (a plain matrix
    of shapes, as the dense route; the kernel's sums by wavenumber are not repeated here).
    """
    R = rr + 1j * ri
    h = hr + 1j * hi
    out = out_r + 1j * out_i
    inp = in_r + 1j * in_i
    n_blk = blk_start.size - 1
    if n_blk > 1:
        p_of = np.repeat(np.arange(n_blk), np.diff(blk_start))   # wavenumber of each mode
        phase = np.exp(2j * np.pi * np.outer(np.arange(n_blk), p_of) / n_blk)  # (bay, mode)
        out = (phase[:, None, :] * out[None]).reshape(-1, out.shape[1])
        inp = (phase.conj()[:, None, :] * inp[None]).reshape(-1, inp.shape[1])
    eta = eta_r + 1j * eta_i
    b = b_r + 1j * b_i
    n_steps = rough.shape[0] - 1
    c = dt * dt / (4.0 * mass)  # (n_w,)
    p_ref = max(float(np.max(np.abs(loads))), 1.0)
    eye = np.eye(loads.size)
    period, n_dof = grows.shape
    n_w, n_v = loads.size, gap.size
    vs, vv, vi = vs_r + 1j * vs_i, vv_r + 1j * vv_i, vi_r + 1j * vi_i
    # contact points of all steps at once (the kernel finds them step by step, same rule)
    steps = np.arange(n_steps + 1, dtype=float)[:, None]
    dof_all, shp_all, _ = contact_points_numpy(x0[None, :] + steps * step_x, node_x,
                                               elem_len, circumference)
    for s in range(1, n_steps + 1):
        dof = dof_all[s]
        shp = shp_all[s]
        es = R * eta + h * b
        zs = z + dt * zd + c * (2.0 * loads - force)
        # one gather of the 4 n_w shape rows, then matrix-vector products (BLAS): about a
        # third of the per-step time of the element-wise einsum forms over the gathers
        w = np.einsum("ja,ja->j", shp, (out[dof.ravel()] @ es).real.reshape(dof.shape))
        d0 = zs - w + rough[s]
        ra = dof % period
        cb = np.mod(dof[None, None, :, :] - (dof - ra)[:, :, None, None], n_dof)
        hmat = np.einsum("jkb,kb->jk", np.einsum("ja,jakb->jkb", shp,
                                                 grows[ra[:, :, None, None], cb]),
                         shp) + c[None, :] * eye
        if n_v == 0:
            f_new = _contact_numpy(law, d0, hmat, kh, ch, p_ref, force)
        else:
            u0 = (vs * es).real.sum(axis=1)
            v0 = (vv * es).real.sum(axis=1)
            hv = np.einsum("ja,jal->jl", shp, g_rs[dof])
            hs = np.einsum("ja,lja->lj", shp, g_sr[:, dof])
            hsv = np.einsum("ja,lja->lj", shp, gv_sr[:, dof])
            start = np.concatenate([force if law != LINEAR else np.zeros_like(force), vforce])
            x = _contact_void_numpy(law, d0, hmat, hv, u0, v0, hs, hsv, g_ss, gv_ss, gate[s],
                                    gap, keq, ceq, kh, ch, p_ref, start)
            f_new = x[:n_w]
            vforce[:] = x[n_w:]
        zd += dt / (2.0 * mass) * (2.0 * loads - force - f_new)
        z[:] = zs - c * f_new
        force[:] = f_new
        b = (shp * force[:, None]).ravel() @ inp[dof.ravel()]
        if n_v:
            b = b + vforce @ vi
        eta = es + h * b
        if s % n_sub == 0:
            k = s // n_sub
            eta_out_r[k] = eta.real
            eta_out_i[k] = eta.imag
            force_out[k] = force
            rough_out[k] = rough[s]
            vforce_out[k] = vforce
    eta_r[:] = eta.real
    eta_i[:] = eta.imag
    b_r[:] = b.real
    b_i[:] = b.imag
    return 0
