"""The problem: an ODE ẋ = f(t, x, p) given as CasADi symbols, forced or autonomous."""

from __future__ import annotations

import copy
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, TypeVar

import casadi as ca
import numpy as np

from .errors import InputError

__all__ = ["CacheInfo", "PeriodicSystem"]

_T = TypeVar("_T")


class CacheInfo(NamedTuple):
    """Statistics of a system's cache of built objects (as ``functools.lru_cache``)."""

    hits: int
    builds: int
    size: int


class _BuildCache:
    """Built CasADi Functions (and other derived objects) of one set of expressions.

    Shared by every system made from the same symbols and expressions (see
    :meth:`PeriodicSystem.replace`): the Functions take the parameters ``p`` as an input, so
    they do not depend on ``p_values``.
    """

    __slots__ = ("builds", "hits", "items")

    def __init__(self) -> None:
        self.items: dict[tuple, Any] = {}
        self.hits = 0
        self.builds = 0


def _cache_key(key: Hashable) -> tuple:
    """Cache keys are a name (str) or a tuple starting with one: ``("segment_map", "rk8", 8)``."""
    k = (key,) if isinstance(key, str) else key
    if not isinstance(k, tuple) or not k or not isinstance(k[0], str):
        raise InputError(f"key: expected a name or a tuple starting with a name, got {key!r}")
    try:
        hash(k)
    except TypeError as exc:
        raise InputError(f"key: expected a hashable tuple, got {key!r}") from exc
    return k


def _as_column_symbol(value: Any, name: str, *, allow_none: bool = False) -> ca.SX | None:
    if value is None:
        if allow_none:
            return None
        raise InputError(f"{name}: expected a CasADi SX column of symbols, got None")
    if isinstance(value, ca.MX):
        raise InputError(
            f"{name}: expected casadi.SX symbols, got casadi.MX (build the model in SX)"
        )
    if not isinstance(value, ca.SX):
        raise InputError(f"{name}: expected casadi.SX symbols, got {type(value).__name__}")
    if value.size2() != 1 and value.numel() > 0:
        if value.size1() == 1:
            value = value.T
        else:
            raise InputError(f"{name}: expected a column vector, got shape {value.shape}")
    if not value.is_valid_input():
        raise InputError(
            f"{name}: every entry must be a pure symbol (casadi.SX.sym), not an expression"
        )
    return value


@dataclass(frozen=True, eq=False, repr=False)
class PeriodicSystem:
    """An ODE ẋ = f(t, x, p) whose periodic solutions are sought.

    Parameters
    ----------
    x : casadi.SX
        State symbols, a column of length n.
    ode : casadi.SX
        Right-hand side f, same length as ``x``.
    t : casadi.SX, optional
        Time symbol (scalar), for time-dependent (forced) systems.
    p : casadi.SX, optional
        Parameter symbols; their values are ``p_values``. Parameters stay symbolic in every
        Function the toolbox builds, so sensitivities, continuation and calibration use them.
    p_values : sequence of float or mapping name -> float, optional
        Numerical values of ``p`` (required when ``p`` is given).
    period : float or casadi.SX, optional
        The forcing period in the units of ``t``. Given: the system is *forced*. Omitted: the
        system is *autonomous* and the period is an unknown of the orbit. A number fixes the
        period; a CasADi expression of the parameters ``p`` only (e.g. ``2*ca.pi/w`` or
        ``1/frequency``) makes it depend on them: :attr:`period` is then its value at
        ``p_values`` (updated by :meth:`replace` and :meth:`with_params`), and the grids of the
        orbit solvers follow it, while the built Functions, which take ``t`` and ``p`` as
        inputs, stay the same. Continuation (:func:`orni_casadi.continue_orbit`) then treats
        a forcing frequency as a parameter like any other.
    state_names, param_names : sequence of str, optional
        Names used in reports, plots and errors (default ``x0, x1, …`` and the symbol names).
    state_units : sequence of str, optional
        Units of the states, for reports and exported headers.
    name : str
        Name of the system (used in CasADi Function names).
    """

    x: ca.SX
    ode: ca.SX
    t: ca.SX | None = None
    p: ca.SX | None = None
    p_values: Sequence[float] | Mapping[str, float] | np.ndarray | None = None
    period: float | ca.SX | None = None
    state_names: Sequence[str] | None = None
    param_names: Sequence[str] | None = None
    state_units: Sequence[str] | None = None
    name: str = "system"
    _cache: _BuildCache = field(default_factory=_BuildCache, init=False, repr=False,
                                compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        x = _as_column_symbol(self.x, "x")
        n = x.numel()
        if n == 0:
            raise InputError("x: the system needs at least one state")
        ode = self.ode
        if isinstance(ode, (list, tuple)):
            ode = ca.vertcat(*ode)
        if isinstance(ode, ca.MX):
            raise InputError("ode: expected a casadi.SX expression, got casadi.MX")
        if not isinstance(ode, ca.SX):
            ode = ca.SX(ode)
        if ode.numel() != n:
            raise InputError(f"ode: expected {n} entries (one per state), got shape {ode.shape}")
        ode = ca.reshape(ode, n, 1)
        t = _as_column_symbol(self.t, "t", allow_none=True)
        if t is not None and t.numel() != 1:
            raise InputError(f"t: expected a scalar symbol, got shape {t.shape}")
        p = _as_column_symbol(self.p, "p", allow_none=True)
        if p is None:
            p = ca.SX(0, 1)
        n_p = p.numel()

        sym_t = t if t is not None else ca.SX.sym("t")
        free = ca.symvar(ode)
        known = {s.name() for s in ca.symvar(ca.vertcat(x, sym_t, p))}
        unknown = sorted({s.name() for s in free} - known)
        if unknown:
            raise InputError(
                f"ode: depends on symbols that are neither states, time nor parameters: {unknown}"
            )

        period = self.period
        period_expr = None
        if isinstance(period, ca.MX):
            raise InputError("period: expected a number or a casadi.SX expression of p, got "
                             "casadi.MX")
        if isinstance(period, ca.SX):
            period_expr = period
            if period_expr.numel() != 1:
                raise InputError(f"period: expected a scalar expression, got shape "
                                 f"{period_expr.shape}")
            p_names = {s.name() for s in ca.symvar(p)} if n_p else set()
            stray = sorted({s.name() for s in ca.symvar(period_expr)} - p_names)
            if stray:
                raise InputError(f"period: an expression of the parameters p only; it depends "
                                 f"on {stray}")
        if period is not None and period_expr is None:
            try:
                period = float(period)
            except (TypeError, ValueError) as exc:
                raise InputError(f"period: expected a positive number, got {period!r}") from exc
            if not np.isfinite(period) or period <= 0:
                raise InputError(f"period: expected a positive finite number, got {period}")
        elif period_expr is None and t is not None and ca.depends_on(ode, t):
            raise InputError(
                "period: the ode depends on time t, so the system is forced; give its period"
            )

        if period_expr is not None:
            period = None  # evaluated below, once the parameter values are checked
        param_names = self._names(self.param_names, n_p, [s.name() for s in ca.symvar(p)] if
                                  n_p else [], "param_names", "p")
        p_values = self._param_values(self.p_values, n_p, param_names)
        state_names = self._names(self.state_names, n, [], "state_names", "x")
        if self.state_units is not None and len(self.state_units) != n:
            raise InputError(
                f"state_units: expected {n} entries, got {len(self.state_units)}"
            )

        if period_expr is not None:
            fn = ca.Function("period", [p], [period_expr])
            period = float(fn(p_values))
            if not np.isfinite(period) or period <= 0:
                raise InputError(f"period: the expression {period_expr} is {period} at "
                                 "p_values; expected a positive finite number")
        set_(self, "x", x)
        set_(self, "ode", ode)
        set_(self, "t", t)
        set_(self, "p", p)
        set_(self, "period", period)
        set_(self, "p_values", p_values)
        set_(self, "state_names", tuple(state_names))
        set_(self, "param_names", tuple(param_names))
        set_(self, "state_units", tuple(self.state_units) if self.state_units else ("",) * n)
        set_(self, "_t_sym", sym_t)
        set_(self, "_period_expr", period_expr)

    @staticmethod
    def _names(names, count, fallback, arg, prefix) -> list[str]:
        if names is None:
            if len(fallback) == count:
                return list(fallback)
            return [f"{prefix}{i}" for i in range(count)]
        names = [str(s) for s in names]
        if len(names) != count:
            raise InputError(f"{arg}: expected {count} names, got {len(names)}")
        if len(set(names)) != count:
            raise InputError(f"{arg}: names must be unique, got {names}")
        return names

    @staticmethod
    def _param_values(values, n_p, names) -> np.ndarray:
        if n_p == 0:
            if values is not None and len(values) != 0:
                raise InputError("p_values: given, but the system has no parameters p")
            return np.zeros(0)
        if values is None:
            raise InputError(
                f"p_values: the system has {n_p} parameters {list(names)}; give values"
            )
        if isinstance(values, Mapping):
            missing = [k for k in names if k not in values]
            extra = [k for k in values if k not in names]
            if missing or extra:
                raise InputError(
                    f"p_values: missing {missing}, unknown {extra} (parameters are {list(names)})"
                )
            values = [values[k] for k in names]
        arr = np.asarray(values, dtype=float).reshape(-1)
        if arr.size != n_p:
            raise InputError(f"p_values: expected {n_p} values, got {arr.size}")
        bad = [names[i] for i in np.flatnonzero(~np.isfinite(arr))]
        if bad:
            raise InputError(f"p_values: non-finite value for {bad}")
        return arr

    # ------------------------------------------------------------------ properties
    @property
    def n_x(self) -> int:
        """Number of states."""
        return self.x.numel()

    @property
    def n_p(self) -> int:
        """Number of parameters."""
        return self.p.numel()

    @property
    def autonomous(self) -> bool:
        """True when the period is unknown (no forcing period given)."""
        return self.period is None

    @property
    def period_expression(self) -> ca.SX | None:
        """The forcing period as an expression of ``p``, or None (fixed or free period)."""
        return self._period_expr

    @property
    def period_function(self) -> ca.Function:
        """``period(p) -> T``, the forcing period as a Function of the parameters (cached).

        A constant for a fixed period; only defined for forced systems.
        """
        if self.autonomous:
            raise InputError("period_function: the system is autonomous (free period)")
        expr = self._period_expr
        if expr is None:
            value = float(self.period)
            return self.cached(("period_function", "constant", value), lambda: ca.Function(
                f"{self.name}_period", [self.p], [ca.SX(value)], ["p"], ["T"]))
        return self.cached(("period_function", str(expr)), lambda: ca.Function(
            f"{self.name}_period", [self.p], [expr], ["p"], ["T"]))

    @property
    def time_symbol(self) -> ca.SX:
        """The time symbol (a dummy one for time-invariant systems)."""
        return self._t_sym

    # ------------------------------------------------------------------ the cache
    def cached(self, key: Hashable, build: Callable[[], _T]) -> _T:
        """The object stored under ``key``, built by ``build()`` on first use.

        Every CasADi Function the toolbox derives from the system (segment maps, mapped
        sensitivities, collocation equations, …) is built once through this method and shared
        by all systems made with :meth:`replace` from the same expressions.

        Parameters
        ----------
        key : str or tuple
            A name, or a tuple starting with a name followed by the settings the object
            depends on, e.g. ``("segment_map", "rk8", 8, "")``. The name says what is built
            (by convention the function or method that builds it); the settings must include
            everything the built object depends on except ``p_values``.
        build : callable
            ``build() -> object``, called once per key.
        """
        k = _cache_key(key)
        store = self._cache
        if k in store.items:
            store.hits += 1
            return store.items[k]
        value = build()
        store.items[k] = value
        store.builds += 1
        return value

    def cache_info(self) -> CacheInfo:
        """Hits, builds and size of the (shared) cache of built objects."""
        store = self._cache
        return CacheInfo(store.hits, store.builds, len(store.items))

    def cache_keys(self) -> frozenset[tuple]:
        """The keys of the objects built so far."""
        return frozenset(self._cache.items)

    @property
    def f(self) -> ca.Function:
        """``f(t, x, p) -> xdot``, the right-hand side as a CasADi Function (cached)."""
        return self.cached("f", lambda: ca.Function(
            f"{self.name}_f", [self._t_sym, self.x, self.p], [self.ode],
            ["t", "x", "p"], ["xdot"]))

    @property
    def jac_x(self) -> ca.Function:
        """``jac_x(t, x, p) -> dfdx``, the AD Jacobian ∂f/∂x (cached)."""
        return self.cached("jac_x", lambda: ca.Function(
            f"{self.name}_jac_x", [self._t_sym, self.x, self.p],
            [ca.jacobian(self.ode, self.x)], ["t", "x", "p"], ["dfdx"]))

    def param_index(self, names: str | Sequence[str]) -> list[int]:
        """Indices of the named parameters in ``p`` (error names any unknown one).

        Parameters
        ----------
        names : str or sequence of str
            Parameter names.
        """
        if isinstance(names, str):
            names = [names]
        out = []
        for nm in names:
            if nm not in self.param_names:
                raise InputError(
                    f"unknown parameter {nm!r}; parameters are {list(self.param_names)}"
                )
            out.append(self.param_names.index(nm))
        return out

    def with_params(self, **values: float) -> PeriodicSystem:
        """A copy with some parameter values changed (by name); the expressions are shared.

        Parameters
        ----------
        **values : float
            New values by parameter name.
        """
        p_values = np.array(self.p_values, dtype=float)
        for nm, val in values.items():
            p_values[self.param_index(nm)[0]] = float(val)
        return self.replace(p_values=p_values)

    def replace(self, **changes: Any) -> PeriodicSystem:
        """A copy with fields replaced (e.g. ``period=``, ``p_values=``).

        A period given as an expression of ``p`` is kept (and re-evaluated at new
        ``p_values``) unless ``period=`` replaces it.

        A copy with the same ``x``, ``ode`` and ``p`` shares the built Functions (see
        :meth:`cached`): nothing is rebuilt for new parameter values.

        Parameters
        ----------
        **changes
            New values of the constructor's fields.
        """
        if changes.keys() == {"p_values"}:
            return self._with_p_values(changes["p_values"])
        kw = dict(x=self.x, ode=self.ode, t=self.t, p=self.p, p_values=self.p_values,
                  period=self.period, state_names=self.state_names, param_names=self.param_names,
                  state_units=self.state_units, name=self.name)
        unknown = set(changes) - set(kw)
        if unknown:
            raise InputError(f"replace: unknown field(s) {sorted(unknown)}")
        if self._period_expr is not None and "period" not in changes:
            kw["period"] = self._period_expr  # the period follows new parameter values
        kw.update(changes)
        new = PeriodicSystem(**kw)
        if kw["x"] is self.x and kw["ode"] is self.ode and kw["p"] is self.p:
            # Same expressions: share the cache of built Functions (they take p as input).
            object.__setattr__(new, "_cache", self._cache)
        return new

    def _with_p_values(self, values: Any) -> PeriodicSystem:
        """:meth:`replace` with new parameter values only: the expressions are the checked
        ones of this system, so only the values (and a period expression at them) are
        checked again, the same way the constructor does."""
        p_values = self._param_values(values, self.n_p, self.param_names)
        period = self.period
        if self._period_expr is not None:
            period = float(self.period_function(p_values))
            if not np.isfinite(period) or period <= 0:
                raise InputError(f"period: the expression {self._period_expr} is {period} at "
                                 "p_values; expected a positive finite number")
        new = copy.copy(self)  # shares the cache of built Functions (they take p as input)
        object.__setattr__(new, "p_values", p_values)
        object.__setattr__(new, "period", period)
        return new

    def __repr__(self) -> str:
        kind = "autonomous" if self.autonomous else f"forced, period={self.period:.6g}"
        return (f"PeriodicSystem({self.name!r}, states={list(self.state_names)}, "
                f"n_p={self.n_p}, {kind})")

    def rhs(self, t: float, x: Sequence[float], p: Sequence[float] | None = None) -> np.ndarray:
        """Evaluate f(t, x, p) numerically.

        Parameters
        ----------
        t : float
            Time.
        x : array (n,)
            State.
        p : array (n_p,), optional
            Parameter values (default ``p_values``).
        """
        p = self.p_values if p is None else p
        return np.asarray(self.f(t, x, p)).reshape(-1)

    def check_state(self, x: Any, name: str = "x0") -> np.ndarray:
        """Validate a numeric state vector: length n and finite.

        Parameters
        ----------
        x : array_like
            The state.
        name : str
            Argument name for the error message.
        """
        arr = np.asarray(x, dtype=float)
        if arr.ndim != 1 or arr.size != self.n_x:
            raise InputError(f"{name}: expected shape ({self.n_x},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            bad = [self.state_names[i] for i in np.flatnonzero(~np.isfinite(arr))]
            raise InputError(f"{name}: non-finite entries for states {bad}")
        return arr
