"""IPOPT's derivative functions for the non-convex blocks, assembled slot by slot.

The rates are sums over slots, ``R_k = (1/N) sum_n c_kn``, and slot ``n``'s contribution
``c_kn = sum_m a_mkn r_mkn`` depends only on that slot's variables: the positions of all UAVs
(``M dim``), their powers (``M``) and, in the full block, the schedule (``M K``). So CasADi
differentiates one slot's contribution (an ``SX`` function of a few hundred nodes: its value, its
Jacobian and the upper triangle of the Hessian of ``sum_k w_k c_kn``), maps the three functions
over the N slots (``casadi.Function.map``, evaluated serially), and the model puts the mapped
outputs into the problem's sparse Jacobian and Hessian by fixed index maps
(:func:`slot_nlp`). This is the same automatic differentiation as that of the whole NLP
expression (``derivatives="ad-whole"`` in :class:`~uavcvx.blocks.ipopt.IpoptModel`), with the
same values to rounding, but CasADi's symbolic work is done once for one slot instead of once for
the whole problem: at M = 3, K = 6, N = 180 the models build in hundredths of a second instead
of 1-2 s, and evaluate as fast.

:func:`assemble_nlp` builds IPOPT's objective gradient, constraint Jacobian and Lagrangian
Hessian (CasADi's ``grad_f``, ``jac_g`` and ``hess_lag`` options) from the rates, their Jacobian
and a weighted rate Hessian for every objective kind; the analytic form
(:mod:`uavcvx.blocks.ipopt_analytic`) uses it with its NumPy callbacks. The speed, periodicity,
climb, collision and schedule rows are small expressions differentiated by CasADi as a whole.

Shapes (scaled variables ``z = x / d``, nz of them; ``V_s`` a slot's variables):

* the slot's contribution ``c_n``: (K,); its Jacobian (K, V_s), dense; its weighted Hessian
  (V_s, V_s), upper triangle of its exact pattern (CasADi's);
* the rate Jacobian ``dR/dz``: (K, nz), dense over the rate variables, zero in the epigraph
  column and the lifted rate variables' (:func:`n_lifted`);
* the rate Hessian: (nz, nz), upper triangle, slot-block-diagonal (a slot's variables are
  contiguous in no ordering, but their global indices increase with the local ones, so each
  slot's upper triangle stays upper).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..units import LENGTH_SCALE

__all__ = ["slot_nlp", "assemble_nlp", "link_gains_sx", "link_rates_sx", "n_lifted", "LIFT_FLOOR"]

#: Lower bound [bps/Hz] of the lifted rate variables ``v_k`` (:func:`n_lifted`), which keeps
#: ``log v_k`` defined at every point IPOPT evaluates.
LIFT_FLOOR = 1e-9


def n_lifted(prob):
    """How many lifted rate variables the IPOPT form of ``prob`` appends to its variables: K
    for the log kind (pf), none otherwise.

    ``sum_k log R_k`` has the curvature term ``-grad R_k grad R_k^T / R_k^2`` in its Hessian,
    dense over all of user k's variables (every slot's positions, powers and schedule), so
    IPOPT would factorise K dense blocks. Posed with ``v_k <= R_k`` and the objective
    ``sum_k log v_k`` (the same optimum: each ``v_k`` rises to its ``R_k``), the Hessian of the
    Lagrangian is the rates' own slot-sparse one plus the diagonal ``1 / v_k^2``.
    """
    return prob.sc.n_users if prob.objective.kind == "log" and not prob.epi else 0


def link_gains_sx(prob, xs, ys, h, kk):
    """The links' received SNR per unit power, ``snr_scale * gain`` [1/W], as CasADi
    expressions: UAV positions ``xs``, ``ys`` (internal units, one per link), altitude ``h``
    [m] (per link, or a number) and the links' user indices ``kk`` (int array)."""
    import casadi as ca

    iu = prob.iu
    w = iu.users
    u = (xs - ca.DM(w[kk, 0])) ** 2 + (ys - ca.DM(w[kk, 1])) ** 2          # [km^2]
    return iu.snr_scale * prob.sc.channel.gain(h, u * LENGTH_SCALE**2)


def link_rates_sx(s_mat):
    """Rates [bps/Hz] of links with received SNRs ``s_mat`` (L, M), column j UAV j's links
    to L (user, slot) pairs: ``log2(D) - log2(D - s_j)`` with ``D = 1 + sum_m s_m``; shape
    (M L, 1), UAV-major."""
    import casadi as ca

    m = int(s_mat.shape[1])
    total = 1.0 + ca.sum2(s_mat)
    return ca.vertcat(*[(ca.log(total) - ca.log(total - s_mat[:, j])) for j in range(m)]) / np.log(2.0)


def _pieces(prob, d, sizes, gain_par):
    """Slot ``n``'s inputs in the order (positions or gains, powers, schedule):
    ``[(is_variable, offset, idx, scale)]``: the input is ``src[offset + idx[n]]`` with ``src``
    the scaled variables (``is_variable``) or the parameters, ``idx`` of shape (N, L); a
    variable's physical value is ``scale * z`` (``scale`` of shape (L,))."""
    sc = prob.sc
    m, k, n, dim = sc.n_uavs, sc.n_users, sc.n_slots, prob.dim
    n_a, n_q, _ = sizes
    slots = np.arange(n)[:, None]
    q_idx = ((np.arange(m)[:, None] * n + slots[:, :, None]) * dim + np.arange(dim)).reshape(n, m * dim)
    mk_idx = (np.arange(m * k)[None, :] * n + slots)   # (m, k, n) row-major, per slot (m, k)
    p_idx = np.arange(m)[None, :] * n + slots
    pieces = []
    if prob.use_q:
        pieces.append((True, 0, q_idx, d[q_idx[0]]))
    elif gain_par:
        pieces.append((False, n_a, mk_idx, None))
    else:
        pieces.append((False, n_a, q_idx, None))
    pieces.append((True, prob.nq, p_idx, d[prob.nq + p_idx[0]]) if prob.use_p else
                  (False, n_a + n_q, p_idx, None))
    a_at = prob.nq + prob.np_
    pieces.append((True, a_at, mk_idx, np.ones(m * k)) if prob.use_a else (False, 0, mk_idx, None))
    return pieces


def _slot_functions(prob, pieces, gain_par):
    """One slot's contribution ``c`` (K,), its Jacobian in the slot's variables and the
    upper triangle of the Hessian of ``w . c``, as CasADi functions of the slot's inputs
    (and ``w``, (K,))."""
    import casadi as ca

    sc = prob.sc
    m, k, dim = sc.n_uavs, sc.n_users, prob.dim
    syms = [ca.SX.sym(f"s{i}", idx.shape[1]) for i, (_, _, idx, _) in enumerate(pieces)]
    phys = [s * ca.DM(scale) if var else s for s, (var, _, _, scale) in zip(syms, pieces)]
    qg, pw, a = phys
    mm, kk = np.divmod(np.arange(m * k), k)

    def pick(vec, idx):  # entries of a column, as a column (a 1x1 one included)
        return ca.vec(vec[idx.tolist()])

    if gain_par:
        g = qg
    else:
        h = pick(qg, mm * dim + 2) * LENGTH_SCALE if dim == 3 else prob.iu.altitude
        g = link_gains_sx(prob, pick(qg, mm * dim), pick(qg, mm * dim + 1), h, kk)
    s_mat = ca.reshape(pick(pw, mm) * g, k, m)  # column j: UAV j's links to the K users
    c = ca.mtimes(ca.DM(np.tile(np.eye(k), (1, m))), a * link_rates_sx(s_mat))
    v = ca.vertcat(*[s for s, (var, _, _, _) in zip(syms, pieces) if var])
    w = ca.SX.sym("w", k)
    value = ca.Function("slot_rates", syms, [c])
    jac = ca.Function("slot_rate_jac", syms, [ca.jacobian(c, v)])
    hess = ca.Function("slot_rate_hess", syms + [w], [ca.triu(ca.hessian(ca.dot(w, c), v)[0])])
    return value, jac, hess


def slot_nlp(prob, d, sizes, z_sx, par_sx, geo, gain_par):
    """The NLP of ``prob`` for ``casadi.nlpsol`` with the slot-wise automatic derivatives.

    ``z_sx``, ``par_sx``: the SX symbols of the scaled variables and the parameters that the
    geometric (and schedule) rows ``geo`` (a list of SX expressions) are written in; ``sizes``
    and ``gain_par`` as in :class:`~uavcvx.blocks.ipopt.IpoptModel`.

    Returns ``(nlp, options, rates_fn, lbg, ubg, keep)`` as
    :func:`~uavcvx.blocks.ipopt_analytic.analytic_nlp` does.
    """
    import casadi as ca

    n = prob.sc.n_slots
    nz, npar = int(z_sx.shape[0]), int(par_sx.shape[0])  # with the lifted variables
    pieces = _pieces(prob, d, sizes, gain_par)
    value, jac_fn, hess_fn = _slot_functions(prob, pieces, gain_par)
    z, par = ca.MX.sym("z", nz), ca.MX.sym("par", npar)
    ins = [ca.reshape((z if var else par)[(off + idx.ravel()).tolist()], idx.shape[1], n)
           for var, off, idx, _ in pieces]
    rates = ca.sum2(value.map(n)(*ins)) / n
    # the slots' variables' global indices, (N, V_s), increasing along each row
    vidx = np.hstack([off + idx for var, off, idx, _ in pieces if var])
    nv = vidx.shape[1]
    cols = sp.csr_matrix((np.full(vidx.size, 1.0 / n), (np.arange(vidx.size), vidx.ravel())),
                         shape=(vidx.size, nz))
    jac = ca.mtimes(jac_fn.map(n)(*ins), ca.DM(cols))  # (K, nz)
    r, c = hess_fn.sparsity_out(0).get_triplet()
    r, c = vidx[:, r].ravel(), vidx[:, c].ravel()   # slot-major, as the mapped nonzeros
    csc = sp.csc_matrix((np.arange(1, r.size + 1, dtype=float), (r, c)), shape=(nz, nz))
    csc.sort_indices()
    order = (csc.data.astype(int) - 1).tolist()
    pattern = ca.Sparsity(nz, nz, csc.indptr.tolist(), csc.indices.tolist())
    hess_map = hess_fn.map(n)

    def hess(w):  # upper triangle of the Hessian of w . R in z, (nz, nz)
        return ca.MX(pattern, ca.vec(hess_map(*ins, w / n).nz[order]))

    nlp, options, lbg, ubg = assemble_nlp(prob, z_sx, par_sx, geo, z, par, rates, jac, hess)
    return nlp, options, ca.Function("rates", [z, par], [rates]), lbg, ubg, (value, jac_fn, hess_fn, nv)


def assemble_nlp(prob, z_sx, par_sx, geo, z, par, rates, jac, hess):
    """IPOPT's problem and derivative functions from the rates.

    ``z``, ``par``: the MX symbols of the scaled variables (the problem's, then the
    :func:`n_lifted` rate variables) and the parameters; ``rates`` (K, 1),
    ``jac`` (K, nz) MX expressions in them; ``hess(w)`` the upper triangle of the Hessian of
    ``w . R`` in z, (nz, nz), for an MX weight ``w`` (K, 1). ``geo``: the other rows as SX
    expressions in ``z_sx``, ``par_sx``.

    Returns ``(nlp, options, lbg, ubg)``: the nlpsol problem dict (MX), the nlpsol options that
    hand IPOPT the derivative functions, and the rate rows' bounds (lists of arrays; the other
    rows' bounds are the caller's).
    """
    import casadi as ca

    k, nz, npar = prob.sc.n_users, int(z.shape[0]), int(par.shape[0])
    lift = n_lifted(prob)
    geo_g = ca.vertcat(*geo) if geo else ca.SX(0, 1)
    lam_geo = ca.SX.sym("lam_geo", int(geo_g.shape[0]))
    geo_fn = ca.Function("geo", [z_sx, par_sx], [geo_g])
    geo_jac = ca.Function("geo_jac", [z_sx, par_sx], [ca.jacobian(geo_g, z_sx)])
    geo_hess = ca.Function("geo_hess", [z_sx, par_sx, lam_geo],
                           [ca.triu(ca.hessian(ca.dot(lam_geo, geo_g), z_sx)[0])])
    lam_f = ca.MX.sym("lam_f")
    n_rate = k if prob.epi or lift else 0
    lam_g = ca.MX.sym("lam_g", n_rate + int(geo_g.shape[0]))
    obj = prob.objective
    c = ca.DM(obj.scales(k))
    lbg, ubg = [], []
    if prob.epi:
        eta, f_rate = z[nz - 1], par[npar - 1]
        f = -eta
        grad = ca.MX(ca.DM(np.r_[np.zeros(nz - 1), -1.0]))
        last = ca.DM(sp.csr_matrix(([1.0], ([0], [nz - 1])), shape=(1, nz)))
        g_rate = [f_rate * (rates - c * eta)]
        j_rate = [f_rate * (jac - ca.mtimes(c, last))]
        h_obj = f_rate * hess(lam_g[:k])
        lbg, ubg = [np.zeros(k)], [np.full(k, np.inf)]
    elif lift:  # v_k <= R_k (k rows), objective -sum_k log v_k
        v, n0 = z[nz - k:], nz - k
        f = -ca.sum1(ca.log(v))
        grad = ca.vertcat(ca.MX(n0, 1), -1.0 / v)
        pick_v = ca.DM(sp.csr_matrix((np.ones(k), (np.arange(k), n0 + np.arange(k))), shape=(k, nz)))
        g_rate = [rates - v]
        j_rate = [jac - pick_v]
        h_obj = hess(lam_g[:k]) + lam_f * ca.diagcat(ca.MX(n0, n0), ca.diag(1.0 / v**2))
        lbg, ubg = [np.zeros(k)], [np.full(k, np.inf)]
    else:
        f = -ca.dot(c, rates)
        grad = -ca.mtimes(jac.T, c)
        h_obj = -lam_f * hess(c)
        g_rate, j_rate = [], []
    g = ca.vertcat(*(g_rate + [geo_fn(z, par)]))
    jg = ca.vertcat(*(j_rate + [geo_jac(z, par)]))
    hess_l = h_obj + geo_hess(z, par, lam_g[n_rate:])
    options = {
        # dense: CasADi's IPOPT interface reads the gradient's nonzeros as its full vector
        "grad_f": ca.Function("grad_f", [z, par], [f, ca.densify(grad)]),
        "jac_g": ca.Function("jac_g", [z, par], [g, jg]),
        "hess_lag": ca.Function("hess_lag", [z, par, lam_f, lam_g], [hess_l]),
        "calc_lam_p": False,  # would differentiate the derivative functions in the parameters
        "calc_lam_x": False, "calc_f": False, "calc_g": False,
    }
    return {"x": z, "p": par, "f": f, "g": g}, options, lbg, ubg
