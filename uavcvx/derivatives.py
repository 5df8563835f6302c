"""Exact user rates and their first and second derivatives, in internal scaled units.

Internal units (the README's "Internal units"): positions in km relative to the users' centre, power
normalised by p_max, noise normalised to one. With

    s_jkn = p_jn g(u_jkn),  u_jkn = ||q_jn - w_k||^2,   D_kn = 1 + sum_j s_jkn,   D_mkn = D_kn - s_mkn,

where ``g`` is the scenario's channel gain at full power over the noise (for free space
``G / (h2 + u)``; :meth:`Internal.link_gain`),

the link rate is ``r_mkn = log2 D_kn - log2 D_mkn`` and the user rate
``R_k = (1/N) sum_{m,n} alpha_mkn r_mkn``. Every rate depends on the positions and powers of
slot n only, so Hessians are block diagonal over slots: (2M x 2M) blocks for the trajectory,
(M x M) blocks for the power.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .errors import OptionsError
from .units import LENGTH_SCALE, LOG2E

__all__ = ["Internal", "RateModel", "blocks_to_sparse_q", "blocks_to_sparse_p"]


@dataclass(frozen=True)
class Internal:
    """Scaled constants of a scenario.

    Attributes
    ----------
    users : ndarray (K, 2) [km, relative to ``origin``]; origin : ndarray (2,) [m]
    channel : Channel, the scenario's channel (SI units)
    altitude : float [m], the fixed altitude (NaN when it is variable)
    variable : bool, whether the altitude is a variable; positions are then (M, N, 3)
    h_min, h_max, max_climb : float [km], the altitude range and the largest climb per slot
    snr_scale : float, p_max / noise [1/gain]: the received SNR per unit gain at full power
    gain, h2 : float, for an inverse-square channel ``beta / (H^2 + d^2)`` only: the reference
        SNR ``p_max beta / (noise L^2)`` and ``(H / L)^2`` in internal units (NaN otherwise;
        ``h2`` also NaN with a variable altitude)
    n_slots : int; max_step, d_min : float [km]
    """

    users: np.ndarray
    origin: np.ndarray
    channel: object
    altitude: float
    snr_scale: float
    gain: float
    h2: float
    n_slots: int
    max_step: float
    d_min: float
    variable: bool = False
    h_min: float = np.nan
    h_max: float = np.nan
    max_climb: float = np.nan

    @classmethod
    def of(cls, scenario):
        origin = scenario.centre.copy()
        ch = scenario.channel
        snr_scale = scenario.p_max / scenario.noise
        beta = ch.inverse_square
        var = scenario.variable_altitude
        gain = np.nan if beta is None else snr_scale * beta / LENGTH_SCALE**2
        h2 = np.nan if (beta is None or var) else (scenario.altitude / LENGTH_SCALE) ** 2
        return cls(users=(scenario.users - origin) / LENGTH_SCALE, origin=origin, channel=ch,
                   altitude=np.nan if var else float(scenario.altitude), snr_scale=snr_scale, gain=gain,
                   h2=h2, n_slots=scenario.n_slots, max_step=scenario.max_step / LENGTH_SCALE,
                   d_min=scenario.d_min / LENGTH_SCALE, variable=var, h_min=scenario.h_min / LENGTH_SCALE,
                   h_max=scenario.h_max / LENGTH_SCALE, max_climb=scenario.max_climb / LENGTH_SCALE)

    @property
    def dim(self):
        """Coordinates per position: 2 (fixed altitude) or 3 (x, y, h)."""
        return 3 if self.variable else 2

    def require_inverse_square(self, what):
        """Raise OptionsError unless the channel is ``beta / (H^2 + d^2)`` (what ``what`` needs)."""
        if self.channel.inverse_square is None:
            raise OptionsError(f"{what} needs the free-space channel beta0 / (H^2 + d^2); "
                               f"this scenario's channel is {self.channel.name!r}")

    def link_gain(self, u):
        """``(g, g_u, g_uu)`` at squared distances ``u`` [km^2] in internal units, at the fixed
        altitude: the received SNR at full power, and its derivatives in ``u`` (per km^2, km^4)."""
        if np.isfinite(self.gain):
            den = self.h2 + np.asarray(u)
            g = self.gain / den
            return g, -g / den, 2.0 * g / den**2
        c = self.snr_scale
        g, g_u, g_uu = self.channel.derivatives_u(self.altitude, np.asarray(u) * LENGTH_SCALE**2)
        return c * g, (c * LENGTH_SCALE**2) * g_u, (c * LENGTH_SCALE**4) * g_uu

    def link_gain_3d(self, u, h):
        """``(g, g_u, g_uu, g_h, g_hh, g_hu)`` in internal units at squared distances ``u``
        [km^2] and altitudes ``h`` [km] (broadcast)."""
        h = np.asarray(h, dtype=float)
        if np.isfinite(self.gain):
            den = h**2 + u
            g = self.gain / den
            return (g, -g / den, 2.0 * g / den**2, -2.0 * h * g / den, (8.0 * h**2 / den - 2.0) * g / den,
                    4.0 * h * g / den**2)
        c, L = self.snr_scale, LENGTH_SCALE
        d = self.channel.derivatives(h * L, np.asarray(u) * L**2)
        return (c * d.g, c * L**2 * d.g_u, c * L**4 * d.g_uu, c * L * d.g_h, c * L**2 * d.g_hh,
                c * L**3 * d.g_hu)

    def q_in(self, trajectory_m):
        """Trajectory [m] (M, N, 2), or positions (M, N, 3) with the altitude last -> internal units."""
        q = np.array(trajectory_m, dtype=float)
        q[..., :2] = (q[..., :2] - self.origin) / LENGTH_SCALE
        if q.shape[-1] == 3:
            q[..., 2] /= LENGTH_SCALE
        return q

    def q_out(self, q):
        """Internal trajectory (or positions) -> metres."""
        out = np.array(q, dtype=float) * LENGTH_SCALE
        out[..., :2] += self.origin
        return out


class RateModel:
    """Rates and derivatives at one point ``(q, p)`` for a fixed schedule ``alpha``.

    Parameters
    ----------
    internal : Internal
    q : ndarray, shape (M, N, 2) [km, internal], or (M, N, 3) with the altitude [km] last
        (variable altitude; derivatives are then in (x, y, h))
    p : ndarray, shape (M, N) [normalised by p_max]
    alpha : ndarray, shape (M, K, N)
    """

    def __init__(self, internal, q, p, alpha):
        self.iu = internal
        self.q = np.asarray(q, dtype=float)
        self.p = np.asarray(p, dtype=float)
        self.alpha = np.asarray(alpha, dtype=float)
        self.dim = self.q.shape[-1]
        w = internal.users
        self.d = self.q[:, None, :, :2] - w[None, :, None, :]  # (M, K, N, 2)
        self.u = np.einsum("mknd,mknd->mkn", self.d, self.d)
        pp = self.p[:, None, :]
        # (M, K, N): SNR per unit (normalised) power and its derivatives, from the channel;
        # an inverse-square channel G / (h2 + u) at a fixed altitude in its closed form
        if self.dim == 3:
            self.h = self.q[:, None, :, 2]                       # (M, 1, N)
            g, g_u, g_uu, g_h, g_hh, g_hu = internal.link_gain_3d(self.u, self.h)
            self.g = g
            self.s = pp * g
            self.ds_du, self.d2s_du2 = pp * g_u, pp * g_uu
            self.ds_dh, self.d2s_dh2, self.d2s_dhdu = pp * g_h, pp * g_hh, pp * g_hu
        elif np.isfinite(internal.gain):
            den = internal.h2 + self.u
            self.g = internal.gain / den
            self.s = pp * self.g
            self.ds_du = -self.s / den                      # ds/du
            self.d2s_du2 = 2.0 * self.s / den**2
        else:
            self.g, g_u, g_uu = internal.link_gain(self.u)
            self.s = pp * self.g
            self.ds_du = pp * g_u
            self.d2s_du2 = pp * g_uu
        self.D = 1.0 + self.s.sum(axis=0)                  # (K, N)
        self.Dm = self.D[None] - self.s                    # (M, K, N)
        self.a = self.alpha.sum(axis=0)                    # (K, N)
        self.n = internal.n_slots

    # ------------------------------------------------------------------ values
    def link_rates(self):
        """r_mkn [bps/Hz], shape (M, K, N)."""
        return LOG2E * (np.log(self.D)[None] - np.log(self.Dm))

    def user_rates(self):
        """R_k [bps/Hz], shape (K,)."""
        return np.einsum("mkn,mkn->k", self.alpha, self.link_rates()) / self.n

    # ------------------------------------------------------------------ first derivatives
    def _coef(self):
        """c_jkn = d/ds_jkn of sum_m alpha_mkn ln-rate: a/D - sum_{m != j} alpha_m / D_m."""
        beta = np.sum(self.alpha / self.Dm, axis=0)  # (K, N)
        return (self.a / self.D)[None] - beta[None] + self.alpha / self.Dm

    def grad_q(self):
        """dR_k/dq, shape (K, M, N, D) [bps/Hz per km], D = 2, or 3 with dR/dh last."""
        c = self._coef()
        fac = (LOG2E / self.n) * c * self.ds_du * 2.0  # (M, K, N)
        gq = np.einsum("mkn,mknd->kmnd", fac, self.d)
        if self.dim == 2:
            return gq
        gh = np.transpose((LOG2E / self.n) * c * self.ds_dh, (1, 0, 2))  # (K, M, N)
        return np.concatenate([gq, gh[..., None]], axis=-1)

    def grad_p(self):
        """dR_k/dp, shape (K, M, N) [bps/Hz per unit normalised power]."""
        c = self._coef()
        return np.transpose((LOG2E / self.n) * c * self.g, (1, 0, 2))

    # ------------------------------------------------------------------ second derivatives
    def _hw(self):
        """sum_m alpha_mkn d2(ln D - ln D_m)/ds_j ds_l, shape (M, M, K, N)."""
        e = self.alpha / self.Dm**2                     # (M, K, N)
        base = -self.a / self.D**2 + e.sum(axis=0)      # (K, N)
        m = self.q.shape[0]
        hw = base[None, None] - e[:, None] - e[None, :]
        idx = np.arange(m)
        hw[idx, idx] += e
        return hw

    def hess_q_blocks(self, weights):
        """Blocks of the Hessian of ``sum_k weights_k R_k`` in q: shape (N, M, D, M, D)."""
        if self.dim == 3:
            return self._hess_3d_blocks(weights)
        wk = np.asarray(weights, dtype=float) * (LOG2E / self.n)
        hw = self._hw()
        ds = self.ds_du                              # s'
        dds = self.d2s_du2                           # s''
        x = ds[..., None] * 2.0 * self.d             # (M, K, N, 2)
        t1 = np.einsum("k,jlkn,jkna,lknb->njalb", wk, hw, x, x, optimize=True)
        c = self._coef()
        dd = 4.0 * np.einsum("k,jkn,jkn,jkna,jknb->njab", wk, c, dds, self.d, self.d, optimize=True)
        dd += 2.0 * np.einsum("k,jkn,jkn->nj", wk, c, ds)[:, :, None, None] * np.eye(2)
        m = self.q.shape[0]
        idx = np.arange(m)
        t1[:, idx, :, idx, :] += np.transpose(dd, (1, 0, 2, 3))
        return t1

    def _hess_3d_blocks(self, weights):
        """:meth:`hess_q_blocks` for positions (x, y, h): shape (N, M, 3, M, 3)."""
        wk = np.asarray(weights, dtype=float) * (LOG2E / self.n)
        hw = self._hw()
        x = np.concatenate([self.ds_du[..., None] * 2.0 * self.d, self.ds_dh[..., None]], axis=-1)  # (M,K,N,3)
        t1 = np.einsum("k,jlkn,jkna,lknb->njalb", wk, hw, x, x, optimize=True)
        c = self._coef()
        m, k, n = self.s.shape
        s2 = np.zeros((m, k, n, 3, 3))                 # second derivatives of s in its own (x, y, h)
        s2[..., :2, :2] = 4.0 * self.d2s_du2[..., None, None] * self.d[..., :, None] * self.d[..., None, :]
        s2[..., [0, 1], [0, 1]] += 2.0 * self.ds_du[..., None]
        s2[..., :2, 2] = 2.0 * self.d2s_dhdu[..., None] * self.d
        s2[..., 2, :2] = s2[..., :2, 2]
        s2[..., 2, 2] = self.d2s_dh2
        dd = np.einsum("k,jkn,jknab->njab", wk, c, s2, optimize=True)
        idx = np.arange(m)
        t1[:, idx, :, idx, :] += np.transpose(dd, (1, 0, 2, 3))
        return t1

    def hess_p_blocks(self, weights):
        """Blocks of the Hessian of ``sum_k weights_k R_k`` in p: shape (N, M, M)."""
        wk = np.asarray(weights, dtype=float) * (LOG2E / self.n)
        return np.einsum("k,jlkn,jkn,lkn->njl", wk, self._hw(), self.g, self.g, optimize=True)


def blocks_to_sparse_q(blocks):
    """(N, M, D, M, D) slot blocks -> sparse (DMN x DMN) matrix in ``q.ravel()`` order (M, N, D)."""
    n, m, dim = blocks.shape[0], blocks.shape[1], blocks.shape[2]
    nn, j, a, l, b = np.meshgrid(np.arange(n), np.arange(m), np.arange(dim), np.arange(m),
                                 np.arange(dim), indexing="ij")
    rows = (j * n + nn) * dim + a
    cols = (l * n + nn) * dim + b
    size = dim * m * n
    return sp.csr_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(size, size))


def blocks_to_sparse_p(blocks):
    """(N, M, M) slot blocks -> sparse (MN x MN) matrix in ``p.ravel()`` order (M, N)."""
    n, m = blocks.shape[0], blocks.shape[1]
    nn, j, l = np.meshgrid(np.arange(n), np.arange(m), np.arange(m), indexing="ij")
    size = m * n
    return sp.csr_matrix((blocks.ravel(), ((j * n + nn).ravel(), (l * n + nn).ravel())),
                         shape=(size, size))
