"""Figures of a gait: virtual constraints, theta'*(theta), torques, ground forces, stick figures."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_gait", "draw_robot", "skeleton"]


def skeleton(model) -> list[tuple[str, ...]]:
    """Polylines of named points to draw the robot: the legs (stance foot to swing foot) and the torso.

    ``model.skeleton`` if the model gives one; otherwise the points in order
    without the torso's, and hip -> each torso point.

    Parameters
    ----------
    model : HybridBipedModel
        The robot (its ``skeleton`` or ``point_names``).

    Returns
    -------
    list of tuple of str
    """
    sk = getattr(model, "skeleton", None)
    if sk:
        return [tuple(line) for line in sk]
    names = list(model.point_names)
    legs = tuple(n for n in names if "torso" not in n)
    return [legs] + [("hip", n) for n in names if "torso" in n]


def draw_robot(ax, model, q, origin=(0.0, 0.0), color="k", alpha=1.0, lw=2.0):
    """Stick figure of the biped at configuration q with the stance foot at ``origin`` (m).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    model : HybridBipedModel
        The robot (its points and skeleton).
    q : (n,) array
        Configuration (rad).
    origin : (float, float)
        Stance-foot position (m).
    color : color
        Line colour.
    alpha : float
        Opacity.
    lw : float
        Line width of the legs (the torso's is ``lw + 1``).
    """
    p = model.points(q)
    o = np.asarray(origin, dtype=float)
    for k, line in enumerate(skeleton(model)):
        xs = [p[name][0] + o[0] for name in line]
        ys = [p[name][1] + o[1] for name in line]
        ax.plot(xs, ys, "-", color=color, alpha=alpha, lw=lw if k == 0 else lw + 1)
    ax.plot(p["hip"][0] + o[0], p["hip"][1] + o[1], "o", color=color, alpha=alpha, ms=4)


def plot_gait(gait, path: str | Path | None = None):
    """Six panels describing one step of ``gait``; saved as PNG (atomically, its folder created) if ``path`` is given.

    A :class:`matplotlib.figure.Figure` on an Agg canvas: no pyplot, the
    user's matplotlib backend is left as it is.

    Parameters
    ----------
    gait : Gait
        The gait.
    path : str or Path, optional
        Where to save the PNG; None: not saved.

    Returns
    -------
    matplotlib.figure.Figure
    """
    orb = gait.orbit()
    st = orb.step
    th = orb.theta[st]
    t = orb.time[st]
    fig = Figure(figsize=(16, 8.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3)
    outside = {"fontsize": 8, "loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "borderaxespad": 0.0}
    viridis = matplotlib.colormaps["viridis"]
    m = gait.model
    labels = m.coordinate_labels
    ax = axes[0, 0]
    for i in m.actuated:
        ax.plot(th, orb.q[st, i], label=labels[i])
    ax.plot(th, orb.q[st, m.unactuated], "k--", label=f"{labels[m.unactuated]} (unactuated)")
    ax.set_xlabel("theta (rad)")
    ax.set_ylabel("angle (rad)")
    ax.set_title("virtual constraints q_a = phi_a(theta)")
    ax.invert_xaxis()
    ax.legend(**outside)
    ax.grid(alpha=0.3)

    ax = axes[0, 1]
    ax.plot(th, -np.sqrt(2 * orb.zeta[st]), "b")
    ax.set_xlabel("theta (rad)")
    ax.set_ylabel("theta' (rad/s)")
    ax.set_title(f"nominal theta'*(theta): period {gait.period:.4f} s, delta^2 Psi = {orb.stability:.3f}")
    ax.invert_xaxis()
    ax.grid(alpha=0.3)

    ax = axes[0, 2]
    for i, name in enumerate(m.torque_labels):
        ax.plot(t, orb.torque[st, i], label=name)
    ax.set_xlabel("time since impact (s)")
    ax.set_ylabel("torque (N m)")
    ax.set_title(f"feedforward torque: cost {gait.cost:.1f} N^2 m s / m")
    ax.legend(**outside)
    ax.grid(alpha=0.3)

    ax = axes[1, 0]
    ax.plot(t, orb.grf[st, 1], "g", label="F_y")
    ax.plot(t, orb.grf[st, 0], "m", label="F_x")
    ax.set_xlabel("time since impact (s)")
    ax.set_ylabel("stance force (N)")
    ax.set_title("ground reaction")
    ax.legend(**outside)
    ax.grid(alpha=0.3)

    ax = axes[1, 1]
    ratio = np.abs(orb.grf[st, 0]) / orb.grf[st, 1]
    mu = m.friction_coefficient
    lines = ax.plot(t, ratio, "k", label="|F_x / F_y|")
    lines.append(ax.axhline(mu, color="r", ls="--", label=f"ground mu = {mu:g}"))
    ax2 = ax.twinx()
    lines += ax2.plot(t, orb.swing_foot[st, 1] * 100, "c", label="swing-foot height")
    ax2.set_ylabel("swing-foot height (cm)", color="c")
    ax.set_xlabel("time since impact (s)")
    ax.set_ylabel("friction ratio |F_x / F_y| (1)")
    ax.set_title("friction use and swing-foot clearance")
    ax.legend(
        lines,
        [ln.get_label() for ln in lines],
        fontsize=8,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.15),
        ncol=3,
        borderaxespad=0.0,
    )
    ax.grid(alpha=0.3)

    ax = axes[1, 2]
    idx = np.linspace(orb.i_plus, orb.i_minus, 7).astype(int)
    for k, j in enumerate(idx):
        draw_robot(ax, m, orb.q[j], color=viridis(k / (len(idx) - 1)))
    ax.axhline(0, color="0.4", lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"one step: {gait.step_length:.3f} m at {gait.speed:.3f} m/s")
    fig.suptitle(f"gait of {m.description.name}: one step", fontsize=11)
    if path is not None:
        from .._io import atomic_output

        with atomic_output(Path(path), suffix=".tmp.png") as tmp:
            fig.savefig(tmp, dpi=110, format="png")
    return fig
