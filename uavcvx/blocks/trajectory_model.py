"""The data of one SCA trajectory step ([23] eq. (28)), shared by its two assemblers.

:func:`model_data` computes everything the convex subproblem about the expansion point
``Q^r`` needs (the [23] bound's coefficients, the kept interference terms and their index
maps, the linearised collision rows) into a :class:`TrajectoryModelData`. The assemblers in
:data:`ASSEMBLERS` turn it into a program and solve it: ``"direct"`` (a Clarabel cone program,
:mod:`.trajectory_direct`) and ``"cvxpy"`` (the readable CVXPY reference,
:mod:`.trajectory_cvxpy`). Both pose the same program and return the new ``(qx, qy)``.

Internal units throughout (km relative to the users' centre, power over p_max, noise one).
Vectors are laid out as ``(j, k, n) -> (j K + k) N + n`` (MKN) and ``(j, n) -> j N + n`` (MN).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..derivatives import RateModel
from ..errors import OptionsError
from ..units import LOG2E

__all__ = ["POWER_FLOOR", "FEAS_MARGIN", "MODELS", "BOUNDS", "STAGED_BOUNDS", "TRAJECTORY_BOUNDS",
           "check_model", "check_bound", "bound_stages",
           "TrajectoryModelData", "kept_rows", "model_data", "pairs", "soc_interference"]

#: Normalised power below which a UAV is treated as silent inside the exponential-cone model
#: (log 0 is avoided); its interference is then below 1e-13 of the noise power.
POWER_FLOOR = 1e-15
#: Relative margin by which the blocks stay inside the speed and collision limits.
FEAS_MARGIN = 1e-6
#: How the SCA blocks pose their convex subproblem: "direct" (assembled as a Clarabel cone
#: program, :mod:`uavcvx.blocks.cone`) or "cvxpy" (the readable CVXPY reference model).
MODELS = ("direct", "cvxpy")


#: How the step bounds the interference term ``-log2(1 + I)`` of each kept link from below:
#: "exp" ([23]'s bound: ``-log(1 + sum_j exp(z_j))`` with ``z_j >= log(p_j g) - log(H^2 + S_j)``,
#: exponential cones) or "soc" (the same slacks, then the tangent of the concave log at
#: ``I^r``, ``-log(1 + I^r) - (I - I^r) / (1 + I^r)``, with ``I <= sum_j e_j`` and
#: ``e_j (H^2 + S_j) >= p_j g`` as rotated second-order cones). Both are tight at the expansion
#: point with the rate's gradient there; "soc" is below "exp" elsewhere and its program has no
#: exponential cones, so each step is cheaper at scale.
BOUNDS = ("exp", "soc")

#: Staged bounds: a ``trajectory_bound=`` that names a sequence of :data:`BOUNDS`. The run steps
#: with the first until the BCD's stopping rule fires, then goes on with the next (for at least
#: another stopping window), and stops when the rule fires on the last. "soc-exp": the cheap
#: "soc" steps for the long climb, [23]'s tighter "exp" steps to finish.
STAGED_BOUNDS = {"soc-exp": ("soc", "exp")}
#: Every value ``trajectory_bound=`` takes.
TRAJECTORY_BOUNDS = BOUNDS + tuple(STAGED_BOUNDS)


def check_bound(bound, staged=True):
    """Validate a ``trajectory_bound=`` option (``staged=False``: one step's bound, :data:`BOUNDS`)."""
    allowed = TRAJECTORY_BOUNDS if staged else BOUNDS
    if bound not in allowed:
        raise OptionsError(f"trajectory_bound: expected one of {', '.join(allowed)}, got {bound!r}")
    return bound


def bound_stages(bound):
    """The per-step bounds (:data:`BOUNDS`) a ``trajectory_bound=`` value runs through, in order."""
    return STAGED_BOUNDS.get(check_bound(bound), (bound,))


def check_model(model):
    """Validate a ``model=`` / ``trajectory_model=`` option."""
    if model not in MODELS:
        raise OptionsError(f"trajectory_model: expected one of {', '.join(MODELS)}, got {model!r}")
    return model


def pairs(m):
    """The UAV pairs ``(i, j)``, ``i < j``, in the order of the collision rows."""
    return [(i, j) for i in range(m) for j in range(i + 1, m)]


@dataclass(frozen=True)
class TrajectoryModelData:
    """One SCA trajectory step's program data (internal units; see the module docstring).

    Sizes and constants
        m, k, n : int; users (K, 2); h2 = (H/L)^2; max_step, d_min [km]; radius [km], the
        trust radius; objective : Objective
    Rate lower bounds ``R^lb = c0 - fs s + fx qx + fy qy - wt t`` (K rows)
        c0 (K,); fs, fx, fy (K, M N); wt (K, T), T the kept interference terms
    Expansion point
        qrx, qry (M N,); r2 (M N,) = ||q^r||^2 (M > 1)
    Interference (M > 1)
        zidx (Z,): the needed (j, k, n) links (flat MKN indices), each with ``slack`` and ``z``;
        k_idx (MKN,): the user of every flat link; jn (Z,): the (j, n) of each needed link;
        cz (M N,) = log(p g); terms (T,): the kept links (flat MKN; with held UAV-slots only
        those with a moving interferer, the others' interference a constant in ``c0``), tk (T,): their users;
        sels : list of M - 1 sparse (T, Z), the r-th interferer's ``z`` of each term (a zero
        row where that interferer is held); tile : sparse (MKN, M N), the (j, n) of each link;
        u_rows, u_idx : lists of M - 1 index arrays, the terms whose r-th interferer moves and
        the ``u`` of each (the exponentials of their log-sum-exp), u0 (T,) the ``u`` of each
        term's constant, u_term (U,) the term of every ``u``
    Held UAV-slots (``moving`` given to :func:`model_data`; None: every UAV-slot moves)
        moving (M N,) bool; zfix : list of M - 1 (T,), the r-th interferer's ``z`` where it is
        held (a constant; 0 where it moves); logc (T,): ``log(1 + sum of exp(zfix))`` over the
        held interferers, the constant inside each term's log-sum-exp (0.0 when none is held)
    Rows kept (every one when no UAV-slot is held; a constraint among held UAV-slots only is the
    expansion point's own, a constant, and is left out; :func:`kept_rows`)
        first (F,): the first slot (flat MN) of each closed path whose periodicity row is kept;
        steps (S,): the flat MN index of each kept step (n, n + 1) (speed, climb); own (O,): the
        moving UAV-slots (trust region, altitude and log-power boxes); held (MN - O,): the held
        ones (pinned); sep (P N',): the kept collision rows
    Collision (M > 1), linearised: ``gc + gx (dn qx) + gy (dn qy) [+ gh (dn h)] >= (d_min (1 + margin))^2``
        dn : sparse (P N, M N), differences of the pairs; gx, gy, gc (P N,)
    Variable altitude (3-D; [23]'s bound with d^2 = h^2 + ||q - w||^2, exact for free space)
        hr (M N,): the expansion point's altitudes [km] (None at a fixed altitude); the
        epigraph ``s >= qx^2 + qy^2 + h^2``, h2 = 0, and ``r2`` includes ``hr^2``; gh (P N,);
        h_min, h_max, max_climb [km]
    Interference bound
        bound : "exp" or "soc" (:data:`BOUNDS`)
    Joint step (:class:`~uavcvx.blocks.joint.SCAJointBlock`; None for the trajectory step)
        joint : :class:`~uavcvx.blocks.joint.JointPowerData`, the log-power variable's data
    Full step (:class:`~uavcvx.blocks.joint_schedule.SCAFullBlock`; None otherwise)
        schedule : :class:`~uavcvx.blocks.joint_schedule.ScheduleStepData`, the schedule
        variable's data (then ``terms`` are every link and the rate bounds are built from it)
    """

    m: int
    k: int
    n: int
    users: np.ndarray
    h2: float
    max_step: float
    d_min: float
    radius: float
    objective: object
    c0: np.ndarray
    fs: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    qrx: np.ndarray
    qry: np.ndarray
    tile: sp.csr_matrix
    k_idx: np.ndarray
    dn: sp.csr_matrix
    zidx: np.ndarray = None
    jn: np.ndarray = None
    terms: np.ndarray = None
    tk: np.ndarray = None
    sels: list = None
    r2: np.ndarray = None
    cz: np.ndarray = None
    wt: np.ndarray = None
    gx: np.ndarray = None
    gy: np.ndarray = None
    gc: np.ndarray = None
    hr: np.ndarray = None
    gh: np.ndarray = None
    h_min: float = np.nan
    h_max: float = np.nan
    max_climb: float = np.nan
    bound: str = "exp"
    joint: object = None
    schedule: object = None
    u_rows: list = None
    u_idx: list = None
    u0: np.ndarray = None
    u_term: np.ndarray = None
    moving: np.ndarray = None
    zfix: list = None
    logc: object = 0.0
    first: np.ndarray = None
    steps: np.ndarray = None
    own: np.ndarray = None
    held: np.ndarray = None
    sep: np.ndarray = None

    @property
    def variable(self):
        """3-D positions (the altitude a variable)?"""
        return self.hr is not None


class Layout:
    """The index maps of one scenario size (M, K, N), computed once per block."""

    def __init__(self, m, k, n):
        self.m, self.k, self.n = m, k, n
        mkn = m * k * n
        rows = np.arange(mkn)
        j_idx, k_idx, n_idx = np.unravel_index(rows, (m, k, n))
        self.tile = sp.csr_matrix((np.ones(mkn), (rows, j_idx * n + n_idx)), shape=(mkn, m * n))
        self.k_idx = k_idx
        self.pairs = pairs(m)
        dmat = np.zeros((len(self.pairs), m))
        for r_, (i, j) in enumerate(self.pairs):
            dmat[r_, i], dmat[r_, j] = 1.0, -1.0
        self.dn = sp.kron(sp.csr_matrix(dmat), sp.eye(n), format="csr")

    def terms(self, active, moving=None):
        """Interference terms kept in the model: links (m, k, n) with ``active`` True.

        A link with zero schedule weight contributes exactly nothing to any user rate, so
        dropping it is exact. ``moving`` (M, N) bool, optional: the UAV-slots the step may move
        (:func:`model_data`); an interferer held elsewhere needs no slack of its own. Returns
        ``(terms, tk, zidx, sels, inter)`` (see :class:`TrajectoryModelData`), ``inter`` the
        flat (j, k, n) index (T,) of each term's r-th interferer, one array per r.
        """
        m, k, n = self.m, self.k, self.n
        terms = np.flatnonzero(np.asarray(active).ravel())          # (m, k, n) flat indices
        tm, tk, tn = np.unravel_index(terms, (m, k, n))
        need = np.zeros((m, k, n), dtype=bool)
        for j in range(m):
            others = tm != j
            need[j, tk[others], tn[others]] = True
        if moving is not None:
            need &= np.asarray(moving, dtype=bool)[:, None, :]
        zidx = np.flatnonzero(need.ravel())                           # needed (j, k, n)
        pos = -np.ones(m * k * n, dtype=int)
        pos[zidx] = np.arange(len(zidx))
        sels, inter = [], []
        for r in range(m - 1):
            # r-th interferer of term (m, k, n): j = r if r < m else r + 1
            jr = np.where(r < tm, r, r + 1)
            flat = np.ravel_multi_index((jr, tk, tn), (m, k, n))
            cols = pos[flat]
            rows = np.flatnonzero(cols >= 0)
            sels.append(sp.csr_matrix((np.ones(len(rows)), (rows, cols[rows])),
                                      shape=(len(terms), len(zidx))))
            inter.append(flat)
        return terms, tk, zidx, sels, inter


def kept_rows(m, n, moving=None, dn=None):
    """The rows a step keeps (:class:`TrajectoryModelData`'s ``first``, ``steps``, ``own``,
    ``held``, ``sep``) for ``moving`` (M N,) bool or None (every UAV-slot moves); ``dn`` the
    collision pairs' difference rows (M > 1)."""
    first = np.arange(m) * n
    steps = (np.arange(m)[:, None] * n + np.arange(n - 1)[None, :]).ravel()
    own = np.arange(m * n)
    sep = None if dn is None else np.arange(dn.shape[0])
    if moving is None:
        return dict(first=first, steps=steps, own=own, held=own[:0], sep=sep)
    mv = np.asarray(moving, dtype=bool).ravel()
    if dn is not None:  # a pair held both at a slot
        sep = np.flatnonzero(np.asarray(abs(dn) @ (~mv).astype(float)).ravel() < 2)
    return dict(first=first[mv[first] | mv[first + n - 1]], steps=steps[mv[steps] | mv[steps + 1]],
                own=np.flatnonzero(mv), held=np.flatnonzero(~mv), sep=sep)


def model_data(iu, layout, objective, qr, p, a, radius, bound="exp", moving=None):
    """The :class:`TrajectoryModelData` of the step about ``qr``.

    Parameters
    ----------
    iu : Internal (an inverse-square channel); layout : Layout of the scenario's size
    objective : Objective
    qr : ndarray (M, N, 2) [km, internal], the expansion point, or (M, N, 3) with the altitude
    p : ndarray (M, N) [normalised power]; a : ndarray (M, K, N), the schedule
    radius : float [km], the trust radius
    bound : "exp" or "soc", the interference bound (:data:`BOUNDS`)
    moving : ndarray (M, N) bool, optional: the UAV-slots the step may move; the others are
        held at the expansion point (:func:`~uavcvx.blocks.trajectory.check_moving`). The "exp"
        bound only. None: all move.
    """
    m, n = qr.shape[0], qr.shape[1]
    k = iu.users.shape[0]
    ref = RateModel(iu, qr, np.maximum(p, POWER_FLOOR), a)
    w = iu.users
    big = ref.s.sum(axis=0)
    var = qr.shape[-1] == 3
    # H^2 + d^2 (inverse-square channel); with a variable altitude h_j^2 + d^2
    den = (qr[:, None, :, 2] ** 2 + ref.u) if var else iu.h2 + ref.u
    dterm = LOG2E * ref.s / den / (1.0 + big)[None]       # A_kj (M, K, N)
    f = dterm * ref.a[None] / n                           # weight of u_jkn, (M, K, N)
    fk = np.transpose(f, (1, 0, 2)).reshape(k, m * n)
    ww = np.sum(w**2, axis=1)
    c0 = (np.sum(ref.a * LOG2E * np.log1p(big), axis=1) / n
          - np.einsum("mkn,mkn->k", f, ww[None, :, None] - (den if var else ref.u)))
    data = dict(m=m, k=k, n=n, users=w, h2=0.0 if var else iu.h2, max_step=iu.max_step, d_min=iu.d_min,
                radius=float(radius), objective=objective, c0=c0, fs=fk, fx=2.0 * fk * w[:, :1],
                fy=2.0 * fk * w[:, 1:], qrx=qr[:, :, 0].ravel(), qry=qr[:, :, 1].ravel(),
                tile=layout.tile, k_idx=layout.k_idx, dn=layout.dn, bound=check_bound(bound, staged=False))
    if var:
        data.update(hr=qr[:, :, 2].ravel(), h_min=iu.h_min, h_max=iu.h_max, max_climb=iu.max_climb)
    if moving is not None:
        if bound != "exp":
            raise OptionsError(f"a step with held UAV-slots takes the exp bound, got {bound!r}")
        moving = np.asarray(moving, dtype=bool).reshape(m, n)
        data["moving"] = moving.ravel()
    data.update(kept_rows(m, n, moving, layout.dn if m > 1 else None))
    if m > 1:
        terms, tk, zidx, sels, inter = layout.terms(a > 0, moving)
        if moving is not None:
            zc = (np.log(np.maximum(p, POWER_FLOOR) * iu.gain)[:, None, :] - np.log(den)).ravel()  # (M K N,)
            terms, tk, sels, inter = _drop_constant_terms(data, zc, moving, a, terms, tk, sels, inter)
        nt = len(terms)
        if moving is None:  # every interferer moves: M exponentials per term, term-major
            data.update(u_rows=[None] * (m - 1), u_idx=[np.arange(nt) * m + r for r in range(m - 1)],
                        u0=np.arange(nt) * m + m - 1, u_term=np.repeat(np.arange(nt), m))
        else:
            held = [~moving.ravel()[(f // (k * n)) * n + f % n] for f in inter]
            zfix = [np.where(hd, zc[f], 0.0) for hd, f in zip(held, inter)]
            extra = sum(np.where(hd, np.exp(zf), 0.0) for hd, zf in zip(held, zfix))
            # u of term t: its moving interferers' in the order of r, then its constant's
            count = 1 + sum((~hd).astype(int) for hd in held)
            start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(int)
            slot = np.zeros(nt, dtype=int)
            u_rows, u_idx = [], []
            for hd in held:
                rows = np.flatnonzero(~hd)
                u_rows.append(rows)
                u_idx.append(start[rows] + slot[rows])
                slot[rows] += 1
            data.update(u_rows=u_rows, u_idx=u_idx, u0=start + slot, u_term=np.repeat(np.arange(nt), count),
                        zfix=zfix, logc=np.log1p(extra))
        wt = np.zeros((k, len(terms)))
        wt[tk, np.arange(len(terms))] = a.ravel()[terms] * (LOG2E / n)
        gx, gy, gh, gc = [], [], [], []
        for (i, j) in layout.pairs:
            dd = qr[i] - qr[j]
            gx.append(2 * dd[:, 0])
            gy.append(2 * dd[:, 1])
            gh.append(2 * dd[:, -1])
            gc.append(-np.sum(dd**2, axis=1))
        if var:
            data["gh"] = np.concatenate(gh)
        data.update(zidx=zidx, jn=(zidx // (k * n)) * n + zidx % n, terms=terms, tk=tk, sels=sels,
                    r2=np.sum(qr**2, axis=-1).ravel(), cz=np.log(np.maximum(p, POWER_FLOOR) * iu.gain).ravel(),
                    wt=wt, gx=np.concatenate(gx), gy=np.concatenate(gy), gc=np.concatenate(gc))
    return TrajectoryModelData(**data)


def _drop_constant_terms(data, zc, moving, a, terms, tk, sels, inter):
    """Leave out the kept links whose every interferer is held (``moving`` (M, N) bool): their
    interference term ``-wt log(1 + I)`` is the expansion point's, a constant, and goes into
    ``data["c0"]`` (K,). ``zc`` (M K N,): ``log(p g) - log(H^2 + d^2)`` of every link at the
    expansion point. Returns ``(terms, tk, sels, inter)`` for the links left."""
    m, k, n = a.shape
    mv = moving.ravel()
    live = np.zeros(len(terms), dtype=bool)
    for f in inter:
        live |= mv[(f // (k * n)) * n + f % n]
    if live.all():
        return terms, tk, sels, inter
    dead = ~live
    interference = sum(np.exp(zc[f[dead]]) for f in inter)
    wt = a.ravel()[terms[dead]] * (LOG2E / n)
    data["c0"] = data["c0"] - np.bincount(tk[dead], weights=wt * np.log1p(interference), minlength=k)
    return terms[live], tk[live], [s[live] for s in sels], [f[live] for f in inter]


def soc_interference(V):
    """The "soc" bound's data: ``(c, we, const)``.

    c : ndarray (Z,), ``p_j g`` of each needed link (the right side of ``e (H^2 + S) >= c``)
    we : sparse (K, Z), the weight of each ``e`` in the rate bounds (entered with a minus sign)
    const : ndarray (K,), added to ``c0``: ``-sum_t wt (log(1 + I^r_t) - I^r_t / (1 + I^r_t))``

    ``I^r_t`` is the interference of kept link t at the expansion point, so the bound
    ``-wt (log(1 + I^r) + (sum_j e_j - I^r) / (1 + I^r))`` equals ``-wt log(1 + I^r)`` there.
    """
    zi, jn = V.zidx, V.jn
    kz = V.k_idx[zi]
    d0 = (V.qrx[jn] - V.users[kz, 0]) ** 2 + (V.qry[jn] - V.users[kz, 1]) ** 2
    if V.variable:
        d0 = d0 + V.hr[jn] ** 2
    c = np.exp(V.cz[jn])
    sel = sum(V.sels)                       # (T, Z): the interferers of each kept link
    i0 = sel @ (c / (V.h2 + d0))            # (T,)
    we = sp.csr_matrix(V.wt / (1.0 + i0)[None, :]) @ sel
    const = -(V.wt @ (np.log1p(i0) - i0 / (1.0 + i0)))
    return c, sp.csr_matrix(we), const
