"""Hybrid and smooth systems given as CasADi expressions.

A hybrid system with impacts is the flow, the guard and the reset

.. math::

    \\dot x = f(x, u, w) \\quad \\text{while } g(x) \\ne 0, \\qquad
    x^+ = \\Delta(x^-) \\quad \\text{when } g(x^-) = 0 \\text{ is crossed in the guard's direction},

with ``x`` the state (N), ``u`` the control input (m), ``w`` the disturbance
(p). A smooth system has no guard and no reset. An optional ``enabled(x)``
expression switches the guard off where it is not a real impact (a swing foot
passing the stance foot: only crossings with ``enabled(x) > 0`` count), and an
optional output ``y = h(x)`` is what an output-feedback controller measures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from .._casadi import FastFunction, dense_function

__all__ = ["HybridSystem", "hybrid_system", "smooth_system"]


def _column(expr, name: str):
    if expr is None:
        return None
    if isinstance(expr, (ca.SX, ca.MX, ca.DM)):
        e = expr
    else:
        e = (
            ca.vertcat(*[ca.SX(v) if not isinstance(v, (ca.SX, ca.MX)) else v for v in np.ravel(expr)])
            if not np.isscalar(expr)
            else ca.SX(expr)
        )
    if e.size2() != 1:
        if e.size1() == 1:
            e = e.T
        else:
            raise ValueError(f"{name} must be a column vector expression; got shape {e.shape}")
    return e


def _symbol(sym, name: str):
    if sym is None:
        return ca.SX.sym(name, 0)
    if not isinstance(sym, (ca.SX, ca.MX)) or not sym.is_valid_input():
        raise ValueError(f"{name} must be a CasADi symbol (ca.SX.sym or ca.MX.sym column); got {type(sym).__name__}")
    if sym.size2() != 1:
        raise ValueError(f"{name} must be a column symbol; got shape {sym.shape}")
    return sym


@dataclass(frozen=True, eq=False)
class HybridSystem:
    """A hybrid (flow, guard, reset) or smooth (flow only) system, compiled from CasADi expressions.

    Build it with :func:`hybrid_system` or :func:`smooth_system`.

    Attributes
    ----------
    name : str
    n_x, n_u, n_w, n_y : int
        Sizes of the state, the control input, the disturbance and the output.
    state_names : tuple of str
    guard_direction : int
        +1: an impact is a crossing of ``g`` from negative to positive; -1: from
        positive to negative.
    functions : dict of casadi.Function
        ``flow (x, u, w) -> f``, ``flow_jacobians (x, u, w) -> (f, f_x, f_u, f_w)``;
        for a hybrid system ``guard x -> (g, g_x)``, ``enabled x -> e``,
        ``reset x -> (Delta, Delta_x)``; ``output x -> (h, h_x)`` when an output is given.
    """

    name: str
    n_x: int
    n_u: int
    n_w: int
    n_y: int
    state_names: tuple
    guard_direction: int
    functions: dict = field(repr=False)

    @property
    def hybrid(self) -> bool:
        """True if the system has a guard and a reset (impacts)."""
        return "guard" in self.functions

    @cached_property
    def fast(self) -> dict:
        """The :attr:`functions` wrapped for NumPy calls (:class:`hinfwalk._casadi.FastFunction`)."""
        return {k: FastFunction(v) for k, v in self.functions.items()}

    @cached_property
    def fast_variational(self) -> FastFunction:
        """``(x, Phi, u, w) -> [f; vec(f_x Phi)]`` (column-major ``vec``): the flow with its variational equation."""
        n = self.n_x
        x, u, w = ca.SX.sym("x", n), ca.SX.sym("u", self.n_u), ca.SX.sym("w", self.n_w)
        phi = ca.SX.sym("Phi", n, n)
        f, fx, _, _ = self.functions["flow_jacobians"](x, u, w)
        out = ca.vertcat(f, ca.reshape(fx @ phi, n * n, 1))
        return FastFunction(dense_function("variational", [x, ca.reshape(phi, n * n, 1), u, w], [out]))

    # -- NumPy evaluation -------------------------------------------------------------------
    def flow(self, x, u=None, w=None) -> np.ndarray:
        """``f(x, u, w)``, shape (n_x,); ``u``, ``w`` default to zero.

        Parameters
        ----------
        x : (n_x,) array_like
            State.
        u : (n_u,) array_like, optional
            Control input; zero by default.
        w : (n_w,) array_like, optional
            Disturbance; zero by default.

        Returns
        -------
        (n_x,) array
        """
        return self.fast["flow"](np.asarray(x, float), self._u(u), self._w(w))

    def jacobians(self, x, u=None, w=None):
        """``(f, f_x, f_u, f_w)`` at one point: shapes (n_x,), (n_x, n_x), (n_x, n_u), (n_x, n_w).

        Parameters
        ----------
        x : (n_x,) array_like
            State.
        u : (n_u,) array_like, optional
            Control input; zero by default.
        w : (n_w,) array_like, optional
            Disturbance; zero by default.

        Returns
        -------
        tuple of 4 arrays
        """
        f, fx, fu, fw = self.fast["flow_jacobians"](np.asarray(x, float), self._u(u), self._w(w))
        return (
            np.atleast_1d(f),
            np.reshape(fx, (self.n_x, self.n_x)),
            np.reshape(fu, (self.n_x, self.n_u)),
            np.reshape(fw, (self.n_x, self.n_w)),
        )

    def guard(self, x) -> tuple[float, np.ndarray]:
        """``(g(x), dg/dx)`` (hybrid systems only).

        Parameters
        ----------
        x : (n_x,) array_like
            State.

        Returns
        -------
        (float, (n_x,) array)

        Raises
        ------
        ValueError
            For a smooth system.
        """
        self._need_hybrid("guard")
        g, gx = self.fast["guard"](np.asarray(x, float))
        return float(g), np.ravel(gx)

    def enabled(self, x) -> bool:
        """True if a guard crossing at ``x`` is an impact (``enabled(x) > 0``).

        Parameters
        ----------
        x : (n_x,) array_like
            State.

        Returns
        -------
        bool

        Raises
        ------
        ValueError
            For a smooth system.
        """
        self._need_hybrid("enabled")
        return float(self.fast["enabled"](np.asarray(x, float))) > 0.0

    def reset(self, x) -> tuple[np.ndarray, np.ndarray]:
        """``(Delta(x), dDelta/dx)`` (hybrid systems only).

        Parameters
        ----------
        x : (n_x,) array_like
            State.

        Returns
        -------
        ((n_x,) array, (n_x, n_x) array)

        Raises
        ------
        ValueError
            For a smooth system.
        """
        self._need_hybrid("reset")
        d, dx = self.fast["reset"](np.asarray(x, float))
        return np.atleast_1d(d), np.reshape(dx, (self.n_x, self.n_x))

    def output(self, x) -> tuple[np.ndarray, np.ndarray]:
        """``(h(x), dh/dx)``: the measured output and its Jacobian.

        Parameters
        ----------
        x : (n_x,) array_like
            State.

        Returns
        -------
        ((n_y,) array, (n_y, n_x) array)

        Raises
        ------
        ValueError
            If the system has no output.
        """
        if "output" not in self.functions:
            raise ValueError(f"system {self.name!r} has no output: give output= to hybrid_system/smooth_system")
        h, hx = self.fast["output"](np.asarray(x, float))
        return np.atleast_1d(h), np.reshape(hx, (self.n_y, self.n_x))

    def _u(self, u):
        return np.zeros(self.n_u) if u is None else np.asarray(u, float)

    def _w(self, w):
        return np.zeros(self.n_w) if w is None else np.asarray(w, float)

    def _need_hybrid(self, what):
        if not self.hybrid:
            raise ValueError(f"system {self.name!r} is smooth: it has no {what}")


def _function(what: str, inputs, outputs) -> ca.Function:
    """A dense CasADi function; an expression with symbols other than the inputs is an error naming ``what``."""
    try:
        return dense_function(what, inputs, outputs)
    except RuntimeError as exc:
        allowed = {"flow": "x, u, w", "flow_jacobians": "x, u, w"}.get(what, "x")
        raise ValueError(f"{what} may depend on {allowed} only (it has other free symbols)") from exc


def _build(name, x, u, w, flow, guard, reset, enabled, output, guard_direction, state_names) -> HybridSystem:
    x = _symbol(x, "x")
    u = _symbol(u, "u")
    w = _symbol(w, "w")
    n = x.size1()
    if n < 2:
        raise ValueError(f"x must have at least 2 states (an orbit needs a transverse direction); got {n}")
    f = _column(flow, "flow")
    if f.size1() != n:
        raise ValueError(f"flow must have one entry per state ({n}); got {f.size1()}")
    if guard_direction not in (-1, 1):
        raise ValueError(f"guard_direction must be +1 or -1; got {guard_direction!r}")
    names = tuple(state_names) if state_names is not None else tuple(f"x{i}" for i in range(n))
    if len(names) != n:
        raise ValueError(f"state_names must have {n} entries; got {len(names)}")
    fns = {
        "flow": _function("flow", [x, u, w], [f]),
        "flow_jacobians": _function(
            "flow_jacobians", [x, u, w], [f, ca.jacobian(f, x), ca.jacobian(f, u), ca.jacobian(f, w)]
        ),
    }
    if guard is not None:
        g = _column(guard, "guard")
        if g.size1() != 1:
            raise ValueError(f"guard must be a scalar expression of x; got {g.size1()} entries")
        if reset is None:
            raise ValueError("reset is required with a guard (use reset=x for an identity reset)")
        d = _column(reset, "reset")
        if d.size1() != n:
            raise ValueError(f"reset must have one entry per state ({n}); got {d.size1()}")
        e = ca.SX(1.0) if enabled is None else _column(enabled, "enabled")
        if e.size1() != 1:
            raise ValueError(f"enabled must be a scalar expression of x; got {e.size1()} entries")
        fns["guard"] = _function("guard", [x], [g, ca.jacobian(g, x)])
        fns["enabled"] = _function("enabled", [x], [e])
        fns["reset"] = _function("reset", [x], [d, ca.jacobian(d, x)])
    elif reset is not None:
        raise ValueError("reset given without a guard")
    n_y = 0
    if output is not None:
        h = _column(output, "output")
        n_y = h.size1()
        fns["output"] = _function("output", [x], [h, ca.jacobian(h, x)])
    return HybridSystem(
        name=name,
        n_x=n,
        n_u=u.size1(),
        n_w=w.size1(),
        n_y=n_y,
        state_names=names,
        guard_direction=int(guard_direction),
        functions=fns,
    )


def hybrid_system(
    x,
    flow,
    guard,
    reset,
    *,
    u=None,
    w=None,
    enabled=None,
    output=None,
    guard_direction: int = -1,
    name: str = "hybrid",
    state_names=None,
) -> HybridSystem:
    """A hybrid system with impacts from CasADi expressions.

    .. math::

        \\dot x = f(x, u, w), \\qquad x^+ = \\Delta(x^-) \\ \\text{at } g(x^-) = 0

    Parameters
    ----------
    x : casadi.SX or casadi.MX symbol, shape (N, 1)
        The state.
    flow : expression, shape (N, 1)
        ``f(x, u, w)``.
    guard : scalar expression of x
        ``g(x)``; an impact happens where it crosses zero in ``guard_direction``.
    reset : expression of x, shape (N, 1)
        ``Delta(x)``, the state just after the impact.
    u, w : symbol, optional
        Control input (m) and disturbance (p); empty if omitted.
    enabled : scalar expression of x, optional
        A crossing counts only where ``enabled(x) > 0`` (e.g. a swing foot ahead of the stance foot).
    output : expression of x, optional
        The measurement ``y = h(x)`` for output feedback.
    guard_direction : {-1, +1}
        -1 (default): ``g`` goes from positive to negative at an impact.
    name : str
    state_names : sequence of str, optional

    Returns
    -------
    HybridSystem
    """
    if guard is None or reset is None:
        raise ValueError("a hybrid system needs a guard and a reset; use smooth_system for a system without impacts")
    return _build(name, x, u, w, flow, guard, reset, enabled, output, guard_direction, state_names)


def smooth_system(x, flow, *, u=None, w=None, output=None, name: str = "smooth", state_names=None) -> HybridSystem:
    """A smooth system ``dx/dt = f(x, u, w)`` (no guard, no reset).

    Parameters
    ----------
    x : casadi symbol, shape (N, 1)
    flow : expression, shape (N, 1)
    u, w : symbol, optional
    output : expression of x, optional
        The measurement ``y = h(x)``.
    name : str
    state_names : sequence of str, optional

    Returns
    -------
    HybridSystem
        With ``hybrid == False``.
    """
    return _build(name, x, u, w, flow, None, None, None, output, -1, state_names)
