"""Finite-element model and modal decomposition of the circular track (pure functions).

Everything here depends on the track structure alone (no vehicle, speed or time step): it is
computed once per run, before the time stepping of :func:`railvib_ros.track.model.simulate`, which
composes it with the wheelsets. Kept apart from :mod:`railvib_ros.track.model` because it is a
self-contained piece of structural dynamics (matrices in, modes out) that one can check on its
own (the cyclic and the dense route agree to rounding, see test_track.py), and because the
simulation reads more clearly without 250 lines of assembly in between. The functions take a
:class:`railvib_ros.track.params.TrackParams` and read its attributes only (this module does
not import the track model, which imports it), and return arrays; nothing is cached or mutated.

Finite elements
---------------
* Both rails as one Euler-Bernoulli beam (``bending_stiffness`` EI, ``rail_mass`` m per metre,
  no rail damping), ``elements_per_bay`` Hermite beam elements per sleeper bay, ``n_bays`` bays
  closed into a **circle** (the last element ends on the first node: same displacement and
  rotation).
* At every sleeper: a rail pad (vertical ``pad_stiffness``, ``pad_damping`` between the rail
  node and the sleeper; ``pad_rotational_stiffness`` resisting the rail rotation about the
  transverse axis, the sleeper itself not rotating), the sleeper mass, and the **equivalent
  ballast + ground support** ``ballast_stiffness`` keq, ``ballast_damping`` ceq to a rigid base.
* DOFs (:func:`assemble`): rail node ``i`` has ``2i`` (w) and ``2i + 1`` (theta), the sleepers
  follow; displacements positive downward.

Modes
-----
Undamped modes up to ``mode_cutoff`` (3 kHz as in the paper: 147 modes for the reference
track) with the non-proportional damping kept as the full modal damping matrix
``D = Phi^T C Phi``. The first-order modal system
``d/dt [q, q'] = [[0, I], [-Omega^2, -D]] [q, q'] + [0, Phi^T f]`` is diagonalised once
(complex modes, :class:`ModalModel`), so that a time step costs O(n_modes x n_wheels). On a
uniformly spaced circle the modes are found per circumferential wavenumber (Bloch waves: 60
problems of 9 DOFs instead of one of 540; identical result, see :func:`modal_cyclic`);
otherwise from the whole model (:func:`modal_dense`).

Shape functions at the moving contact point
-------------------------------------------
The rail displacement under a wheel and the distribution of the contact force to the rail DOFs
use the Hermite shape functions of the element under the moving contact point
(:meth:`Mesh.contact_points`): this is what creates the sleeper-passing excitation at
``speed / sleeper_spacing``. Their evaluation lives in :mod:`railvib_ros.track._kernels`,
because the compiled step loop repeats it inline at every step (one compiled function).

Element-passing artefact
------------------------
The Hermite interpolation makes the rail under a moving load slightly stiffer at the nodes
than mid-element, a parametric excitation at ``speed / element length`` (166.7 Hz at 25 m/s
with the paper's 4 elements of 0.15 m). It coincides with the 4th sleeper-passing harmonic:
on the smooth track it raises the sleeper forces in the 160 Hz band by 5 dB with modes to
3 kHz (16 dB with all modes) against 8 elements per bay, where the band is converged. That is
still 54 dB below the unevenness response in that band, so totals are unaffected; use
``elements_per_bay=8`` when the smooth-track spectrum above ~120 Hz itself matters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from railvib_ros.track import _kernels

__all__ = ["Mesh", "ModalModel", "element_matrices", "assemble", "track_modes", "state_modes",
           "modal_dense", "bay_matrices", "modal_cyclic", "modal_model", "sleeper_forces"]


def element_matrices(ei, m, le):
    """Hermite (cubic) Euler-Bernoulli beam element: stiffness and consistent mass.

    Parameters
    ----------
    ei : float, N m^2
        Bending stiffness.
    m : float, kg/m
        Mass per length.
    le : float, m
        Element length.

    Returns
    -------
    k : (4, 4) N/m, N, N m (by DOF pair)
    mm : (4, 4) kg, kg m, kg m^2 (by DOF pair)
        Matrices over the DOFs (w1, th1, w2, th2): displacements in m, rotations in rad.
    """
    k = ei / le ** 3 * np.array([[12.0, 6 * le, -12.0, 6 * le],
                                 [6 * le, 4 * le ** 2, -6 * le, 2 * le ** 2],
                                 [-12.0, -6 * le, 12.0, -6 * le],
                                 [6 * le, 2 * le ** 2, -6 * le, 4 * le ** 2]])
    mm = m * le / 420.0 * np.array([[156.0, 22 * le, 54.0, -13 * le],
                                    [22 * le, 4 * le ** 2, 13 * le, -3 * le ** 2],
                                    [54.0, 13 * le, 156.0, -22 * le],
                                    [-13 * le, -3 * le ** 2, -22 * le, 4 * le ** 2]])
    return k, mm


@dataclass(frozen=True)
class Mesh:
    """Rail mesh of the circular track: where the nodes are, and what is under the wheel.

    Attributes
    ----------
    node_x : (n_nodes,) m
        Node positions on the circle (node 0 at x = 0, over sleeper 0).
    elem_len : (n_el,) m
        Element lengths; element ``e`` runs from node ``e`` to node ``e + 1`` and the last one
        ends on node 0 (``n_el = n_nodes``).
    n_nodes : int
    sleeper_nodes : (n_bays,) int
        Node over each sleeper.
    circumference : float, m
    """

    node_x: np.ndarray     # (n_nodes,) m
    elem_len: np.ndarray   # (n_el,) m
    n_nodes: int
    sleeper_nodes: np.ndarray  # (n_bays,)
    circumference: float

    def contact_points(self, x):
        """Rail DOFs and Hermite shape functions of the element under each contact point.

        The shape functions, evaluated where the wheel is, give the rail displacement under it
        and distribute its contact force to the rail DOFs; their variation as the wheel moves
        over sleepers and nodes is the parametric (sleeper-passing) excitation. The evaluation
        is in :func:`railvib_ros.track._kernels.contact_points_numpy`, the same rule the
        compiled step loop applies inline.

        Parameters
        ----------
        x : (n,) array_like, m
            Positions on the circle (wrapped into [0, circumference)).

        Returns
        -------
        dofs : (n, 4) int
            Rail DOF indices (w1, th1, w2, th2) of the element under each point.
        shape : (n, 4)
            Shape function values (1, m, 1, m).
        slope : (n, 4)
            Their derivatives along the rail (1/m, 1, 1/m, 1).
        """
        return _kernels.contact_points_numpy(x, self.node_x, self.elem_len, self.circumference)


def assemble(track):
    """Dense stiffness, mass and damping matrices of the whole circular track.

    DOFs: rail node ``i`` has ``2i`` (w, m) and ``2i + 1`` (theta, rad); sleeper ``k`` is DOF
    ``2 n_nodes + k`` (vertical, m). Positive downward.

    Parameters
    ----------
    track : TrackParams

    Returns
    -------
    K : (n_dof, n_dof) N/m
    M : (n_dof, n_dof) kg
    C : (n_dof, n_dof) N s/m
        (N m/rad, kg m^2, N m s/rad for the rotational DOFs.)
    mesh : Mesh
    """
    nb, epb = track.n_bays, track.elements_per_bay
    n_nodes = nb * epb
    elem_len = np.repeat(track.bays / epb, epb)
    node_x = np.concatenate([[0.0], np.cumsum(elem_len)[:-1]])
    ndof = 2 * n_nodes + nb
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    C = np.zeros((ndof, ndof))
    for e in range(n_nodes):
        ke, me = element_matrices(track.bending_stiffness, track.rail_mass, elem_len[e])
        e2 = (e + 1) % n_nodes  # circular: the last element ends on node 0
        idx = np.array([2 * e, 2 * e + 1, 2 * e2, 2 * e2 + 1])
        K[np.ix_(idx, idx)] += ke
        M[np.ix_(idx, idx)] += me
    sleeper_nodes = np.arange(nb) * epb
    for k, node in enumerate(sleeper_nodes):
        r, th, s = 2 * node, 2 * node + 1, 2 * n_nodes + k
        kp, cp = track.pad_stiffness, track.pad_damping
        K[r, r] += kp
        K[s, s] += kp
        K[r, s] -= kp
        K[s, r] -= kp
        C[r, r] += cp
        C[s, s] += cp
        C[r, s] -= cp
        C[s, r] -= cp
        K[th, th] += track.pad_rotational_stiffness
        K[s, s] += track.ballast_stiffness
        C[s, s] += track.ballast_damping
        M[s, s] += track.sleeper_mass
    mesh = Mesh(node_x, elem_len, n_nodes, sleeper_nodes, float(np.sum(elem_len)))
    return K, M, C, mesh


def track_modes(track, mode_cutoff=None):
    """Undamped modes of the circular track up to ``mode_cutoff``.

    Parameters
    ----------
    track : TrackParams
    mode_cutoff : float, Hz, optional
        Defaults to ``track.mode_cutoff``; ``math.inf`` keeps all modes.

    Returns
    -------
    freqs : (n_m,) Hz
    phi : (n_dof, n_m)
        Mass-normalised mode shapes (``phi^T M phi = I``).
    damping : (n_m, n_m) 1/s
        Full modal damping matrix ``phi^T C phi`` (not diagonal: the pads and the support
        damp the modes non-proportionally, and the coupling terms are kept).
    mesh : Mesh
    """
    K, M, C, mesh = assemble(track)
    fc = track.mode_cutoff if mode_cutoff is None else mode_cutoff
    if math.isinf(fc):
        w2, phi = scipy.linalg.eigh(K, M)
    else:
        w2, phi = scipy.linalg.eigh(K, M, subset_by_value=(-np.inf, (2 * np.pi * fc) ** 2))
    freqs = np.sqrt(np.maximum(w2, 0.0)) / (2 * np.pi)
    return freqs, phi, phi.T @ C @ phi, mesh


@dataclass(frozen=True)
class ModalModel:
    """Complex (damped, first-order) modal model of the truncated track.

    The state ``y = [q, q']`` of the undamped modal coordinates is ``y = Re(V w eta)`` over the
    kept complex modes (one of each conjugate pair, weight ``w`` = 2; real eigenvalues weight
    1), ``d eta / dt = lam eta + in^T f`` for physical forces ``f`` on the rail DOFs.

    Attributes
    ----------
    lam : (n,) complex, 1/s
        Eigenvalues of the damped first-order modal system.
    out_dof : (n_rail, n) complex
        Rail DOF displacements ``Re(out_dof @ eta)``, m (rad for the rotations).
    in_dof : (n_rail, n) complex
        ``d eta / dt`` contribution of the rail DOF forces ``f`` (N, N m): ``f @ in_dof``.
    init_d : (n_rail, n) complex
        ``eta`` of the static response to the rail DOF forces ``f``: ``f @ init_d``.
    init_v : (n_rail, n) complex
        ``eta`` of the modal velocity ``Omega^-2 Phi^T df/dt`` for force rates ``df/dt``
        (N/s): ``df/dt @ init_v``.
    sleeper_map : (n_bays, n) complex
        Ground force under each sleeper ``keq u + ceq u' = Re(sleeper_map @ eta)``, N.
    n_modes : int
        Undamped modes kept.
    mesh : Mesh
    period : int
        Rail DOFs per repeating block (all rail DOFs if the circle is not uniform).
    sleeper_out : (n_bays, n) complex
        Sleeper displacements ``Re(sleeper_out @ eta)``, m (velocities: ``lam`` times it).
    sleeper_in : (n_bays, n) complex
        ``d eta / dt`` contribution of a vertical force on each sleeper, like ``in_dof``
        (for a nonlinear support element: :class:`railvib_ros.track.defects.VoidedSleeper`).
    blk_start : (N + 1,) int or None
        Uniform circle of N bays: the modes of Bloch wavenumber p are columns
        ``blk_start[p]`` to ``blk_start[p + 1] - 1`` (their shape at bay b is
        ``e^{2 pi i p b / N}`` times that at bay 0). None for the dense route.
    """

    lam: np.ndarray          # (n,) complex eigenvalues, 1/s
    out_dof: np.ndarray      # (n_rail, n) rail DOF displacement = Re(out_dof @ eta)
    in_dof: np.ndarray       # (n_rail, n) d eta/dt contribution of a unit force at a DOF
    init_d: np.ndarray       # (n_rail, n) eta of the static response to a unit force
    init_v: np.ndarray       # (n_rail, n) eta of the modal velocity Omega^-2 Phi^T df/dt
    sleeper_map: np.ndarray  # (n_bays, n) ground force keq u + ceq u' = Re(map @ eta)
    n_modes: int             # undamped modes kept
    mesh: Mesh
    period: int              # rail DOFs per repeating block (all rail DOFs if not cyclic)
    sleeper_out: np.ndarray = None  # (n_bays, n) sleeper displacement = Re(map @ eta)
    sleeper_in: np.ndarray = None   # (n_bays, n) d eta/dt of a unit force on a sleeper
    blk_start: np.ndarray | None = None  # (N + 1,) first mode of each wavenumber (cyclic)


def state_modes(w2, dmat):
    """Eigen-decomposition of the first-order modal system ``[[0, I], [-diag(w2), -D]]``.

    Parameters
    ----------
    w2 : (n,) rad^2/s^2
        Squared undamped circular frequencies.
    dmat : (n, n) 1/s
        Modal damping matrix (real, or Hermitian for one Bloch wavenumber).

    Returns
    -------
    lam : (2n,) complex, 1/s
        Eigenvalues.
    vec, left : (2n, 2n) complex
        Right eigenvectors V (columns) and ``V^-1``.
    """
    n = w2.size
    a_mat = np.zeros((2 * n, 2 * n), dtype=np.result_type(dmat, float))
    a_mat[:n, n:] = np.eye(n)
    a_mat[n:, :n] = -np.diag(w2)
    a_mat[n:, n:] = -dmat
    lam, vec = scipy.linalg.eig(a_mat, overwrite_a=True, check_finite=False)
    left = scipy.linalg.inv(vec, check_finite=False)
    return lam, vec, left


def modal_dense(track):
    """Modal model from the whole finite-element model (any spacing).

    Parameters
    ----------
    track : TrackParams

    Returns
    -------
    ModalModel
    """
    freqs, phi, dmat, mesh = track_modes(track)
    n_m = freqs.size
    w2 = (2 * np.pi * freqs) ** 2
    lam, vec, left = state_modes(w2, dmat)
    keep = lam.imag >= 0.0  # real eigenvalues: real vectors, weight 1
    weight = np.where(lam.imag[keep] > 0.0, 2.0, 1.0)
    n_rail = 2 * mesh.n_nodes
    phi_rail, phi_sl = phi[:n_rail], phi[n_rail:]
    v_top = vec[:n_m, keep] * weight
    v_bot = vec[n_m:, keep] * weight
    left = left[keep]
    sleeper_map = (track.ballast_stiffness * (phi_sl @ v_top)
                   + track.ballast_damping * (phi_sl @ v_bot))
    return ModalModel(
        lam=lam[keep], out_dof=phi_rail @ v_top, in_dof=phi_rail @ left[:, n_m:].T,
        init_d=phi_rail @ (left[:, :n_m] / w2).T, init_v=phi_rail @ (left[:, n_m:] / w2).T,
        sleeper_map=sleeper_map, n_modes=n_m, mesh=mesh, period=n_rail,
        sleeper_out=phi_sl @ v_top, sleeper_in=phi_sl @ left[:, n_m:].T)


def bay_matrices(track):
    """Bay blocks of the uniform circle: K0, M0, C0 (own DOFs) and K1, M1 (to the next bay).

    DOFs of a bay: (w, theta) of its ``elements_per_bay`` rail nodes (node 0 over the
    sleeper), then the sleeper. The last element ends on node 0 of the next bay. The damping
    (pad and support, both at the sleeper) has no coupling block.

    Parameters
    ----------
    track : TrackParams
        Uniform spacing: the bay length is ``track.bays[0]``.

    Returns
    -------
    k0, m0, c0 : (nd, nd) N/m, kg, N s/m
        ``nd = 2 elements_per_bay + 1`` DOFs (rotational entries in N m/rad, kg m^2, N m s/rad).
    k1, m1 : (nd, nd)
        Coupling of a bay's DOFs (rows) to the next bay's DOFs (columns), same units.
    """
    epb = track.elements_per_bay
    nd = 2 * epb + 1
    le = float(track.bays[0]) / epb
    ke, me = element_matrices(track.bending_stiffness, track.rail_mass, le)
    kx = np.zeros((nd + 2, nd + 2))  # own DOFs + (w, theta) of the next bay's node 0
    mx = np.zeros((nd + 2, nd + 2))
    for e in range(epb):
        idx = np.array([2 * e, 2 * e + 1, 2 * e + 2, 2 * e + 3])
        if e == epb - 1:
            idx[2:] = [nd, nd + 1]
        kx[np.ix_(idx, idx)] += ke
        mx[np.ix_(idx, idx)] += me
    blocks = []
    for x in (kx, mx):
        own = x[:nd, :nd].copy()
        own[:2, :2] += x[nd:, nd:]  # the next bay's node-0 terms, by translation, are ours
        couple = np.zeros((nd, nd))
        couple[:, :2] = x[:nd, nd:]
        blocks.append((own, couple))
    (k0, k1), (m0, m1) = blocks
    c0 = np.zeros((nd, nd))
    s, kp, cp = nd - 1, track.pad_stiffness, track.pad_damping
    k0[0, 0] += kp
    k0[s, s] += kp + track.ballast_stiffness
    k0[0, s] -= kp
    k0[s, 0] -= kp
    k0[1, 1] += track.pad_rotational_stiffness
    m0[s, s] += track.sleeper_mass
    c0[0, 0] += cp
    c0[s, s] += cp + track.ballast_damping
    c0[0, s] -= cp
    c0[s, 0] -= cp
    return k0, m0, c0, k1, m1


def modal_cyclic(track):
    """Modal model of a uniformly spaced circle by Bloch waves (rotational symmetry).

    With ``u_j = N^-1/2 sum_p e^{i theta_p j} u_p`` (bay j, ``theta_p = 2 pi p / N``) the
    block-circulant K, M, C become Hermitian ``X_p = X0 + X1 e^{i theta_p} + X1^T
    e^{-i theta_p}`` per wavenumber p. Each block's undamped modes below the cut-off are the
    same modes as those of the whole model (degenerate +-p pairs span the same space as the
    real cos/sin pairs), and C couples only modes of the same p, so the truncated damped problem
    splits exactly into one small problem per p. Same result as :func:`modal_dense` up to
    rounding (a test checks it), for a fraction of the cost.

    Parameters
    ----------
    track : TrackParams
        Uniform spacing (the bay length is ``track.bays[0]``).

    Returns
    -------
    ModalModel
        ``period`` = the rail DOFs of one bay.
    """
    nb, epb = track.n_bays, track.elements_per_bay
    nd = 2 * epb + 1
    k0, m0, c0, k1, m1 = bay_matrices(track)
    theta = 2 * np.pi * np.arange(nb) / nb
    ph = np.exp(1j * theta)[:, None, None]
    kp_ = k0 + k1 * ph + k1.T * ph.conj()
    mp_ = m0 + m1 * ph + m1.T * ph.conj()
    # generalised Hermitian eigenproblems, batched: M = L L^H, L^-1 K L^-H y = w2 y
    chol = np.linalg.cholesky(mp_)
    linv = np.linalg.inv(chol)
    w2_all, y = np.linalg.eigh(linv @ kp_ @ np.conj(np.swapaxes(linv, 1, 2)))
    psi_all = np.conj(np.swapaxes(linv, 1, 2)) @ y  # (nb, nd, nd), psi^H M psi = I
    wc2 = (2 * np.pi * track.mode_cutoff) ** 2
    j = np.arange(nb)
    outs, ins, ids, ivs, sls, lams, s_outs, s_ins = [], [], [], [], [], [], [], []
    n_modes = 0
    blk_start = np.zeros(nb + 1, dtype=np.int64)
    s = nd - 1
    for p in range(nb):
        sel = w2_all[p] <= wc2
        n_p = int(sel.sum())
        blk_start[p + 1] = blk_start[p]
        if n_p == 0:
            continue
        n_modes += n_p
        w2 = np.maximum(w2_all[p][sel], 0.0)
        psi = psi_all[p][:, sel]
        dmat = psi.conj().T @ c0 @ psi  # C is real and bay-local: C_p = C0
        lam, vec, left = state_modes(w2, dmat)
        # one of each conjugate pair over the whole circle: eigenvalue (p, lam) pairs with
        # (nb - p, conj lam); real eigenvalues pair p with nb - p (self-paired at 0, nb/2)
        self_paired = p == 0 or 2 * p == nb
        real = lam.imag == 0.0
        keep = (lam.imag > 0.0) | (real & (self_paired | (2 * p < nb)))
        weight = np.where(real[keep] & self_paired, 1.0, 2.0)
        top = psi @ vec[:n_p, keep] * weight      # (nd, n_k) bay displacement shapes
        bot = psi @ vec[n_p:, keep] * weight
        lk = left[keep]
        inp = (lk[:, n_p:] @ psi.conj().T).T      # (nd, n_k)
        ini_d = ((lk[:, :n_p] / w2) @ psi.conj().T).T
        ini_v = ((lk[:, n_p:] / w2) @ psi.conj().T).T
        e_out = np.exp(1j * theta[p] * j) / np.sqrt(nb)  # (nb,)
        e_in = e_out.conj()
        outs.append((e_out[:, None, None] * top[None, :2 * epb]).reshape(nb * 2 * epb, -1))
        ins.append((e_in[:, None, None] * inp[None, :2 * epb]).reshape(nb * 2 * epb, -1))
        ids.append((e_in[:, None, None] * ini_d[None, :2 * epb]).reshape(nb * 2 * epb, -1))
        ivs.append((e_in[:, None, None] * ini_v[None, :2 * epb]).reshape(nb * 2 * epb, -1))
        sls.append(e_out[:, None] * (track.ballast_stiffness * top[s]
                                     + track.ballast_damping * bot[s])[None, :])
        lams.append(lam[keep])
        s_outs.append(e_out[:, None] * top[s][None, :])
        s_ins.append(e_in[:, None] * inp[s][None, :])
        blk_start[p + 1] += int(np.count_nonzero(keep))
    elem_len = np.full(nb * epb, float(track.bays[0]) / epb)
    node_x = np.arange(nb * epb) * elem_len[0]
    mesh = Mesh(node_x, elem_len, nb * epb, np.arange(nb) * epb, track.circumference)
    return ModalModel(lam=np.concatenate(lams), out_dof=np.hstack(outs),
                      in_dof=np.hstack(ins), init_d=np.hstack(ids), init_v=np.hstack(ivs),
                      sleeper_map=np.hstack(sls), n_modes=n_modes, mesh=mesh,
                      period=2 * epb, blk_start=blk_start, sleeper_out=np.hstack(s_outs),
                      sleeper_in=np.hstack(s_ins))


def modal_model(track, modes="auto"):
    """Modal model by the cyclic (uniform spacing) or the dense route.

    Parameters
    ----------
    track : TrackParams
    modes : {"auto", "cyclic", "dense"}
        ``"auto"`` and ``"cyclic"`` take the cyclic route on a uniform circle (the caller
        refuses ``"cyclic"`` for a non-uniform one), ``"dense"`` always the whole model.

    Returns
    -------
    ModalModel
    """
    uniform = track.bay_lengths is None or np.ptp(track.bays) == 0.0
    if modes == "dense" or not uniform:
        return modal_dense(track)
    return modal_cyclic(track)


def sleeper_forces(model, eta_r, eta_i):
    """Ground force under every sleeper, ``Re(sleeper_map @ eta)`` per row of modal states, N.

    Parameters
    ----------
    model : ModalModel
    eta_r, eta_i : (n_t, n) float
        Real and imaginary parts of the modal coordinates, one row per time.

    Returns
    -------
    (n_t, n_bays) float
        On a uniform circle the map of mode m of wavenumber p at bay b is
        ``e^{2 pi i p b / N}`` times its bay-0 entry, so the modes of each p are summed with
        their bay-0 entries and one inverse FFT over p gives all bays: O(n + N log N) per row
        instead of the O(n N) of the matrix product (the dense route), equal to rounding.
    """
    smap = model.sleeper_map
    if model.blk_start is None:
        return eta_r @ smap.real.T - eta_i @ smap.imag.T
    blk = model.blk_start
    nb = blk.size - 1
    p_of = np.repeat(np.arange(nb), np.diff(blk))
    k_of = np.arange(p_of.size) - blk[p_of]
    groups = [np.flatnonzero(k_of == k) for k in range(int(k_of.max()) + 1)]
    g0 = smap[0]
    n_t = eta_r.shape[0]
    out = np.empty((n_t, nb))
    rows = max(1, 2 ** 16 // nb)  # rows per block: ~1 MB of complex temporaries
    for r0 in range(0, n_t, rows):
        er, ei = eta_r[r0:r0 + rows], eta_i[r0:r0 + rows]
        a = np.zeros((er.shape[0], nb), dtype=complex)
        for sel in groups:  # the k-th mode of every wavenumber that has one
            a[:, p_of[sel]] += (er[:, sel] + 1j * ei[:, sel]) * g0[sel]
        out[r0:r0 + rows] = nb * np.fft.ifft(a, axis=1).real
    return out
