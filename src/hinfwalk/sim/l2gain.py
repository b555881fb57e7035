"""The attenuation a closed loop actually achieves: finite-horizon L2 gains around the orbit, per physical channel.

A controller that claims an attenuation level gamma claims a bound on the
L2 gain from the disturbance to the performance output. This module measures
the gain the closed loop has, channel by channel, in physical units (rad/s
of walking-speed error per N of hip force, say), on its linearization along
the orbit, with the worst-case disturbance found by a singular-value
iteration, and checks it on the nonlinear simulator.

Closed loop. The idealized loop of the theory (``mode="continuous"``):
plant (q, dq), controller state z, measurement y = sensor(q, dq) + w_y,
torque tau(t, y, z) (:meth:`~hinfwalk.control.base.Controller.casadi_continuous`),

.. math::

    \\dot X = F(X, w) = \\begin{bmatrix} \\dot q \\\\ D^{-1}(B\\tau - H + G(q) w_c) \\\\ \\dot z \\end{bmatrix},
    \\qquad X = (q, \\dot q, z),

linearized along the nominal orbit X*(t) (the plant on the orbit, the
controller in its :meth:`~hinfwalk.control.base.Controller.nominal_state`):
dX' = A(t) dX + B(t) w by automatic differentiation. At the impact
(t = T, the swing foot's height h(q) = 0) the jump X+ = Delta(X-) (the impact
map and the controller's reset) is linearized with the event time, the
saltation matrix

.. math::

    S = D\\Delta + \\frac{(F^+ - D\\Delta\\, F^-)\\, \\nabla h^T}{\\nabla h^T F^-},

and an impact-map error p (post-impact velocities scaled by 1 + p) enters
as dX+ = S dX- + E p.

Gain. Over ``steps`` periods the map w -> z (z = C(t) dX + D(t) w, zero
initial state) is discretized on ``grid`` intervals per step (transition
and input matrices by the matrix exponential at the interval midpoint, w
held over an interval; second order in the interval), and its largest
singular value in the L2 norms (sum of h |.|^2 over the grid; one term per
impact for the impact-map channel) is found by Lanczos iterations on
G^* G with the forward and adjoint recursions (:func:`scipy.sparse.linalg.svds`),
so the worst-case input w* comes with it.

Outputs (``OUTPUTS``): ``speed``, the walking-speed error
theta' - theta*'(theta) (rad/s); ``eta``, the virtual-constraint error
q_a - phi_a(theta) (rad, all n_u); ``torque``, tau - tau*(theta) (N m, all n_u).
Channels: the physical ones of :mod:`hinfwalk.model.channels`, plus
``measurement:<i>`` (rad on the i-th measured position) and ``impact_map``
(a fraction of the post-impact velocities, one value per impact).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg
from scipy.sparse.linalg import LinearOperator, svds

from ..gait.gait import Gait
from ..gait.outputs import outputs, phase_of
from ..model.channels import parse_channels

__all__ = [
    "OUTPUTS",
    "ClosedLoopLinearization",
    "L2Gain",
    "linearize_closed_loop",
    "gain_operator",
    "l2_gain",
    "check_nonlinear",
    "design_l2_gain",
    "closed_loop_gains",
    "GAIN_CHANNELS",
    "GAIN_OUTPUTS",
]

#: Performance outputs: name -> unit.
OUTPUTS = {"speed": "rad/s", "eta": "rad", "torque": "N m"}


@dataclass(frozen=True)
class ClosedLoopLinearization:
    """The closed loop linearized along one period of the orbit.

    Attributes
    ----------
    t : ndarray (M + 1,)
        Grid of one step, 0 (just after the impact) to T (just before the next).
    Phi, Gam : ndarray (M, N_X, N_X), (M, N_X, m)
        Transition and input matrices of each grid interval (w held).
    Phi_half, Gam_half : same shapes
        The same over the first half of each interval (the output is taken
        at the interval midpoints: midpoint rule for the L2 norm).
    C, Dz : ndarray (M, p, N_X), (M, p, m)
        Output matrices at the interval midpoints.
    S : ndarray (N_X, N_X)
        Saltation matrix of the impact.
    E : ndarray (N_X, 1)
        Post-impact state change per unit impact-map error.
    channels, output : list of str, str
        The input channels and the output (:data:`OUTPUTS`).
    units : list of str
        The channels' units.
    meta : dict
        ``kinds`` of the channels, ``orbit_output_residual`` and what else the linearization reports.
    """

    t: np.ndarray
    Phi: np.ndarray
    Gam: np.ndarray
    Phi_half: np.ndarray
    Gam_half: np.ndarray
    C: np.ndarray
    Dz: np.ndarray
    S: np.ndarray
    E: np.ndarray
    channels: list
    units: list
    output: str
    meta: dict = field(default_factory=dict)

    @property
    def size(self) -> int:
        """N_X: the closed loop's state size (plant and controller)."""
        return int(self.S.shape[0])


def _interval_maps(A_mid: np.ndarray, B_mid: np.ndarray, t: np.ndarray):
    """(Phi, Gam, Phi_half, Gam_half) of each interval: exp of the midpoint matrices over h and h/2, w held."""
    M, NX = A_mid.shape[:2]
    m = B_mid.shape[2]
    out = [np.empty((M, NX, NX)), np.empty((M, NX, m)), np.empty((M, NX, NX)), np.empty((M, NX, m))]
    blk = np.zeros((NX + m, NX + m))
    for k in range(M):
        h = t[k + 1] - t[k]
        blk[:NX, :NX] = A_mid[k] * (h / 2)
        blk[:NX, NX:] = B_mid[k] * (h / 2)
        E = scipy.linalg.expm(blk)
        out[2][k], out[3][k] = E[:NX, :NX], E[:NX, NX:]
        # the whole interval: two halves with the same (midpoint) matrices
        out[0][k] = out[2][k] @ out[2][k]
        out[1][k] = out[2][k] @ out[3][k] + out[3][k]
    return out


@dataclass(frozen=True)
class L2Gain:
    """A measured finite-horizon L2 gain (module docstring).

    Attributes
    ----------
    channel, unit : str
        Input channel and its unit.
    output, output_unit : str
    gain : float
        Largest singular value of the linearized map over the horizon
        (output unit per input unit).
    steps : int
        Horizon in steps.
    t : ndarray (K,)
        Times of the worst-case input samples (s; for ``impact_map`` the impact times).
    worst_input : ndarray (K,)
        The worst-case input of unit L2 norm.
    iterations : int
    nonlinear : dict or None
        The check on the nonlinear simulator (:func:`check_nonlinear`).
    """

    channel: str
    unit: str
    output: str
    output_unit: str
    gain: float
    steps: int
    t: np.ndarray
    worst_input: np.ndarray
    iterations: int
    nonlinear: dict | None = None

    def summary(self) -> dict:
        """The scalar fields as a dict (no arrays; ``nonlinear`` if checked), as ``summary.json`` keeps them."""
        out = {
            "channel": self.channel,
            "unit": self.unit,
            "output": self.output,
            "output_unit": self.output_unit,
            "gain": self.gain,
            "steps": self.steps,
            "iterations": self.iterations,
        }
        if self.nonlinear is not None:
            out["nonlinear"] = self.nonlinear
        return out


def _channel_columns(model, controller, names):
    """Per channel: (kind, data) with kind "force" (extended column function index), "measurement"
    (index) or "impact".
    """
    out = []
    force_names = []
    for nm in names:
        if nm == "impact_map":
            out.append(("impact", None))
        elif nm.startswith("measurement:"):
            i = int(nm.split(":", 1)[1]) - 1
            if not 0 <= i < model.n:
                raise ValueError(f"channel {nm!r}: the measured positions are 1..{model.n}")
            out.append(("measurement", i))
        else:
            out.append(("force", len(force_names)))
            force_names.append(nm)
    chans = parse_channels(model, force_names) if force_names else None
    return out, chans


def _unit(name):
    if name == "impact_map":
        return "1 (fraction)"
    if name.startswith("measurement:"):
        return "rad"
    return "N" if name.startswith("hip_force") else "N m"


def linearize_closed_loop(
    controller, gait: Gait, channels, output: str = "speed", *, grid: int = 600
) -> ClosedLoopLinearization:
    """Linearize the continuous closed loop of ``controller`` along the orbit of ``gait`` (module docstring).

    Parameters
    ----------
    controller : Controller
        With :meth:`casadi_continuous` (and :meth:`casadi_jump` if it has a state).
    gait : Gait
        The orbit (its model is the plant: no model mismatch).
    channels : sequence of str
        Input channels (module docstring).
    output : {"speed", "eta", "torque"}
    grid : int
        Grid intervals per step (>= 50).

    Returns
    -------
    ClosedLoopLinearization
    """
    if output not in OUTPUTS:
        raise ValueError(f"output must be one of {', '.join(OUTPUTS)}; got {output!r}")
    if int(grid) != grid or grid < 50:
        raise ValueError(f"grid must be an integer >= 50; got {grid!r}")
    model = gait.model
    n = model.n
    names = list(channels)
    kinds, chans = _channel_columns(model, controller, names)
    cont = controller.casadi_continuous()
    if cont is None:
        raise ValueError(
            f"controller {controller.name!r} has no continuous form (casadi_continuous): no closed-loop linearization"
        )
    nz = int(controller.n_state)
    m = len(names)
    X = ca.SX.sym("X", 2 * n + nz)
    w = ca.SX.sym("w", m)
    t = ca.SX.sym("t")
    q, dq, z = X[:n], X[n : 2 * n], X[2 * n :]
    # measurement, with the measurement channels
    y_pos = q
    for k, (kind, data) in enumerate(kinds):
        if kind == "measurement":
            e = np.zeros(n)
            e[data] = 1.0
            y_pos = y_pos + ca.DM(e) * w[k]
    y = ca.vertcat(y_pos, dq) if controller.measures_velocities else y_pos
    tau, dz = cont(t, y, z)
    wc = ca.SX.zeros(n)
    if chans is not None:
        G = chans.generalized_force(model, q)
        idx = [k for k, (kind, _) in enumerate(kinds) if kind == "force"]
        wc = G @ ca.vertcat(*[w[k] for k in idx])
    ddq = model.casadi.forward_dynamics(q, dq, tau, wc)
    F = ca.vertcat(dq, ddq, dz)
    # outputs
    orb = gait.orbit()
    zeta = orb.casadi_zeta()
    th = phase_of(model, q)
    if output == "speed":
        zout = phase_of(model, dq) + ca.sqrt(2 * zeta(th))
    elif output == "eta":
        zout = outputs(gait, q, dq)["eta"]
    else:
        zout = tau
    lin = ca.Function(
        "closed_loop_jacobians",
        [t, X, w],
        [ca.jacobian(F, X), ca.jacobian(F, w), ca.jacobian(zout, X), ca.jacobian(zout, w), F, zout],
    )
    T = float(orb.period)
    tg = np.linspace(0.0, T, int(grid) + 1)
    theta = orb.theta_at(tg)
    Xs = np.array(
        [np.concatenate([*gait.state_on_section(float(th_)), controller.nominal_state(float(th_))]) for th_ in theta]
    )
    # interval midpoints
    tm = 0.5 * (tg[:-1] + tg[1:])
    thm = orb.theta_at(tm)
    Xm = np.array(
        [np.concatenate([*gait.state_on_section(float(th_)), controller.nominal_state(float(th_))]) for th_ in thm]
    )
    linm = lin.map(len(tm))
    A_m, B_m = (np.array(o) for o in linm(tm, Xm.T, np.zeros((m, len(tm))))[:2])
    NX = 2 * n + nz
    A_m = A_m.reshape(NX, len(tm), NX).transpose(1, 0, 2)
    B_m = B_m.reshape(NX, len(tm), m).transpose(1, 0, 2)
    outs = linm(tm, Xm.T, np.zeros((m, len(tm))))
    p = int(outs[5].shape[0])
    C = np.array(outs[2]).reshape(p, len(tm), NX).transpose(1, 0, 2)
    Dz = np.array(outs[3]).reshape(p, len(tm), m).transpose(1, 0, 2)
    residual = float(
        np.abs(np.array(lin.map(len(tg))(tg, Xs.T, np.zeros((m, len(tg))))[5])).max()
    )  # the output vanishes on the orbit
    Phi, Gam, Phi_h, Gam_h = _interval_maps(A_m, B_m, tg)
    S, Ej = _saltation(controller, model, Xs[-1], Xs[0], cont)
    # an impact-map channel acts only at the impact: its flow columns are zero
    return ClosedLoopLinearization(
        t=tg,
        Phi=Phi,
        Gam=Gam,
        Phi_half=Phi_h,
        Gam_half=Gam_h,
        C=C,
        Dz=Dz,
        S=S,
        E=Ej,
        channels=names,
        units=[_unit(nm) for nm in names],
        output=output,
        meta={
            "orbit_output_residual": residual,
            "controller": controller.name,
            "grid": int(grid),
            "period": T,
            "kinds": [k for k, _ in kinds],
        },
    )


def _saltation(controller, model, X_minus, X_plus_nominal, cont):
    """Saltation matrix S and impact-map column E of the closed loop's impact at the nominal pre-impact state."""
    n = model.n
    nz = int(controller.n_state)
    X = ca.SX.sym("X", 2 * n + nz)
    p = ca.SX.sym("p")
    q, dq, z = X[:n], X[n : 2 * n], X[2 * n :]
    qp, dqp, _, _ = model.casadi.impact(q, dq)
    dqp = dqp * (1 + p)
    jump = controller.casadi_jump()
    if nz == 0 or jump is None:
        zp = z
    elif jump.n_in() == 1:
        zp = jump(z)
    else:
        yp = ca.vertcat(qp, dqp) if controller.measures_velocities else qp
        zp = jump(z, yp)
    Xp = ca.vertcat(qp, dqp, zp)
    t = ca.SX.sym("t")
    y = ca.vertcat(q, dq) if controller.measures_velocities else q
    tau, dz = cont(t, y, z)
    F = ca.vertcat(dq, model.casadi.forward_dynamics(q, dq, tau, ca.DM.zeros(n)), dz)
    hgt = model.casadi.swing_foot(q)[1]
    fn = ca.Function("impact_lin", [X, p], [ca.jacobian(Xp, X), ca.jacobian(Xp, p), ca.jacobian(hgt, X), F, Xp])
    Fx = ca.Function("flow", [t, X], [F])
    DD, Ep, dh, Fm, Xp0 = (np.array(o) for o in fn(X_minus, 0.0))
    Fp = np.array(Fx(0.0, Xp0)).ravel()
    Fm = Fm.ravel()
    dh = dh.ravel()
    S = DD + np.outer(Fp - DD @ Fm, dh) / float(dh @ Fm)
    return S, Ep.reshape(-1, 1)


def gain_operator(lin: ClosedLoopLinearization, channel, steps: int) -> LinearOperator:
    """The map w -> z of ``lin`` over ``steps`` steps as a LinearOperator in Euclidean form (module docstring).

    ``channel`` is one channel name, or a list of flow channels (their
    inputs stacked at each grid interval). Inputs are ``u_k = sqrt(h_k) w_k``
    (flow channels; one entry per channel, grid interval and step) or the
    impact values (``impact_map``: one per step), outputs ``sqrt(h_k) z_k``, so
    that Euclidean norms are the L2 norms of the discretization; ``rmatvec``
    is the exact adjoint (the backward recursion of the same matrices).

    Parameters
    ----------
    lin : ClosedLoopLinearization
        The closed loop.
    channel : str or list of str
        The input channel(s) (``impact_map`` alone).
    steps : int
        Horizon in steps, >= 1.

    Returns
    -------
    scipy.sparse.linalg.LinearOperator

    Raises
    ------
    ValueError
        If a channel is not one of ``lin``'s, ``steps`` is not an integer >= 1, or ``impact_map`` is combined with
        other channels.
    """
    names = [channel] if isinstance(channel, str) else list(channel)
    for nm in names:
        if nm not in lin.channels:
            raise ValueError(f"channel must be among {lin.channels}; got {nm!r}")
    if int(steps) != steps or steps < 1:
        raise ValueError(f"steps must be an integer >= 1; got {steps!r}")
    idx = [lin.channels.index(nm) for nm in names]
    impact = any(lin.meta["kinds"][c] == "impact" for c in idx)
    if impact and len(idx) > 1:
        raise ValueError("the impact-map channel is measured alone")
    M = len(lin.Phi)
    sqrt_h = np.sqrt(np.diff(lin.t))
    NX = lin.size
    p = lin.C.shape[1]
    m = len(idx)
    Gam = lin.Gam[:, :, idx]
    Gh = lin.Gam_half[:, :, idx]
    Dz = lin.Dz[:, :, idx]
    CPh = np.einsum("kpi,kij->kpj", lin.C, lin.Phi_half)  # the midpoint output from the interval's start
    CGh = np.einsum("kpi,kij->kpj", lin.C, Gh) + Dz
    n_in = steps if impact else steps * M * m
    n_out = steps * M * p

    # The recursions below are the only sequential part: one small matrix-vector product per sample in Python;
    # inputs and outputs are mapped outside the loop, all samples at once.
    Phi = list(lin.Phi)
    PhiT = [P.T.copy() for P in lin.Phi]

    def forward(u):
        u = np.asarray(u).ravel()
        xs = np.empty((steps, M, NX))  # the state at the start of each interval
        if impact:
            drive = np.zeros((M, NX))
        else:
            w = u.reshape(steps, M, m) / sqrt_h[None, :, None]
            drive_all = np.einsum("kim,skm->ski", Gam, w)
        x = np.zeros(NX)
        for s in range(steps):
            drive = drive if impact else drive_all[s]
            xs_s = xs[s]
            for k in range(M):
                xs_s[k] = x
                x = Phi[k] @ x + drive[k]
            x = lin.S @ x + (lin.E[:, 0] * u[s] if impact else 0.0)
        out = np.einsum("kpi,ski->skp", CPh, xs)
        if not impact:
            out += np.einsum("kpm,skm->skp", CGh, w)
        return (out * sqrt_h[None, :, None]).ravel()

    def adjoint(v):
        zk = np.asarray(v).ravel().reshape(steps, M, p) * sqrt_h[None, :, None]
        drive_all = np.einsum("kpi,skp->ski", CPh, zk)
        lams = np.empty((steps, M, NX))  # the costate at the end of each interval
        lam = np.zeros(NX)
        g = np.zeros(steps)
        for s in reversed(range(steps)):
            if impact:
                g[s] = lin.E[:, 0] @ lam
            lam = lin.S.T @ lam
            drive, lams_s = drive_all[s], lams[s]
            for k in reversed(range(M)):
                lams_s[k] = lam
                lam = PhiT[k] @ lam + drive[k]
        if impact:
            return g
        g = (np.einsum("kim,ski->skm", Gam, lams) + np.einsum("kpm,skp->skm", CGh, zk)) / sqrt_h[None, :, None]
        return g.ravel()

    return LinearOperator((n_out, n_in), matvec=forward, rmatvec=adjoint, dtype=float)


def l2_gain(lin: ClosedLoopLinearization, channel: str, *, steps: int = 10, tol: float = 1e-6, seed: int = 0) -> L2Gain:
    """The finite-horizon L2 gain of ``lin`` from one channel to its output over ``steps`` steps (module docstring).

    Parameters
    ----------
    lin : ClosedLoopLinearization
    channel : str
        One of ``lin.channels``.
    steps : int
        Horizon (steps of the orbit), >= 1.
    tol : float
        Relative tolerance of the singular-value iteration.
    seed : int
        Seed of the starting vector.

    Returns
    -------
    L2Gain
    """
    op = gain_operator(lin, channel, steps)
    count = {"n": 0}

    def counted(f):
        def g(x):
            count["n"] += 1
            return f(x)

        return g

    op_c = LinearOperator(op.shape, matvec=counted(op.matvec), rmatvec=counted(op.rmatvec), dtype=float)
    sigma, u = _largest_singular(op_c, tol=tol, seed=seed)
    c = lin.channels.index(channel)
    sqrt_h = np.sqrt(np.diff(lin.t))
    if lin.meta["kinds"][c] == "impact":
        wt = np.arange(1, steps + 1) * lin.meta["period"]
        worst = u
    else:
        wt = np.concatenate([s * lin.meta["period"] + lin.t[:-1] for s in range(steps)])
        worst = u / np.tile(sqrt_h, steps)
    if worst[np.argmax(np.abs(worst))] < 0:
        worst = -worst
    return L2Gain(
        channel=channel,
        unit=lin.units[c],
        output=lin.output,
        output_unit=OUTPUTS[lin.output],
        gain=sigma,
        steps=int(steps),
        t=wt,
        worst_input=worst,
        iterations=count["n"],
    )


def _output_samples(res, gait: Gait, output: str, controller=None):
    """The output at the logged samples of a run (module docstring); tau*(theta) from the orbit."""
    model = gait.model
    th = res.q @ model.phase_row
    dth = res.dq @ model.phase_row
    if output == "speed":
        orb = gait.orbit()
        return (dth + np.sqrt(2 * orb.zeta_at(np.clip(th, gait.theta_minus, gait.theta_plus))))[:, None]
    if output == "eta":
        act = np.asarray(model.actuated)
        phi = np.array([gait.q_star(float(x))[act] for x in th])
        return res.q[:, act] - phi
    orb = gait.orbit()
    sl = orb.step
    tau_star = np.stack([np.interp(-th, -orb.theta[sl], orb.torque[sl][:, j]) for j in range(model.n_u)], axis=1)
    return res.torque - tau_star


def check_nonlinear(gain: L2Gain, controller, gait: Gait, *, amplitudes=(1.0, 0.25), sample_time: float = 5e-4) -> dict:
    """Drive the nonlinear closed loop (continuous mode, from the orbit) with the worst-case input and measure
    ||z|| / ||w||.

    The input is ``a * w*(t) / max|w*|`` for each peak amplitude ``a`` (the
    channel's unit); the ratio tends to the linear gain as ``a`` -> 0.
    Only flow channels (forces, moments, torques) are checked.

    Parameters
    ----------
    gain : L2Gain
        The linear gain and its worst-case input.
    controller : Controller
        The controller (with a continuous form).
    gait : Gait
        The orbit (the runs start on it).
    amplitudes : sequence of float
        Peak amplitudes of the input (the channel's unit).
    sample_time : float
        Sample time (s) at which the output is read.

    Returns
    -------
    dict
        ``{"amplitudes": [...], "ratios": [...], "linear": gain, "status": [...]}``

    Raises
    ------
    ValueError
        For the impact-map or a measurement channel.
    """
    from .disturbances import ChannelSignal
    from .simulator import SimOptions, Simulator

    if gain.channel == "impact_map" or gain.channel.startswith("measurement:"):
        raise ValueError(f"the nonlinear check drives force channels only; got {gain.channel!r}")
    peak = float(np.abs(gain.worst_input).max())
    q0, dq0 = gait.initial_state()
    ratios, status = [], []
    for a in amplitudes:
        sig = gain.worst_input * (float(a) / peak)
        dist = ChannelSignal(gain.channel, gain.t, sig)
        sim = Simulator(
            gait.model,
            controller,
            sample_time=sample_time,
            disturbance=dist,
            mode="continuous",
            options=SimOptions(max_step_time=3.0),
        )
        res = sim.run(q0, dq0, steps=gain.steps, t_max=gain.t[-1] + 2.0)
        status.append(res.status)
        mask = res.t <= gain.t[-1] + (gain.t[1] - gain.t[0])
        zs = _output_samples(res, gait, gain.output, controller)[mask]
        wn = np.sqrt(np.trapezoid(sig**2, gain.t))
        zn = np.sqrt(np.sum(zs**2) * sample_time)
        ratios.append(float(zn / wn))
    return {"amplitudes": [float(a) for a in amplitudes], "ratios": ratios, "linear": gain.gain, "status": status}


def design_l2_gain(design, gait: Gait, inputs: np.ndarray | None = None, *, steps: int = 10, seed: int = 0) -> dict:
    r"""The L2 gain of an output-feedback design on its own linear model, to compare with its gamma.

    The closed loop of Theorem 1 on the error system (79)-(85): the plant
    error x and the observer's estimate xi (with its disturbance states, if
    any: xi_a, A_a, L_a of :mod:`hinfwalk.control.disturbance_observer`),

    .. math::

        \dot x = A x - B_2 K \xi + B_1 w, \qquad
        \dot \xi_a = A_a \xi_a - B_{2,a} K \xi + L_a (C_2 x + D_{21} w - C_{2,a} \xi_a)
                     + \gamma^{-2} B_{1,a} B_{1,a}^T P_a \xi_a,

    K = B_2^T P, z = C_1 x - D_12 K xi, with the jumps the synthesis assumed
    (x+ = J_P x-, the estimation error e = x - xi jumping with J). Theorem 1
    claims its L2 gain from w (in the design's units: sigma_y, sigma_c) to z is
    below gamma.

    Parameters
    ----------
    design : OutputFeedbackDesign
    gait : Gait
        The design's gait (for the blended jump and the disturbance states).
    inputs : ndarray (N, 2n, m), optional
        Input columns of the plant error to measure instead of the design's
        w = [w_y; w_c] (e.g. one physical channel: no measurement part).
    steps : int
        Horizon in steps.
    seed : int
        Seed of the starting vector of the largest-singular-value iteration.

    Returns
    -------
    dict ``{"gain": float, "gamma": float, "steps": int}``
    """
    from ..control.disturbance_observer import augmented_filter_system
    from ..transverse.error_system import blended_error_jump

    err = design.error
    model = gait.model
    t = err.t
    N = len(t)
    nx = err.A.shape[1]
    nd = design.n_disturbance
    na = nx + nd
    Ps = np.array([design.P.P_at(tk) for tk in t])
    Zs = np.array([design.Z.P_at(tk) for tk in t])
    sig = np.asarray(design.sigma_y, dtype=float)
    from ..control.output_feedback import error_input

    channels = design.meta.get("channel_spec")
    B1d = error_input(err, model, design.sigma_c, channels)
    if nd:
        aug = augmented_filter_system(err, model, design.disturbance, B1=B1d)
        Aa, C2a, Ja = aug["A"], aug["C2"] / sig[:, None], aug["jump"]
    else:
        Aa, C2a, Ja = err.A, err.C2 / sig[:, None], err.jump
    C2 = err.C2 / sig[:, None]
    if inputs is None:
        Bw = B1d
        Dw = (
            np.hstack([np.eye(model.n), np.zeros((model.n, B1d.shape[2] - model.n))]) / sig[:, None]
        )  # w_y enters y only
    else:
        Bw = np.asarray(inputs, dtype=float)
        Dw = np.zeros((C2.shape[0], Bw.shape[2]))
    m = Bw.shape[2]
    g2 = 1.0 / design.gamma**2
    JP = err.jump if design.jump == "impact" else blended_error_jump(err, gait)
    NX = nx + na
    A_cl = np.zeros((N, NX, NX))
    B_cl = np.zeros((N, NX, m))
    C_cl = np.zeros((N, err.C1.shape[0], NX))
    for k in range(N):
        K = err.B2[k].T @ Ps[k]
        La = Zs[k] @ C2a.T
        A_cl[k, :nx, :nx] = err.A[k]
        A_cl[k, :nx, nx : nx + nx] = -err.B2[k] @ K
        A_cl[k, nx:, :nx] = La @ C2
        A_cl[k, nx:, nx:] = Aa[k] - La @ C2a
        A_cl[k, nx : nx + nx, nx : nx + nx] += -err.B2[k] @ K + g2 * (B1d[k] @ B1d[k].T) @ Ps[k]
        B_cl[k, :nx] = Bw[k]
        B_cl[k, nx:] = La @ Dw
        C_cl[k, :, :nx] = err.C1
        C_cl[k, :, nx : nx + nx] = -err.D12 @ K
    S = np.zeros((NX, NX))
    S[:nx, :nx] = JP
    S[nx:, nx:] = Ja
    S[nx : nx + nx, :nx] = JP - err.jump  # xi+ = J_P x - J (x - xi): the estimation error jumps with J
    Phi, Gam, Phi_h, Gam_h = _interval_maps(0.5 * (A_cl[:-1] + A_cl[1:]), 0.5 * (B_cl[:-1] + B_cl[1:]), t)
    lin = ClosedLoopLinearization(
        t=t,
        Phi=Phi,
        Gam=Gam,
        Phi_half=Phi_h,
        Gam_half=Gam_h,
        C=0.5 * (C_cl[:-1] + C_cl[1:]),
        Dz=np.zeros((N - 1, err.C1.shape[0], m)),
        S=S,
        E=np.zeros((NX, 1)),
        channels=[f"w{i}" for i in range(m)],
        units=["design"] * m,
        output="design",
        meta={"period": float(err.period), "kinds": ["force"] * m},
    )
    gain, _ = _largest_singular(gain_operator(lin, lin.channels, steps), tol=1e-6, seed=seed)
    return {"gain": gain, "gamma": float(design.gamma), "steps": int(steps)}


def _largest_singular(op: LinearOperator, *, tol: float, seed: int) -> tuple[float, np.ndarray]:
    """(sigma_max, its right singular vector) of ``op``: Lanczos (svds), or a dense SVD for a handful of inputs."""
    if op.shape[1] <= 32:
        dense = np.column_stack([op.matvec(e) for e in np.eye(op.shape[1])])
        _, sv, vt = np.linalg.svd(dense, full_matrices=False)
        return float(sv[0]), vt[0]
    _, sv, vt = svds(op, k=1, tol=tol, v0=np.random.default_rng(seed).normal(size=min(op.shape)))
    return float(sv[0]), vt[0]


#: The channels and outputs of :func:`closed_loop_gains` (RABBIT-independent names).
GAIN_CHANNELS = ("hip_force_x", "hip_force_y", "torso_moment", "ankle_moment", "impact_map", "measurement:1")
GAIN_OUTPUTS = ("speed", "eta")


def closed_loop_gains(
    controller,
    gait: Gait,
    *,
    channels=GAIN_CHANNELS,
    outputs=GAIN_OUTPUTS,
    steps: int = 10,
    grid: int = 400,
    check: str | None = "hip_force_x",
    check_amplitudes=(1.0, 0.25),
) -> dict:
    """Every (channel, output) gain of a controller's closed loop over ``steps`` steps, and one nonlinear check.

    Measurement channels are left out for a controller that measures
    velocities too (its y includes q'; the channel here perturbs positions only).

    Parameters
    ----------
    controller : Controller
        The controller (with a continuous form).
    gait : Gait
        The orbit.
    channels : sequence of str
        Input channels (:data:`GAIN_CHANNELS` by default).
    outputs : sequence of str
        Outputs (:data:`OUTPUTS` keys; ``speed`` and ``eta`` by default).
    steps : int
        Horizon in steps.
    grid : int
        Grid points of the linearization along the period.
    check : str, optional
        The channel whose speed gain is checked on the nonlinear loop (:func:`check_nonlinear`); None: no check.
    check_amplitudes : sequence of float
        The check's peak amplitudes.

    Returns
    -------
    dict
        ``{"gains": {output: {channel: {"gain", "unit"}}}, "nonlinear": {...} or None, "steps", "residual"}``.
    """
    chans = [c for c in channels if not (c.startswith("measurement:") and controller.measures_velocities)]
    out = {"gains": {}, "steps": int(steps), "nonlinear": None, "residual": {}}
    for o in outputs:
        lin = linearize_closed_loop(controller, gait, chans, o, grid=grid)
        out["residual"][o] = lin.meta["orbit_output_residual"]
        out["gains"][o] = {}
        for c in chans:
            g = l2_gain(lin, c, steps=steps)
            out["gains"][o][c] = {"gain": g.gain, "unit": f"{g.output_unit} per {g.unit}"}
            if check is not None and c == check and o == "speed":
                out["nonlinear"] = {
                    "channel": c,
                    "output": o,
                    **check_nonlinear(g, controller, gait, amplitudes=check_amplitudes),
                }
    return out
