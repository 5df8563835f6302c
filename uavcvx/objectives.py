"""The network utilities f(R_1, ..., R_K) the design maximises, one class each, one registry.

Every block asks the scenario's objective object (:func:`get_objective`) for what it needs; no
other module compares objective names. An objective is one of three kinds:

* **epigraph** (``min``, ``weighted-min``): ``f = min_k R_k / c_k``, posed with an epigraph
  variable ``eta`` and the rows ``R_k - c_k eta >= 0``;
* **linear** (``mean``, ``weighted-sum``): ``f = sum_k c_k R_k``; its schedule problem splits
  into one assignment problem per slot, whose optimum is integral;
* **log** (``pf``, proportional fairness): ``f = sum_k log R_k`` (natural log), ``-inf`` when a
  user gets rate zero.

``c`` (shape (K,)) is :meth:`Objective.scales`: ones for ``min``, the user weights ``w`` for
``weighted-min`` and ``weighted-sum``, ``1/K`` for ``mean``. User rates ``R`` are in bps/Hz,
shape (K,). Weights are the scenario's ``weights`` (positive, default all ones).

To add an objective: subclass one of :class:`EpigraphObjective`, :class:`LinearObjective` or
:class:`LogObjective` (or :class:`Objective` itself, implementing every method), give it a
``name``, and decorate it with :func:`register`.
"""
from __future__ import annotations

import numpy as np

from .errors import OptionsError
from .registry import Registry

__all__ = ["Objective", "EpigraphObjective", "LinearObjective", "LogObjective", "OBJECTIVES",
           "register", "get_objective", "objective_names"]

#: name -> Objective subclass, in registration order.
OBJECTIVES = Registry("objective")
#: Class decorator: make a subclass available as ``objective=cls.name``.
register = OBJECTIVES.register


def objective_names():
    """The registered objective names, as a tuple."""
    return tuple(OBJECTIVES)


def get_objective(objective, weights=None):
    """The :class:`Objective` for a name (or an Objective, returned as it is).

    Parameters
    ----------
    objective : str or Objective
    weights : array_like (K,) or None, the user weights (a scenario's ``weights``); all ones
        when None

    Raises
    ------
    OptionsError
        For an unknown name.
    """
    if isinstance(objective, Objective):
        if objective.weights is None and weights is not None:
            return type(objective)(weights)
        return objective
    cls = OBJECTIVES.get(objective) if isinstance(objective, str) else None
    if cls is None:
        raise OptionsError(f"objective: expected one of {', '.join(OBJECTIVES)}, got {objective!r}")
    return cls(weights)


class Objective:
    """A utility of the user rates, with every form the blocks need.

    Parameters
    ----------
    weights : array_like (K,) or None, positive user weights (None: all ones)

    Attributes
    ----------
    name : str, the registry name; label : str, for figures and reports
    epigraph : bool, posed with an epigraph variable (the min kinds)
    kind : {"epigraph", "linear", "log"}
    """

    name = ""
    label = ""
    kind = ""

    def __init__(self, weights=None):
        self.weights = None if weights is None else np.asarray(weights, dtype=float)

    @property
    def epigraph(self):
        return self.kind == "epigraph"

    def __repr__(self):
        return f"{type(self).__name__}()"

    def __eq__(self, other):
        if isinstance(other, str):
            return other == self.name
        if not isinstance(other, Objective) or other.name != self.name:
            return False
        a, b = self.weights, other.weights
        return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))

    def __hash__(self):
        return hash(self.name)

    def __str__(self):
        return self.name

    def _w(self, k):
        return np.ones(k) if self.weights is None else self.weights

    # ------------------------------------------------------------------ values
    def scales(self, k):
        """The coefficients ``c`` (K,) of the definitions above."""
        raise NotImplementedError

    def value(self, rates):
        """f(R) for user rates (K,) [bps/Hz]; a float (may be -inf for ``log``)."""
        raise NotImplementedError

    def gradient(self, rates):
        """df/dR_k (K,) at ``rates``: the weights of a linearisation ``sum_k g_k dR_k``.

        Defined for the smooth kinds; epigraph objectives are linearised through their
        epigraph rows instead (:attr:`epigraph`) and raise here.
        """
        raise NotImplementedError

    def curvature(self, rates):
        """d^2 f / dR_k^2 (K,) (f is separable in R): zero for linear, ``-1/R^2`` for log."""
        raise NotImplementedError

    def linearise(self, jac, rates):
        """The gradient (n,) of f in the variables, from the rate Jacobian ``jac`` (K, n)."""
        return self.gradient(rates) @ jac

    def curvature_root(self, jac, rates):
        """``B`` (K, n) with ``B' B = -J' diag(f'') J`` (``jac`` = J), the curvature part of the
        Hessian of ``-f(R(x))``; None when f is linear in R."""
        curv = self.curvature(rates)
        if not np.any(curv):
            return None
        return jac * np.sqrt(-np.minimum(curv, 0.0))[:, None]

    # ------------------------------------------------------------------ convex forms
    def cvxpy(self, rates):
        """``(cp.Maximize, constraints)`` for a CVXPY expression ``rates`` (K,) concave in the
        variables (the SCA lower bounds, the schedule's affine rates)."""
        raise NotImplementedError

    def cone_variables(self, variables, k):
        """Add the objective's own variables (``eta``, ``v``) to a
        :class:`~uavcvx.blocks.cone.Variables` after the block's own."""

    def cone_rows(self, variables, lb, lb_const):
        """The objective in a cone program whose rate bounds are ``lb @ x + lb_const`` (K rows).

        Returns
        -------
        nonneg : (matrix, constant) or None, rows to append to the program's nonnegative block
        exp : list of (matrix, constant) or None, one exponential-cone block (added last)
        c : ndarray (n,), the cost vector (the program minimises ``c' x``)
        """
        raise NotImplementedError

    # ------------------------------------------------------------------ schedule
    def assignment_weights(self, k):
        """Per-user weights ``c`` (K,) when the schedule problem is solved exactly by one
        maximum-weight assignment per slot (linear objectives), else None."""
        return None

    def schedule_solver(self):
        """The schedule solver used by default: "assignment", "highs" (LP) or "clarabel"."""
        return "assignment" if self.assignment_weights(1) is not None else "highs"

    # ------------------------------------------------------------------ NLP
    def nlp_scales(self, k):
        """Epigraph only: ``c`` of the rows ``R_k - c_k eta >= 0``."""
        return self.scales(k)


class EpigraphObjective(Objective):
    """``min_k R_k / c_k``, maximised through ``eta`` with ``R_k >= c_k eta``."""

    kind = "epigraph"

    def value(self, rates):
        r = np.asarray(rates, dtype=float)
        return float(np.min(r / self.scales(len(r))))

    def gradient(self, rates):
        raise OptionsError(f"objective {self.name!r} is not smooth; it is linearised through its epigraph rows")

    def curvature(self, rates):
        return np.zeros(len(rates))

    def cvxpy(self, rates):
        import cvxpy as cp

        eta = cp.Variable(name="eta")
        c = self.scales(rates.shape[0])
        return cp.Maximize(eta), [rates >= (eta if np.all(c == 1.0) else c * eta)]

    def cone_variables(self, variables, k):
        variables.add("eta", 1)

    def cone_rows(self, variables, lb, lb_const):
        k = lb.shape[0]
        c = np.zeros(variables.n)
        c[variables.offset["eta"]] = -1.0
        return (lb - variables.put("eta", self.scales(k)[:, None]), lb_const), None, c

    def schedule_solver(self):
        return "highs"


class LinearObjective(Objective):
    """``sum_k c_k R_k``."""

    kind = "linear"

    def value(self, rates):
        r = np.asarray(rates, dtype=float)
        return float(self._combine(r))

    def _combine(self, r):
        return self.scales(len(r)) @ r

    def gradient(self, rates):
        return self.scales(len(rates))

    def curvature(self, rates):
        return np.zeros(len(rates))

    def cvxpy(self, rates):
        import cvxpy as cp

        return cp.Maximize(self.scales(rates.shape[0]) @ rates), []

    def cone_rows(self, variables, lb, lb_const):
        k = lb.shape[0]
        return None, None, -np.asarray(lb.T @ self.scales(k)).ravel()

    def assignment_weights(self, k):
        return self.scales(k)


class LogObjective(Objective):
    """``sum_k log R_k`` (natural log)."""

    kind = "log"

    def scales(self, k):
        return np.ones(k)

    def value(self, rates):
        r = np.asarray(rates, dtype=float)
        if np.any(r <= 0):
            return float("-inf")
        return float(np.sum(np.log(r)))

    def gradient(self, rates):
        return 1.0 / np.maximum(np.asarray(rates, dtype=float), 1e-300)

    def linearise(self, jac, rates):
        return self.curvature_root(jac, rates).sum(axis=0)

    def curvature_root(self, jac, rates):
        return jac / np.maximum(np.asarray(rates, dtype=float), 1e-300)[:, None]

    def curvature(self, rates):
        return -self.gradient(rates) ** 2

    def cvxpy(self, rates):
        import cvxpy as cp

        return cp.Maximize(cp.sum(cp.log(rates))), []

    def cone_variables(self, variables, k):
        variables.add("v", k)

    def cone_rows(self, variables, lb, lb_const):
        k = lb.shape[0]
        c = np.zeros(variables.n)
        c[variables.offset["v"]:variables.offset["v"] + k] = -1.0
        # v_k <= log R^lb_k:  (v, 1, R^lb) in the exponential cone
        return None, [(variables.eye("v"), 0.0), (variables.zeros(k), 1.0), (lb, lb_const)], c

    def schedule_solver(self):
        return "clarabel"


@register
class MaxMin(EpigraphObjective):
    """Max-min rate ([23]): ``min_k R_k``. User weights are ignored."""

    name, label = "min", "max-min"

    def scales(self, k):
        return np.ones(k)


@register
class Mean(LinearObjective):
    """Mean rate ``(1/K) sum_k R_k``. Any single user may take all the rate."""

    name, label = "mean", "mean"

    def scales(self, k):
        return np.full(k, 1.0 / k)

    def _combine(self, r):
        return np.mean(r)

    def cvxpy(self, rates):
        import cvxpy as cp

        return cp.Maximize(cp.sum(rates) / rates.shape[0]), []

    def linearise(self, jac, rates):
        return jac.mean(axis=0)

    def cone_rows(self, variables, lb, lb_const):
        return None, None, -np.asarray(lb.sum(axis=0)).ravel() / lb.shape[0]


@register
class ProportionalFair(LogObjective):
    """Proportional fairness ``sum_k log R_k``. User weights are ignored."""

    name, label = "pf", "sum log"


@register
class WeightedMaxMin(EpigraphObjective):
    """Weighted max-min ``min_k R_k / w_k``: at the optimum the served rates follow the weights."""

    name, label = "weighted-min", "weighted max-min"

    def scales(self, k):
        return self._w(k)


@register
class WeightedSum(LinearObjective):
    """Weighted sum rate ``sum_k w_k R_k`` (with unit weights, K times the mean)."""

    name, label = "weighted-sum", "weighted sum"

    def scales(self, k):
        return self._w(k)
