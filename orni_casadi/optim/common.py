"""Pieces shared by the NLP layers: bounded constraints, IPOPT defaults, solution evaluation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..errors import InputError

__all__ = ["IPOPT_DEFAULTS", "Bounded", "IterationReporter", "NLPColumn", "SolutionValues",
           "constraint_rows", "softplus"]

#: IPOPT options every NLP of the toolbox starts from (silent unless asked).
IPOPT_DEFAULTS = {"print_level": 0, "sb": "yes"}


@dataclass(frozen=True)
class Bounded:
    """``lower <= expr <= upper`` (Python cannot chain comparisons of CasADi symbols)."""

    lower: Any
    expr: Any
    upper: Any


def softplus(x: ca.SX, width: float) -> ca.SX:
    """A smooth max(x, 0): ε ln(1 + e^{x/ε}), above it by at most ε ln 2, without overflow.

    Parameters
    ----------
    x : casadi.SX
        The argument.
    width : float
        ε, the width of the smoothing (units of ``x``).
    """
    return ca.fmax(x, 0) + width * ca.log1p(ca.exp(-ca.fabs(x) / width))


class SolutionValues:
    """Mixin of NLP results holding the decision vector ``_w`` and its optimum ``_w_opt``."""

    success: bool
    _w: ca.MX | None
    _w_opt: np.ndarray | None

    @property
    def converged(self) -> bool:
        """Alias of ``success`` (the name the orbit results use)."""
        return self.success

    def value(self, expr: ca.MX | float) -> np.ndarray | float:
        """Evaluate any expression of the problem's symbols at the solution (like ``Opti``).

        Parameters
        ----------
        expr : casadi.MX or float
            An expression of the problem's symbols (numbers are returned as they are).
        """
        if not isinstance(expr, ca.MX):
            return expr
        out = np.asarray(ca.Function("value", [self._w], [expr])(self._w_opt))
        return float(out.ravel()[0]) if out.size == 1 else out


def _constant(e: Any) -> np.ndarray | None:
    """The value of ``e`` if it is a number or a symbol-free expression, else None."""
    if isinstance(e, (int, float, np.ndarray, ca.DM)):
        return np.asarray(ca.DM(e) if isinstance(e, ca.DM) else e, dtype=float).ravel()
    if not ca.symvar(e):
        return np.asarray(ca.evalf(e)).ravel()
    return None


def _rows(c: Any) -> tuple[ca.MX, np.ndarray, np.ndarray]:
    if isinstance(c, Bounded):
        lo, hi = _constant(c.lower), _constant(c.upper)
        if lo is None or hi is None:
            raise InputError("bounded: lower and upper must be numbers")
        return ca.vec(ca.MX(c.expr)), lo, hi
    if not isinstance(c, ca.MX):
        raise InputError(f"constraint: expected a CasADi comparison (==, <=, >=) of MX "
                         f"expressions or bounded(...), got {type(c).__name__} {c!r}")
    if c.is_op(ca.OP_EQ):
        lhs, rhs = c.dep(0), c.dep(1)
        kr, kl = _constant(rhs), _constant(lhs)
        if kr is not None:
            return ca.vec(lhs), kr, kr
        if kl is not None:
            return ca.vec(rhs), kl, kl
        return ca.vec(lhs - rhs), np.zeros(1), np.zeros(1)
    if c.is_op(ca.OP_LE) or c.is_op(ca.OP_LT):
        lhs, rhs = c.dep(0), c.dep(1)
        kr, kl = _constant(rhs), _constant(lhs)
        if kl is not None:
            return ca.vec(rhs), kl, np.full(kl.shape, np.inf)
        if kr is not None:
            return ca.vec(lhs), np.full(kr.shape, -np.inf), kr
        return ca.vec(lhs - rhs), np.array([-np.inf]), np.zeros(1)
    raise InputError("constraint: expected a comparison (==, <=, >=) or bounded(...); "
                     "got an expression that is not one")


def constraint_rows(c: Any) -> tuple[ca.MX, np.ndarray, np.ndarray]:
    """``lo <= g <= hi`` rows of one constraint, elementwise, with the bounds checked.

    Parameters
    ----------
    c : casadi.MX or Bounded
        A comparison (``==``, ``<=``, ``>=``) of MX expressions, one side possibly a number, or
        a :class:`Bounded`.

    Returns
    -------
    tuple of (casadi.MX, ndarray, ndarray)
        The constraint expression as a column and its lower and upper bounds.
    """
    g, lo, hi = _rows(c)
    m = g.numel()
    try:
        lo = np.broadcast_to(lo, (m,)).astype(float)
        hi = np.broadcast_to(hi, (m,)).astype(float)
    except ValueError as exc:
        raise InputError(f"constraint: bounds of size {np.size(lo)}/{np.size(hi)} do not fit "
                         f"an expression of size {m}") from exc
    if np.any(lo > hi):
        raise InputError(f"constraint: lower bound {lo} above upper bound {hi}")
    return g, lo.copy(), hi.copy()


class NLPColumn:
    """One column of the NLP (its decision vector or its constraints) as named blocks.

    Each block is a matrix expression added with its bounds (and, for variables, its initial
    values) in the same call, so the column, its bounds and its guess are stacked from one
    list and cannot fall out of step; the column is the blocks' ``vec`` in the order added.
    :meth:`read` gives every block back by name from a value of the column, through a
    Function whose outputs are the blocks' own symbols (as rockit reads results by symbol),
    so reading needs no offsets to mirror the packing.

    Parameters
    ----------
    kind : str
        What the column holds, for messages (``"variables"`` or ``"constraints"``).
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._names: list[str] = []
        self._exprs: list[ca.MX] = []
        self._lower: list[np.ndarray] = []
        self._upper: list[np.ndarray] = []
        self._initial: list[np.ndarray] = []

    def _flat(self, name: str, expr: ca.MX, value: Any, what: str) -> np.ndarray:
        """``value`` in the block's ``vec`` order: a number, an array of the block's shape,
        or an array of its size already in that order."""
        a = np.asarray(value, dtype=float)
        size = expr.numel()
        if a.size == 1:
            return np.full(size, float(a.ravel()[0]))
        if a.shape == expr.shape:
            return a.ravel(order="F")
        if a.ndim == 1 and a.size == size:
            return a
        raise ValueError(f"{self.kind} {name!r}: {what} of shape {a.shape} for a block of "
                         f"shape {expr.shape}")

    def add(self, name: str, expr: ca.MX, lower: Any, upper: Any, initial: Any = 0.0
            ) -> None:
        """Append a block.

        Parameters
        ----------
        name : str
            Unique name (the key of :meth:`read`).
        expr : casadi.MX
            The block: symbols (variables) or an expression of them (constraints).
        lower, upper : float or array
            Its bounds.
        initial : float or array
            Its initial values (variables).
        """
        if name in self._names:
            raise ValueError(f"{self.kind}: block {name!r} added twice")
        self._names.append(name)
        self._exprs.append(expr)
        self._lower.append(self._flat(name, expr, lower, "lower bounds"))
        self._upper.append(self._flat(name, expr, upper, "upper bounds"))
        self._initial.append(self._flat(name, expr, initial, "initial values"))

    def column(self) -> ca.MX:
        """The blocks stacked into one column."""
        return ca.vertcat(*(ca.vec(e) for e in self._exprs))

    @staticmethod
    def _stack(parts: list[np.ndarray]) -> np.ndarray:
        return np.concatenate([np.zeros(0), *parts]).astype(float)

    def lower(self) -> np.ndarray:
        """The lower bounds of the column."""
        return self._stack(self._lower)

    def upper(self) -> np.ndarray:
        """The upper bounds of the column."""
        return self._stack(self._upper)

    def initial(self) -> np.ndarray:
        """The initial values of the column."""
        return self._stack(self._initial)

    def read(self, value: np.ndarray) -> dict[str, np.ndarray]:
        """Every block, in its own shape, at a value of the column (variables only).

        Parameters
        ----------
        value : array
            A value of :meth:`column`, e.g. IPOPT's solution.
        """
        fn = ca.Function(f"read_{self.kind}", [self.column()], self._exprs)
        out = fn.call([ca.DM(np.asarray(value, dtype=float))])
        return {nm: np.asarray(v) for nm, v in zip(self._names, out, strict=True)}


class IterationReporter(ca.Callback):
    """IPOPT's iterations sent to a progress reporter, through nlpsol's ``iteration_callback``.

    IPOPT calls it once per iteration (iteration 0, the starting point, included) with the
    iterate; it reports ``"IPOPT iteration k: objective f, constraint violation v"`` (stage
    ``"ipopt"``, ``done=k``, no total: IPOPT's ``max_iter`` is a cap, not a length), the
    violation taken on the unscaled constraints against their bounds. An exception raised
    by the reporter (an interrupt, a callable that gives up) stops IPOPT at that iteration
    and is raised again by :meth:`reraise` once the solver has returned, so that CasADi
    does not turn it into a solver error.

    Parameters
    ----------
    progress : Progress
        Where the iterations go (:mod:`orni_casadi.progress`).
    nx, ng : int
        Sizes of the NLP's variables and constraints.
    lbg, ubg : array_like
        The constraints' bounds.
    """

    def __init__(self, progress: Any, nx: int, ng: int, lbg: Any, ubg: Any):
        ca.Callback.__init__(self)
        self.nx, self.ng = int(nx), int(ng)
        self.lbg = np.asarray(lbg, dtype=float).ravel()
        self.ubg = np.asarray(ubg, dtype=float).ravel()
        self.calls = 0
        self.error: BaseException | None = None
        self.count = progress.counter(None, desc="IPOPT", unit="it", stage="ipopt")
        self.construct("ipopt_progress", {})

    # casadi.Callback's interface: the inputs are nlpsol's outputs, one output flag
    def get_n_in(self) -> int:
        """Inputs: nlpsol's outputs (x, f, g, lam_x, lam_g, lam_p)."""
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        """One output: the stop flag."""
        return 1

    def get_name_in(self, i: int) -> str:
        """Name of input ``i``.

        Parameters
        ----------
        i : int
            Input index.
        """
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        """Name of output ``i``.

        Parameters
        ----------
        i : int
            Output index.
        """
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        """Sparsity of input ``i`` (dense iterate and multipliers; lam_p unused, empty).

        Parameters
        ----------
        i : int
            Input index.
        """
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list) -> list:
        """Report one iteration; ``[1]`` (stop IPOPT) if the reporter raised.

        Parameters
        ----------
        arg : list of casadi.DM
            The iterate, in the order of ``casadi.nlpsol_out()``.
        """
        k, self.calls = self.calls, self.calls + 1
        try:
            f = float(arg[ca.nlpsol_out().index("f")])
            g = np.asarray(arg[ca.nlpsol_out().index("g")], dtype=float).ravel()
            viol = float(max(np.max(self.lbg - g, initial=0.0),
                             np.max(g - self.ubg, initial=0.0)))
            self.count.update(0 if k == 0 else 1,
                              text=f"IPOPT iteration {k}: objective {f:.6g}, "
                                   f"constraint violation {viol:.2e}",
                              postfix={"objective": f"{f:.4g}", "violation": f"{viol:.1e}"})
        except BaseException as exc:  # noqa: BLE001  (kept, and raised after the solve)
            self.error = exc
            return [1]  # non-zero: IPOPT stops (User_Requested_Stop)
        return [0]

    def reraise(self) -> None:
        """Close the count; raise what the reporter raised during the solve, if anything."""
        self.count.close()
        if self.error is not None:
            raise self.error
