"""Pieces shared by the NLP layers: bounded constraints, IPOPT defaults, solution evaluation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["IPOPT_DEFAULTS", "Bounded", "SolutionValues", "softplus"]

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
