"""Periodic differential Riccati equations with impact jump conditions.

This subpackage solves the two Riccati equations of the periodic (orbital)
nonlinear H-infinity design of Montano et al. (2016) for a walking robot whose
period is one step, ended by an impact ``x(0+) = J x(T-)``:

* the control equation (16), backward in time, with the jump condition (23)
  ``P(T-) >= J^T P(0+) J`` — :func:`solve_periodic_riccati`;
* the filter equation (17), forward in time and coupled to ``P``, with
  ``Z(0+) >= J Z(T-) J^T`` — :func:`solve_periodic_filter_riccati`. (The
  paper's (24) is printed with ``Z``; it follows from the Lyapunov function in
  (20), which uses ``Z^-1``, and inverting ``Z^-1(T-) >= J^T Z^-1(0+) J`` gives
  the form used here);
* the general core :func:`solve_periodic_dre` for
  ``-dP/dt = A^T P + P A + Q + P S P`` (or its forward analogue) with
  ``P(T-) = J^T P(0+) J + W``;
* :func:`find_gamma_min`, a bisection on ``log gamma`` for the smallest
  feasible attenuation level.

Method (details in :mod:`hinfwalk.riccati.periodic` and
:mod:`hinfwalk.riccati._flows`): the periodic solution is the fixed point
``X = J^T Phi(X) J + W`` of the one-period flow map ``Phi``. The flow is
integrated by a fourth-order Magnus step per grid interval on the Hamiltonian
``[[A, S], [-Q, -A^T]]`` (``P = Y X^-1``), all intervals exponentiated at once,
and the interval Moebius maps are composed in a numerically stable scattering
(Redheffer star product) form in a binary tree, which gives ``Phi`` in closed
form. The fixed point is found by doubling (value iteration over ``2^k``
periods, quadratically convergent) and, when needed, Newton's method with
``dPhi[X] = Psi^T X Psi`` (``Psi`` the closed-loop transition matrix), one
Stein equation ``D - M^T D M = -G`` per step, ``M = Psi J``. A solution is
returned only if it is bounded, positive definite on the whole grid and
stabilizing (spectral radius of ``M`` below 1); otherwise
:class:`RiccatiError` says why and where.
"""

from .._lazy import lazy_names
from .solution import PeriodicRiccatiSolution, RiccatiError

# the solvers on first use: a stored design (a PeriodicRiccatiSolution) is used without them
__getattr__, __dir__ = lazy_names(
    __name__,
    {
        **dict.fromkeys(
            ("GammaSearch", "find_gamma_min", "solve_periodic_filter_riccati", "solve_periodic_riccati"), ".hinf"
        ),
        "solve_periodic_dre": ".periodic",
    },
)

__all__ = [
    "GammaSearch",
    "PeriodicRiccatiSolution",
    "RiccatiError",
    "find_gamma_min",
    "solve_periodic_dre",
    "solve_periodic_filter_riccati",
    "solve_periodic_riccati",
]
