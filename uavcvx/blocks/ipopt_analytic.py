"""The IPOPT model of the non-convex blocks with the project's analytic rate derivatives.

:class:`uavcvx.blocks.ipopt.IpoptModel` with ``derivatives="analytic"``: the same variables,
scaling, constraints and bounds as its automatic-differentiation form, but the rates ``R_k``,
their Jacobian and the Hessian of ``sum_k w_k R_k`` are evaluated in NumPy by
:class:`uavcvx.derivatives.RateModel` and handed to CasADi as callbacks, and IPOPT is given the
objective gradient, the constraint Jacobian and the Lagrangian Hessian as functions assembled
from them (CasADi's ``grad_f``, ``jac_g`` and ``hess_lag`` options), so CasADi never
differentiates the rates. The speed, periodicity, climb and collision constraints are quadratic
or linear expressions differentiated by CasADi, as in the other form.

Shapes (scaled variables ``z = x / d``, ``V = nq + np`` of them besides the epigraph variable):

* rate Jacobian ``dR/dz``: (K, V), dense (every rate depends on every slot's positions and
  powers through the schedule, which is a parameter);
* rate Hessian: upper triangle of the slot-block-diagonal pattern, the positions of all UAVs in
  one slot (``(M dim)^2`` per slot) and their powers (``M^2`` per slot). As in
  trust-constr's Hessian, the position-power cross terms of the joint block are left out, so
  there IPOPT's Hessian is not exact (the gradients are); the trajectory and power blocks get the
  exact Hessian. For ``pf`` the objective's curvature ``J' diag(1/R^2) J`` is added dense.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..derivatives import RateModel
from .ipopt_derivatives import assemble_nlp

__all__ = ["analytic_nlp"]


def _callback_class():
    import casadi as ca

    class _NumpyCallback(ca.Callback):
        """A CasADi function evaluated by ``fn`` in NumPy: dense vector inputs, outputs given as
        their nonzeros in CasADi's (column-major) order."""

        def __init__(self, name, ins, outs, fn, jacobian=None):
            ca.Callback.__init__(self)
            self._ins, self._outs, self._fn = ins, outs, fn
            self._jac = jacobian  # a callback of (inputs..., outputs...) -> d outputs / d inputs
            self.construct(name, {})

        def has_jacobian(self):
            return self._jac is not None

        def get_jacobian(self, name, inames, onames, opts):
            return self._jac

        def get_n_in(self):
            return len(self._ins)

        def get_n_out(self):
            return len(self._outs)

        def get_sparsity_in(self, i):
            return self._ins[i]

        def get_sparsity_out(self, i):
            return self._outs[i]

        def eval(self, arg):
            vals = self._fn(*[np.asarray(a.full(), dtype=float).ravel() for a in arg])
            return [ca.DM(s, np.asarray(v, dtype=float)) for s, v in zip(self._outs, vals)]

    return _NumpyCallback


class _RateEvaluator:
    """Rates and derivatives of a problem structure at ``(z, par)``, one RateModel per point.

    ``par`` is :meth:`IpoptModel.parameters`' vector: schedule (M*K*N), fixed positions
    (M*N*dim, internal units), fixed powers (M*N, units of P_max), rate scale.
    """

    def __init__(self, prob, d, sizes):
        import casadi as ca

        sc = prob.sc
        self.iu = prob.iu
        self.m, self.k, self.n, self.dim = sc.n_uavs, sc.n_users, sc.n_slots, prob.dim
        self.use_q, self.use_p, self.nq, self.np_ = prob.use_q, prob.use_p, prob.nq, prob.np_
        self.sizes = sizes
        self.dqp = np.asarray(d[:self.nq + self.np_], dtype=float)
        self._key = None
        self._rm = None
        # the Hessian's fixed pattern: per slot, all positions (and, apart, all powers)
        m, n, dim = self.m, self.n, self.dim
        rows, cols = [], []
        if self.use_q:
            nn, j, a, l_, b = np.meshgrid(np.arange(n), np.arange(m), np.arange(dim), np.arange(m),
                                          np.arange(dim), indexing="ij")
            rows.append(((j * n + nn) * dim + a).ravel())
            cols.append(((l_ * n + nn) * dim + b).ravel())
        if self.use_p:
            nn, j, l_ = np.meshgrid(np.arange(n), np.arange(m), np.arange(m), indexing="ij")
            rows.append(self.nq + (j * n + nn).ravel())
            cols.append(self.nq + (l_ * n + nn).ravel())
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        self._upper = np.flatnonzero(rows <= cols)  # which block entries are kept (triu)
        r, c = rows[self._upper], cols[self._upper]
        v = self.nq + self.np_
        csc = sp.csc_matrix((np.arange(1, r.size + 1, dtype=float), (r, c)), shape=(v, v))
        csc.sort_indices()
        self._order = csc.data.astype(int) - 1  # CasADi's nonzero order -> kept block entries
        self._hscale = (self.dqp[r] * self.dqp[c])[self._order]  # z = x / d
        self.hess_sparsity = ca.Sparsity(v, v, csc.indptr.tolist(), csc.indices.tolist())

    def model(self, z, par):
        key = (z.tobytes(), par.tobytes())
        if key != self._key:
            m, k, n, dim = self.m, self.k, self.n, self.dim
            n_a, n_q, n_p = self.sizes
            x = z[:self.nq + self.np_] * self.dqp
            q = x[:self.nq] if self.use_q else par[n_a:n_a + n_q]
            p = x[self.nq:] if self.use_p else par[n_a + n_q:n_a + n_q + n_p]
            self._rm = RateModel(self.iu, q.reshape(m, n, dim), p.reshape(m, n), par[:n_a].reshape(m, k, n))
            self._key = key
        return self._rm

    def rates(self, z, par):
        """``R_k`` [bps/Hz], shape (K,)."""
        return [self.model(z, par).user_rates()]

    def full_jacobian(self, z, par, _rates=None):
        """``dR/dz`` (K, nz) and ``dR/dpar`` (K, npar), dense, column-major nonzeros: the
        rates' derivatives in everything they depend on (CasADi asks for the parameter part
        when it assembles its own multiplier functions)."""
        rm = self.model(z, par)
        k = self.k
        n_a, n_q, n_p = self.sizes
        jz = np.zeros((k, z.size))
        jz[:, :self.nq + self.np_] = self._rate_jacobian(z, par)
        jp = np.zeros((k, par.size))
        # dR_k / d alpha_mkn = r_mkn / N (for user k only)
        r = rm.link_rates() / self.n                          # (M, K, N)
        cols = np.arange(n_a).reshape(self.m, k, self.n)
        jp[np.broadcast_to(np.arange(k)[None, :, None], cols.shape).ravel(), cols.ravel()] = r.ravel()
        if not self.use_q:
            jp[:, n_a:n_a + n_q] = rm.grad_q().reshape(k, -1)
        if not self.use_p:
            jp[:, n_a + n_q:n_a + n_q + n_p] = rm.grad_p().reshape(k, -1)
        return [jz.ravel(order="F"), jp.ravel(order="F")]

    def _rate_jacobian(self, z, par):
        """``dR_k/dz``, shape (K, V)."""
        rm = self.model(z, par)
        parts = ([rm.grad_q().reshape(self.k, -1)] if self.use_q else []) + \
                ([rm.grad_p().reshape(self.k, -1)] if self.use_p else [])
        return np.hstack(parts) * self.dqp

    def jacobian(self, z, par):
        """``dR_k/dz``, shape (K, V), as column-major nonzeros of the dense matrix."""
        return [self._rate_jacobian(z, par).ravel(order="F")]

    def hessian(self, z, par, w):
        """Upper triangle of the Hessian of ``sum_k w_k R_k`` in z, on :attr:`hess_sparsity`
        (the position-power cross terms left out)."""
        rm = self.model(z, par)
        vals = ([rm.hess_q_blocks(w).ravel()] if self.use_q else []) + \
               ([rm.hess_p_blocks(w).ravel()] if self.use_p else [])
        return [np.concatenate(vals)[self._upper][self._order] * self._hscale]


def analytic_nlp(prob, d, sizes, z_sx, par_sx, geo):
    """The NLP of ``prob`` for ``casadi.nlpsol`` with the analytic rate derivatives.

    ``z_sx``, ``par_sx``: the SX symbols of the scaled variables and the parameters that the
    geometric constraints ``geo`` (a list of SX expressions) are written in.

    Returns ``(nlp, options, rates_fn, lbg, ubg, keep)``: the nlpsol problem dict (MX), the
    nlpsol options that hand IPOPT the derivative functions, the rates as a function of
    (z, par), the rate rows' bounds (lists of arrays; the geometric rows' bounds are the
    caller's), and the callback objects, which must be kept alive as long as the solver.
    """
    import casadi as ca

    callback = _callback_class()
    ev = _RateEvaluator(prob, d, sizes)
    nz, npar = int(z_sx.shape[0]), int(par_sx.shape[0])  # with any lifted rate variables
    k, v = prob.sc.n_users, prob.nq + prob.np_
    vec = ca.Sparsity.dense
    full = callback("uavcvx_rates_full_jac", [vec(nz), vec(npar), vec(k)],
                    [ca.Sparsity.dense(k, nz), ca.Sparsity.dense(k, npar)], ev.full_jacobian)
    r_cb = callback("uavcvx_rates", [vec(nz), vec(npar)], [vec(k)], ev.rates, jacobian=full)
    j_cb = callback("uavcvx_rate_jac", [vec(nz), vec(npar)], [ca.Sparsity.dense(k, v)], ev.jacobian)
    h_cb = callback("uavcvx_rate_hess", [vec(nz), vec(npar), vec(k)], [ev.hess_sparsity], ev.hessian)

    z, par = ca.MX.sym("z", nz), ca.MX.sym("par", npar)
    rates = r_cb(z, par)
    jac = ca.horzcat(j_cb(z, par), ca.MX(k, nz - v)) if nz > v else j_cb(z, par)

    def hess(w):  # (V, V) -> (nz, nz): the epigraph or lifted variables enter no rate
        h = h_cb(z, par, w)
        return ca.diagcat(h, ca.MX(nz - v, nz - v)) if nz > v else h

    nlp, options, lbg, ubg = assemble_nlp(prob, z_sx, par_sx, geo, z, par, rates, jac, hess)
    rates_fn = ca.Function("rates", [z, par], [rates])
    # the callbacks must outlive the functions that call them: the caller keeps ``keep``
    keep = (r_cb, full, j_cb, h_cb, ev)
    return nlp, options, rates_fn, lbg, ubg, keep
