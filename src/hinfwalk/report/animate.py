"""Animated GIF of a simulated walk in world coordinates.

:func:`animate` draws the robot at the frame rate (the 1 ms samples are
downsampled to the last sample at or before each frame instant, see
:func:`frame_times`), with the camera following the hip, the ground through
the footholds (with a hatch mark every 10 cm and a label every metre of world
x), the stance leg and the swing leg in two colours (they swap at every
impact), the hip's trail, and the step counter, time and hip position in the
corner.

The view is fixed relative to the hip (x axis: x - x_hip, y axis: height above
the current stance foot), so the axes, ticks, labels and legend are drawn once
and every frame only redraws the moving artists on top of that background
(blitting): a full Agg redraw of the tick labels for each frame would cost
about three times as much. Frames are collected and written with
:class:`matplotlib.animation.PillowWriter` to a temporary ``.gif`` in the
target folder, then moved into place with :func:`os.replace`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from PIL import Image

from .._io import atomic_output
from ..sim.result import SimResult

__all__ = ["animate", "frame_times", "STANCE_COLOR", "SWING_COLOR"]

#: Colour of the stance leg (foot on the ground).
STANCE_COLOR = "tab:blue"
#: Colour of the swing leg.
SWING_COLOR = "tab:orange"
_TORSO_COLOR = "0.15"
_FIG_SIZE = (6.4, 3.6)
_AX_BOX = (0.085, 0.13, 0.895, 0.76)
_VIEW_HEIGHT = 1.75  # m, from 0.15 m below the stance foot
_VIEW_FLOOR = -0.15


def frame_times(res: SimResult, fps: float = 30, speed: float = 1.0) -> np.ndarray:
    """Simulation instants (s) shown by the frames of :func:`animate`.

    One frame every ``speed / fps`` seconds of simulated time from ``res.t[0]``
    up to ``res.t[-1]``: ``floor((t_end - t_0) * fps / speed + 1e-9) + 1``
    frames.

    Parameters
    ----------
    res : SimResult
        The run.
    fps : float
        Frames per second of the animation, > 0.
    speed : float
        Simulated seconds per second of animation, > 0.

    Returns
    -------
    (n_frames,) array

    Raises
    ------
    ValueError
        If ``fps`` or ``speed`` is not positive.
    """
    if not (fps > 0 and speed > 0):
        raise ValueError(f"fps and speed must be positive; got fps={fps!r}, speed={speed!r}")
    t0, t1 = float(res.t[0]), float(res.t[-1])
    dt = speed / fps
    n = int(np.floor((t1 - t0) / dt + 1e-9)) + 1
    return t0 + dt * np.arange(n)


class _BlitPillowWriter(PillowWriter):
    """PillowWriter that grabs the canvas buffer as it is (after blitting) instead of redrawing the figure.

    Every frame is mapped (no dithering) onto one palette of 128 colours taken
    from the first frame, which holds every colour of the scene (the legend
    shows them all): about 40 times faster than Pillow's per-frame median-cut
    quantization at GIF save time, and the colours do not flicker between frames.
    """

    _palette = None

    def grab_frame(self, **savefig_kwargs):
        rgb = Image.fromarray(np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy(), "RGB")
        if self._palette is None:
            self._palette = rgb.quantize(128, method=Image.Quantize.FASTOCTREE)
        # PillowWriter keeps its frames in ``_frames`` (matplotlib 3.11) and saves them in ``finish``
        self._frames.append(rgb.quantize(palette=self._palette, dither=Image.Dither.NONE))


def _footholds(res: SimResult) -> tuple[np.ndarray, np.ndarray]:
    """World position of the stance foot of every step, and the time it became the stance foot."""
    starts = np.r_[0, np.flatnonzero(res.step[1:] != res.step[:-1]) + 1]
    return np.asarray(res.stance_foot)[starts], np.asarray(res.t)[starts]


def _controller_name(res: SimResult) -> str:
    ctrl = res.meta.get("controller", "")
    if isinstance(ctrl, dict):
        ctrl = ctrl.get("name", "")
    return str(ctrl) if ctrl else ""


def _robot_title(model) -> str:
    d = getattr(model, "description", None)
    return d.name if d is not None else "biped"


def animate(
    res: SimResult,
    model,
    path,
    fps: float = 30,
    speed: float = 1.0,
    trail: bool = True,
    title: str | None = None,
    *,
    dpi: int = 100,
) -> Path:
    """Write an animated GIF of the run ``res`` and return its path.

    Parameters
    ----------
    res : SimResult
        The run (q and the world position of the stance foot at each sample).
    model : PlanarBiped
        For the kinematics (``model.points``).
    path : str or Path
        Target ``.gif`` file, written atomically (temporary file + ``os.replace``).
    fps : float
        Frames per second of the GIF.
    speed : float
        Simulated seconds per second of GIF (2.0 plays twice as fast). The
        frame count is ``len(frame_times(res, fps, speed))``.
    trail : bool
        Draw the path of the hip so far.
    title : str, optional
        Figure title (default: controller name, steps and duration).
    dpi : int
        Resolution; the figure is 6.4 x 3.6 in (640 x 360 pixels at 100 dpi).
        The view, at equal scale in x and y, is 1.75 m high (from 0.15 m below
        the stance foot) and about 3.7 m wide, centred on the hip.

    Returns
    -------
    pathlib.Path

    Notes
    -----
    Timing (measured on 2 cores, load ~1.3): a 10-step HZD run from the
    orbit (5.63 s simulated, 169 frames at 30 fps, 640 x 360, 0.78 MB)
    renders in 3.6 s, about 21 ms per frame, most of it Agg text and line
    drawing; the 5 %-deviated 10-step run (5.34 s, 161 frames) in 4.5-5 s.
    Redrawing the whole figure per frame (plain ``PillowWriter.grab_frame``)
    with per-frame median-cut quantization took 15 s for the same run.
    """
    path = Path(path)
    times = frame_times(res, fps, speed)
    n = len(times)
    idx = np.clip(np.searchsorted(res.t, times + 1e-12, side="right") - 1, 0, len(res.t) - 1)
    pts = model.points(res.q[idx])
    org = np.asarray(res.stance_foot, dtype=float)[idx]
    W = {k: np.asarray(v) + org for k, v in pts.items()}  # world coordinates, (n, 2) each
    hip = W["hip"]
    limbs = model.limbs  # polylines from the robot's description
    step_at = np.asarray(res.step)[idx]
    feet, feet_t = _footholds(res)

    # the view: equal scale, fixed height in metres, centred on the hip
    view_w = _VIEW_HEIGHT * (_AX_BOX[2] * _FIG_SIZE[0]) / (_AX_BOX[3] * _FIG_SIZE[1])
    all_x = np.concatenate([W[k][:, 0] for k in W] + [feet[:, 0]])
    x_lo, x_hi = float(all_x.min()) - view_w, float(all_x.max()) + view_w
    fs = feet[np.argsort(feet[:, 0], kind="stable")]
    gx = np.r_[x_lo, fs[:, 0], x_hi]
    gy = np.r_[fs[0, 1], fs[:, 1], fs[-1, 1]]
    hx = np.arange(np.ceil(x_lo * 10) / 10, x_hi, 0.1)  # hatch marks every 10 cm of world x
    hy = np.interp(hx, gx, gy)
    metres = np.arange(np.ceil(x_lo), np.floor(x_hi) + 1)

    fig = Figure(figsize=_FIG_SIZE, dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes(_AX_BOX)
    ax.set_xlim(-view_w / 2, view_w / 2)
    ax.set_ylim(_VIEW_FLOOR, _VIEW_FLOOR + _VIEW_HEIGHT)
    ax.set_xlabel("x − x_hip (m)", fontsize=8)
    ax.set_ylabel("height above the stance foot (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.2)
    if title is None:
        ctrl = _controller_name(res)
        title = (
            f"{_robot_title(model)} walking{(' — ' + ctrl) if ctrl else ''}: "
            f"{res.steps} steps in {res.t[-1] - res.t[0]:.2f} s"
        )
        if speed != 1.0:
            title += f" (played ×{speed:g})"
    fig.suptitle(title, fontsize=10, y=0.985)
    ax.legend(
        handles=[
            Line2D([], [], color=STANCE_COLOR, lw=3, label="stance leg"),
            Line2D([], [], color=SWING_COLOR, lw=3, label="swing leg"),
            Line2D([], [], color=_TORSO_COLOR, lw=4, label="torso"),
        ]
        + ([Line2D([], [], color="0.5", lw=0.8, label="hip path")] if trail else []),
        loc="upper right",
        fontsize=7,
        framealpha=0.85,
    )

    def dyn(artist):
        artist.set_animated(True)
        return artist

    (ground,) = ax.plot([], [], "-", color="0.3", lw=2.0)
    (hatch,) = ax.plot([], [], "-", color="0.6", lw=0.8)
    (foot_marks,) = ax.plot([], [], "^", color="0.25", ms=5)
    (trail_line,) = ax.plot([], [], "-", color="0.5", lw=0.8, alpha=0.8)
    (swing_line,) = ax.plot([], [], "-o", color=SWING_COLOR, lw=3.0, ms=3)
    (stance_line,) = ax.plot([], [], "-o", color=STANCE_COLOR, lw=3.0, ms=3)
    (torso_line,) = ax.plot([], [], "-", color=_TORSO_COLOR, lw=4.0)
    (hip_dot,) = ax.plot([], [], "o", color="k", ms=5)
    labels = [ax.text(0, 0, f"{m:g} m", ha="center", va="top", fontsize=7, color="0.35") for m in metres]
    info = ax.text(
        0.012,
        0.975,
        "",
        transform=ax.transAxes,
        ha="left",
        va="top",
        fontsize=8,
        family="monospace",
        bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9),
    )
    lines = (
        [ground, hatch, foot_marks] + ([trail_line] if trail else []) + [swing_line, stance_line, torso_line, hip_dot]
    )
    for a in lines + labels + [info]:
        dyn(a)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)

    with atomic_output(path, suffix=".tmp.gif") as tmp:
        writer = _BlitPillowWriter(fps=fps)
        with writer.saving(fig, tmp, dpi):
            for f in range(n):
                cx, cy = float(hip[f, 0]), float(org[f, 1])  # camera: hip x, stance-foot height

                # rel is called at once, for this frame only
                def rel(*names):
                    return [W[k][f, 0] - cx for k in names], [W[k][f, 1] - cy for k in names]  # noqa: B023

                stance_line.set_data(*rel(*limbs["stance"]))
                swing_line.set_data(*rel(*limbs["swing"]))
                torso_line.set_data(*rel(*limbs["torso"]))
                hip_dot.set_data([0.0], [float(hip[f, 1]) - cy])
                ground.set_data(gx - cx, gy - cy)
                hatch.set_data(
                    np.c_[hx - cx, hx - cx - 0.04, np.full_like(hx, np.nan)].ravel(),
                    np.c_[hy - cy, hy - cy - 0.04, np.full_like(hy, np.nan)].ravel(),
                )
                k = feet_t <= times[f] + 1e-12
                foot_marks.set_data(feet[k, 0] - cx, feet[k, 1] - cy)
                if trail:
                    trail_line.set_data(hip[: f + 1, 0] - cx, hip[: f + 1, 1] - cy)
                text = f"step {int(step_at[f]):2d}\nt = {times[f]:5.2f} s\nx_hip = {cx:5.2f} m"
                if res.status == "fall" and f == n - 1:
                    text += f"\nFALL: {res.fall_reason}"
                info.set_text(text)
                canvas.restore_region(background)
                for a in lines:
                    ax.draw_artist(a)
                for m, lab in zip(metres, labels):
                    if abs(m - cx) < view_w / 2 - 0.1:
                        lab.set_position((m - cx, float(np.interp(m, gx, gy)) - cy - 0.05))
                        ax.draw_artist(lab)
                ax.draw_artist(info)
                writer.grab_frame()
    return path
