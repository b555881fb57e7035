"""Impact-aware references: the virtual constraint blended from the post-impact output.

After an impact off the orbit (a landing on lower ground, a perturbed impact
map) the outputs eta = q_a - phi_a(theta) and eta' jump to values far from
zero (a -5 degree landing leaves |eta+| ~ 0.44 rad, |eta'+| ~ 2.7 rad/s).
A controller that regulates eta to zero at once commands large torques in the
first samples of the step, and those torques can pull the stance foot off
the ground. The impact-aware reference (the deadbeat correction polynomial of
Morris and Grizzle, IEEE TAC 54(8), 2009, here in the phase) starts the
reference at the post-impact output and blends it into the virtual
constraint over the first ``fraction`` of the step:

    q_a,ref(theta) = phi_a(theta) + c(theta),
    c(theta) = eta0 H0(lam) + m H1(lam),   lam = (theta_0 - theta) / L,  L = fraction (theta+ - theta-),

with eta0 = eta(theta_0), m = -L d eta/d theta (theta_0) (so c' matches
eta'/theta' at the start) and the quintic Hermite basis

    H0 = 1 - 10 lam^3 + 15 lam^4 - 6 lam^5,   H1 = lam - 6 lam^3 + 8 lam^4 - 3 lam^5,

so that c, c' and c'' vanish at lam = 1 (the end of the blend; c = 0 after
it) and c'' = 0 at lam = 0. The regulated output is
eta~ = q_a - phi_a(theta) - c(theta); right after the impact eta~ = 0 and
eta~' = 0 whatever the landing, and for lam >= 1 it is the designed eta.
Before lam = 0 (the robot moving backwards) c continues linearly.

Why the H-infinity design stays valid: the blend is part of the reference,
not of the feedback. The controller regulates eta~, whose dynamics under the
input-output linearization are eta~'' = v exactly, as designed; on the
nominal orbit eta+ = 0, so c = 0 and the orbit, its transverse linearization
and every gain are unchanged. What changes is the impact: the reset of the
reference makes the post-impact transverse state (I+, 0, 0), i.e. the jump of
the transverse linearization becomes Pi F with Pi = diag(1, 0, ..., 0) (see
:func:`hinfwalk.transverse.blended_jump`), plus an exogenous, decaying input
g_eta c + g_eta' c' into the I-row during the blend (linear in the
pre-impact state). A design made with the jump Pi F
(``jump="blended"``) accounts for the first exactly; the closed-loop
Poincaré-map certificate (``hinfwalk.sim.poincare``) covers both.

The blend state b (2 n_u + 1 entries: eta0 (n_u), d eta/d theta at theta_0
(n_u), theta_0; 9 for RABBIT) is part of the controller's state; b = 0 is
"no correction".
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from .._validation import check_positive
from .gait import Gait

__all__ = ["ImpactBlend"]

#: Smallest |theta'| (rad/s) used to turn eta' into d eta / d theta at the blend start.
_MIN_PHASE_RATE = 0.05


def _hermite(lam):
    """Quintic Hermite basis H0, H1 and their first two lam-derivatives (CasADi or NumPy)."""
    l2 = lam * lam
    l3 = l2 * lam
    l4 = l3 * lam
    l5 = l4 * lam
    h0 = 1 - 10 * l3 + 15 * l4 - 6 * l5
    h0l = -30 * l2 + 60 * l3 - 30 * l4
    h0ll = -60 * lam + 180 * l2 - 120 * l3
    h1 = lam - 6 * l3 + 8 * l4 - 3 * l5
    h1l = 1 - 18 * l2 + 32 * l3 - 15 * l4
    h1ll = -36 * lam + 96 * l2 - 60 * l3
    return (h0, h0l, h0ll), (h1, h1l, h1ll)


class ImpactBlend:
    """The impact-aware reference of a gait (module docstring).

    Parameters
    ----------
    gait : Gait
        Whose virtual constraints phi_a(theta) are blended into.
    fraction : float
        Share of the step, in (0, 1], over which the correction decays to zero
        (measured in the phase theta).
    """

    def __init__(self, gait: Gait, fraction: float = 0.5):
        fraction = check_positive(fraction, "blend fraction")
        if fraction > 1.0:
            raise ValueError(f"blend fraction must be in (0, 1] (a share of the step); got {fraction!r}")
        self.gait = gait
        self.fraction = float(fraction)
        self.length = self.fraction * (gait.theta_plus - gait.theta_minus)  # L > 0 (rad of theta)
        self.n_u = gait.model.n_u
        #: Length of the blend state (eta0 (n_u), d eta / d theta (n_u), theta_0).
        self.n_state = 2 * self.n_u + 1

    @property
    def state_labels(self) -> tuple:
        """Names of the blend state's entries."""
        return tuple(
            [f"blend eta0_{i + 1}" for i in range(self.n_u)]
            + [f"blend deta0_{i + 1}/dtheta" for i in range(self.n_u)]
            + ["blend theta0"]
        )

    def nominal_state(self) -> np.ndarray:
        """The blend state on the orbit (no correction; theta0 = theta+)."""
        return np.r_[np.zeros(2 * self.n_u), self.gait.theta_plus]

    # -- symbolic -------------------------------------------------------------------------
    def state_from(self, q, dq, phi, dphi):
        """Blend state b (2 n_u + 1) that makes eta~ = 0 and eta~' = 0 at the state (q, dq).

        ``phi`` and ``dphi`` are phi_a and phi_a' at theta(q) (CasADi (n_u,)).

        Parameters
        ----------
        q, dq : CasADi (n,)
            The (post-impact) state (rad, rad/s).
        phi, dphi : CasADi (n_u,)
            phi_a(theta) (rad) and d phi_a/d theta at theta(q).

        Returns
        -------
        CasADi (2 n_u + 1,)
            (eta0, d eta/d theta at theta_0, theta_0); the phase rate is kept at least
            ``_MIN_PHASE_RATE`` away from 0.
        """
        from .outputs import phase_of

        m = self.gait.model
        act = [int(i) for i in m.actuated]
        theta = phase_of(m, q)
        dtheta = phase_of(m, dq)
        eta = ca.vertcat(*[q[i] for i in act]) - phi
        deta = ca.vertcat(*[dq[i] for i in act]) - dphi * dtheta
        # theta' is negative walking forward; keep its sign, bound it away from 0
        rate = ca.if_else(dtheta < 0, ca.fmin(dtheta, -_MIN_PHASE_RATE), ca.fmax(dtheta, _MIN_PHASE_RATE))
        return ca.vertcat(eta, deta / rate, theta)

    def offset(self, theta, b):
        """Correction c(theta) and its theta-derivatives c', c'' (CasADi (n_u,) each) for the blend state b.

        Parameters
        ----------
        theta : CasADi scalar
            Phase (rad).
        b : CasADi (2 n_u + 1,)
            Blend state (:meth:`state_from`).

        Returns
        -------
        c, dc, ddc : CasADi (n_u,)
            c(theta) (rad) and its first and second derivatives in theta.
        """
        nu = self.n_u
        eta0, slope0, theta0 = b[0:nu], b[nu : 2 * nu], b[2 * nu]
        L = self.length
        lam = (theta0 - theta) / L
        m = -L * slope0  # dc/dlam at lam = 0
        lam_c = ca.fmin(lam, 1.0)
        (h0, h0l, h0ll), (h1, h1l, h1ll) = _hermite(lam_c)
        c_in = eta0 * h0 + m * h1
        cl_in = eta0 * h0l + m * h1l
        cll_in = eta0 * h0ll + m * h1ll
        before = lam < 0  # linear continuation (C2 at lam = 0 since H0'' = H1'' = 0 there)
        c = ca.if_else(before, eta0 + m * lam, c_in)
        c_lam = ca.if_else(before, m, cl_in)
        c_lamlam = ca.if_else(before, 0 * m, cll_in)
        # d/dtheta = -(1/L) d/dlam
        return c, -c_lam / L, c_lamlam / L**2

    # -- numeric (analysis, tests, figures) ------------------------------------------------
    def offset_numeric(self, theta, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """NumPy version of :meth:`offset` for one theta (float) and b (2 n_u + 1,).

        Parameters
        ----------
        theta : float
            Phase (rad).
        b : (2 n_u + 1,) array
            Blend state.

        Returns
        -------
        c, dc, ddc : (n_u,) array
        """
        th = ca.SX.sym("th")
        bs = ca.SX.sym("b", self.n_state)
        fn = ca.Function("blend_offset", [th, bs], list(self.offset(th, bs)))
        return tuple(np.asarray(v, dtype=float).ravel() for v in fn(float(theta), np.asarray(b, dtype=float)))

    def state_numeric(self, q, dq) -> np.ndarray:
        """NumPy version of :meth:`state_from` (b (2 n_u + 1,) at the state (q, dq)).

        Parameters
        ----------
        q, dq : (n,) array
            The state (rad, rad/s).

        Returns
        -------
        (2 n_u + 1,) array
        """
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        m = self.gait.model
        theta = float(q @ np.asarray(m.phase_row, dtype=float))
        phi, dphi = self.gait.phi(theta), self.gait.dphi(theta)
        return np.asarray(self._state_function(q, dq, phi, dphi), dtype=float).ravel()

    @functools.cached_property
    def _state_function(self) -> ca.Function:
        """:meth:`state_from` as a CasADi function of (q, dq, phi, dphi), built once (building it took
        0.8 ms of every run's start)."""
        m = self.gait.model
        qs, dqs = ca.SX.sym("q", m.n), ca.SX.sym("dq", m.n)
        ps, dps = ca.SX.sym("phi", m.n_u), ca.SX.sym("dphi", m.n_u)
        return ca.Function("blend_state", [qs, dqs, ps, dps], [self.state_from(qs, dqs, ps, dps)])

    def __repr__(self) -> str:
        return f"ImpactBlend(fraction={self.fraction})"
