"""How late may a controller learn of a shove? The push limit of position-only feedback.

The atlas's ``push`` family (a forward shove at the hip, 10 ms in the middle of
the second step) is the one force family in which the robust H-infinity output
feedback survives less than HZD. This study measures why, in three parts:

1. **The designs as they are.** The largest forward push each design survives
   over ``steps`` steps (the atlas's criterion: no fall, unilateral contact,
   friction coefficient mu): HZD and the H-infinity state feedback (joint
   velocities measured) and the H-infinity output feedback (positions only),
   all in their robust configuration.
2. **An informed output feedback.** The same output feedback told the push
   exactly (:meth:`~hinfwalk.control.observer.ObserverBasedController.with_known_force`:
   its observer's model, its law and its contact-aware torque all use the true
   force) from its k-th sample after the onset on (k = 1: the first sample,
   which the velocity-feedback designs also react at, since a shove changes
   the velocities at once). This is an upper bound for *any* estimator of the
   push that needs k samples to see it: no observer can do better than
   knowing the force.
3. **What the encoders see.** The largest change of a measured position
   that the push has caused at each of those samples (the same run with and
   without the push), beside the design's measurement scale sigma_y: a
   position moves by about a t^2 / 2 after the force a t has started, so a
   shove is invisible in the positions for its first milliseconds.
4. **Longer pushes.** The same designs as they are against the same impulse
   spread over a longer time (30 and 100 ms by default), which the positions
   do show in time.

Measured on RABBIT (1 ms samples, the push starting 0.25 ms before a sample):
see :func:`push_limit` and ARCHITECTURE.md.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .._io import atomic_write_json, atomic_write_text

__all__ = ["PushLimitResult", "PushLimitRow", "PositionSignature", "push_limit", "result_cache", "REFERENCE_DESIGNS"]

#: The designs of part 1: (row label, controller type), each in its robust configuration.
REFERENCE_DESIGNS = (
    ("HZD (velocities measured)", "hzd"),
    ("H-inf state feedback (velocities measured)", "hinf_state_feedback"),
    ("H-inf output feedback (positions only)", "hinf_output_feedback"),
)


@dataclass(frozen=True)
class PushLimitRow:
    """One design's largest forward push.

    Attributes
    ----------
    label : str
        The design.
    controller : str
        Its controller type (robust configuration).
    knows_from_sample : int or None
        For an informed output feedback: the sample (1 = the first after the push's onset) from which it is
        told the push; None: told nothing.
    knows_after : float or None
        The same as a delay (s) after the onset.
    max_push : float
        Largest impulse (N s) survived (to ``resolution``); ``lo`` if even that falls.
    survives_lo : bool
        Whether the bracket's lower end was survived (False: ``max_push`` is only an upper bound).
    capped : bool
        Whether the bracket's upper end was survived (``max_push`` is then a lower bound).
    fall_above : str or None
        How the design falls at the smallest failing impulse found.
    duration : float or None
        The push's length (s) if it is not the study's (a longer push, part 4), else None.
    """

    label: str
    controller: str
    knows_from_sample: int | None
    knows_after: float | None
    max_push: float
    survives_lo: bool
    capped: bool
    fall_above: str | None
    duration: float | None = None


@dataclass(frozen=True)
class PositionSignature:
    """What the push has done to the measured positions by a sample.

    Attributes
    ----------
    sample : int
        1 = the first sample after the onset.
    time_after_onset : float
        s.
    max_position_change : float
        Largest |q_i(with push) - q_i(without)| over the coordinates (rad) at that sample.
    sigma_y : float
        The output feedback's measurement scale (rad), for comparison.
    """

    sample: int
    time_after_onset: float
    max_position_change: float
    sigma_y: float


@dataclass(frozen=True)
class PushLimitResult:
    """The push-limit study (module docstring): ``rows`` (parts 1 and 2) and ``signature`` (part 3).

    Attributes
    ----------
    rows : tuple of PushLimitRow
    signature : tuple of PositionSignature
        At the impulse ``signature_impulse``.
    signature_impulse : float
        N s: the largest push the best velocity-feedback design survives.
    onset : float
        The push's start (s).
    duration : float
        Its length (s).
    sample_time : float
        The controllers' sample time (s).
    steps : int
        Steps each run must walk.
    resolution : float
        Of the bisections (N s).
    meta : dict
        Anything else (robot, bracket).
    """

    rows: tuple
    signature: tuple
    signature_impulse: float
    onset: float
    duration: float
    sample_time: float
    steps: int
    resolution: float
    meta: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """A JSON-able dict (:meth:`load` reads it back).

        Returns
        -------
        dict
        """
        d = asdict(self)
        d["rows"] = [asdict(r) for r in self.rows]
        d["signature"] = [asdict(s) for s in self.signature]
        return d

    def save(self, path) -> Path:
        """Write the result as JSON, atomically.

        Parameters
        ----------
        path : str or Path
            The file (``.json``).

        Returns
        -------
        Path
        """
        return atomic_write_json(path, self.to_dict())

    @classmethod
    def load(cls, path) -> PushLimitResult:
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        PushLimitResult
        """
        d = json.loads(Path(path).read_text())
        d["rows"] = tuple(PushLimitRow(**r) for r in d["rows"])
        d["signature"] = tuple(PositionSignature(**s) for s in d["signature"])
        return cls(**d)

    def best_velocity_feedback(self) -> float:
        """The largest push survived by a design that measures velocities (N s).

        Returns
        -------
        float
        """
        return max(
            r.max_push for r in self.rows if r.knows_from_sample is None and r.controller != _OF and r.duration is None
        )

    def to_markdown(self) -> str:
        """Two tables: the largest push per design (and per sample the informed output feedback knows from),
        and the position change per sample.

        Returns
        -------
        str
        """
        best = self.best_velocity_feedback()
        lines = [
            f"Forward push at the hip, {1e3 * self.duration:g} ms from t = {self.onset:g} s; "
            f"{1e3 * self.sample_time:g} ms samples; largest impulse survived over {self.steps} steps "
            f"(bisection to {self.resolution:g} N s).",
            "",
            "| design | told the push from | largest push (N s) | vs best velocity feedback | falls above by |",
            "|---|---|---:|---:|---|",
        ]
        for r in (x for x in self.rows if x.duration is None):
            told = (
                "-"
                if r.knows_from_sample is None
                else f"sample {r.knows_from_sample} ({1e3 * r.knows_after:.2f} ms after the onset)"
            )
            val = f"{r.max_push:.2f}" + (" (capped)" if r.capped else "") + ("" if r.survives_lo else " (or less)")
            lines.append(f"| {r.label} | {told} | {val} | {r.max_push / best:.0%} | {r.fall_above or '-'} |")
        lines += [
            "",
            f"What the push of {self.signature_impulse:.2f} N s has changed in the measured positions:",
            "",
            "| sample | time after the onset (ms) | largest position change (rad) | / sigma_y |",
            "|---:|---:|---:|---:|",
        ]
        for s in self.signature:
            lines.append(
                f"| {s.sample} | {1e3 * s.time_after_onset:.2f} | {s.max_position_change:.2e} | "
                f"{s.max_position_change / s.sigma_y:.3f} |"
            )
        longer = [r for r in self.rows if r.duration is not None]
        if longer:
            lines += [
                "",
                "Longer pushes (centred on the same instant), the designs as they are:",
                "",
                "| design | push length (ms) | largest push (N s) | falls above by |",
                "|---|---:|---:|---|",
            ]
            for r in longer:
                val = f"{r.max_push:.2f}" + (" (capped)" if r.capped else "") + ("" if r.survives_lo else " (or less)")
                lines.append(f"| {r.label} | {1e3 * r.duration:g} | {val} | {r.fall_above or '-'} |")
        return "\n".join(lines) + "\n"

    def write(self, folder) -> dict:
        """``push_limit.json``, ``push_limit.md`` and ``push_limit.png`` in ``folder`` (created), atomically.

        Parameters
        ----------
        folder : str or Path

        Returns
        -------
        dict of str to Path
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        out = {"json": self.save(folder / "push_limit.json")}
        out["markdown"] = atomic_write_text(folder / "push_limit.md", self.to_markdown())
        fig = self.plot()
        tmp = folder / ".push_limit.png.tmp"
        fig.savefig(tmp, format="png", dpi=120)
        tmp.replace(folder / "push_limit.png")
        out["figure"] = folder / "push_limit.png"
        return out

    def plot(self):
        """The largest push of the informed output feedback against the sample it is told the push from, with
        the designs' own as horizontal lines; beside it, the position change per sample against sigma_y.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from matplotlib.figure import Figure

        fig = Figure(figsize=(10, 4), layout="constrained")
        ax, ax2 = fig.subplots(1, 2)
        informed = [r for r in self.rows if r.knows_from_sample is not None]
        ax.plot(
            [1e3 * r.knows_after for r in informed],
            [r.max_push for r in informed],
            "o-",
            color="C3",
            label="H-inf output feedback told the push",
        )
        for i, r in enumerate(x for x in self.rows if x.knows_from_sample is None and x.duration is None):
            ax.axhline(r.max_push, color=f"C{i}", ls="--", lw=1, label=f"{r.label}: {r.max_push:.2f}")
        ax.set_xlabel("told the push from (ms after its onset)")
        ax.set_ylabel("largest push survived (N s)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        t = [1e3 * s.time_after_onset for s in self.signature]
        ax2.semilogy(t, [s.max_position_change for s in self.signature], "o-", label="largest position change")
        if self.signature:
            ax2.axhline(self.signature[0].sigma_y, color="k", ls="--", lw=1, label="sigma_y of the design")
        ax2.set_xlabel("time after the push's onset (ms)")
        ax2.set_ylabel("rad")
        ax2.set_title(f"push of {self.signature_impulse:.2f} N s", fontsize=9)
        ax2.legend(fontsize=7)
        ax2.grid(alpha=0.3, which="both")
        return fig


_OF = "hinf_output_feedback"
_ROW_KIND = "push_limit_row"


def result_cache(folder, *, force: bool = False):
    """The row cache of a study written to ``folder`` (``<folder>/rows``), keyed by this code's digest.

    Parameters
    ----------
    folder : str or Path
        The study's output folder.
    force : bool
        Read nothing back (every row is computed again).

    Returns
    -------
    hinfwalk.experiments.tasks.ResultCache
    """
    from .tasks import ResultCache, code_digest

    return ResultCache(Path(folder) / "rows", code_digest("experiments/push_limit.py"), force=force)


def _sample_after(onset: float, h: float, k: int) -> float:
    """The time of the k-th controller sample (multiples of h from 0) at or after ``onset``."""
    first = math.ceil(onset / h - 1e-9) * h
    return first + (k - 1) * h


def _largest(survives: Callable[[float], tuple], lo: float, hi: float, resolution: float):
    """The largest impulse in [lo, hi] survived, by the atlas's bisection
    (:func:`~hinfwalk.experiments.robustness.largest_survived` on [0, hi - lo]):
    (value, survives_lo, capped, fall_above)."""
    from .robustness import largest_survived

    r = largest_survived(lambda m: survives(lo + m), high=hi - lo, resolution=resolution)
    if r["max"] is None:
        return lo, False, False, None
    return lo + r["max"], True, r["capped"], r["fall_reason"]


def _row_task(
    gait_name: str, controller: str, label: str, k, onset, duration, h, steps, lo, hi, resolution, longer=None
):
    """One row (a bisection), on a worker: picklable arguments only."""
    from ..control.registry import controller as build
    from ..gait.gait import load as load_gait
    from ..sim.disturbances import HipPush
    from ..sim.engines import simulate

    gait = load_gait(gait_name)
    base = build(gait, controller)
    after = None if k is None else _sample_after(onset, h, k) - 0.5 * h

    def survives(p: float):
        push = HipPush((float(p), 0.0), start=onset, duration=duration)
        ctrl = base if k is None else base.with_known_force(push, after=after)
        r = simulate(ctrl, gait.initial_state(), steps=steps, disturbance=push, sample_time=h)
        done = r.status == "completed" and r.steps == steps
        return done, (None if done else _short(r.fall_reason))

    value, s_lo, capped, fall = _largest(survives, lo, hi, resolution)
    knows_after = None if k is None else _sample_after(onset, h, k) - onset
    return PushLimitRow(label, controller, k, knows_after, float(value), s_lo, capped, fall, longer)


def _describe(row: PushLimitRow) -> str:
    """A row's name for the progress lines."""
    return (
        row.label
        + ("" if row.knows_from_sample is None else f" (sample {row.knows_from_sample})")
        + ("" if row.duration is None else f" ({1e3 * row.duration:g} ms push)")
    )


def _short(reason: str | None) -> str | None:
    """The fall reason without its numbers ("stance foot slipped", ...)."""
    if reason is None:
        return None
    return reason.split(" (")[0].split(" at t =")[0]


def _signature(gait_name: str, impulse: float, onset, duration, h, samples) -> list[PositionSignature]:
    from ..control.registry import controller as build
    from ..gait.gait import load as load_gait
    from ..sim.disturbances import HipPush
    from ..sim.engines import simulate
    from ..sim.simulator import SimOptions

    gait = load_gait(gait_name)
    ctrl = build(gait, _OF)
    t_end = _sample_after(onset, h, max(samples)) + 2 * h
    push = HipPush((float(impulse), 0.0), start=onset, duration=duration)
    # the plant's motion whatever the ground: a design that slips at the first sample still has a trajectory
    opts = SimOptions(check_friction=False, contact="pinned")
    pushed = simulate(ctrl, gait.initial_state(), steps=3, disturbance=push, sample_time=h, t_max=t_end, options=opts)
    free = simulate(ctrl, gait.initial_state(), steps=3, sample_time=h, t_max=t_end, options=opts)
    sigma = float(np.min(ctrl.design.sigma_y))
    out = []
    for k in samples:
        tk = _sample_after(onset, h, k)
        i = int(np.argmin(np.abs(pushed.t - tk)))
        j = int(np.argmin(np.abs(free.t - tk)))
        if abs(pushed.t[i] - tk) > 1e-9 or abs(free.t[j] - tk) > 1e-9:
            raise RuntimeError(f"push limit: no logged sample at t = {tk:.6f} s")
        dq = float(np.max(np.abs(pushed.q[i] - free.q[j])))
        out.append(PositionSignature(int(k), tk - onset, dq, sigma))
    return out


def push_limit(
    gait: str = "rabbit",
    *,
    samples: Sequence[int] = (1, 2, 3, 5, 7),
    longer: Sequence[float] = (0.03, 0.1),
    onset: float = 0.84375,
    duration: float = 0.01,
    sample_time: float = 1e-3,
    steps: int = 10,
    bracket: tuple[float, float] = (10.0, 40.0),
    resolution: float = 0.25,
    executor=None,
    progress: Callable[[str], None] | None = None,
    cache=None,
) -> PushLimitResult:
    r"""Run the push-limit study (module docstring).

    Parameters
    ----------
    gait : str
        A shipped gait's name (each task loads it on its worker).
    samples : sequence of int
        The samples (1 = the first at or after the onset) from which the informed output feedback is told
        the push; each >= 1.
    longer : sequence of float
        Longer push lengths (s, > ``duration``) for part 4: the same designs as they are, the push centred on the
        same instant (what the designs do against a shove the positions can see in time).
    onset, duration : float
        The push's start and length (s); the atlas's: 0.84375 s (mid-step 2 of RABBIT's gait) and 0.01 s.
    sample_time : float
        Controller sample time h (s).
    steps : int
        Steps a run must walk to survive (>= 1).
    bracket : (float, float)
        Impulses (N s) the bisection searches between, 0 < lo < hi.
    resolution : float
        Bisection resolution (N s), > 0.
    executor : hinfwalk.experiments.tasks.Executor, optional
        Runs the rows (one bisection each) in parallel; default: one after the other in this process.
    progress : callable(str), optional
        Called with a line as each row finishes.
    cache : hinfwalk.experiments.tasks.ResultCache, optional
        Each finished row is written there and read back by a rerun of the same code with the same
        arguments (an interrupted study resumes; :func:`result_cache` gives the one of an output folder).

    Returns
    -------
    PushLimitResult

    Notes
    -----
    Every informed evaluation compiles its own controller (the push's impulse is a constant of the
    controller's compiled update), about 10 s each on one core; the rows run as tasks.
    A position changes by about

    .. math::

        \Delta q(t) \approx \tfrac{1}{2}\, D(q)^{-1} J_{hip}^T f \,(t - t_0)^2

    after a force f starts at t_0, so at the first samples after the onset the change is far below any
    encoder's resolution while the velocities (which HZD and the state feedback measure) have already
    jumped by :math:`D^{-1} J^T f (t - t_0)`.
    """
    samples = tuple(int(k) for k in samples)
    if not samples or min(samples) < 1:
        raise ValueError(
            f"push limit: samples must be integers >= 1 (1 = the first sample after the onset); got {samples}"
        )
    lo, hi = (float(b) for b in bracket)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ValueError(f"push limit: bracket must be (lo, hi) N s with 0 < lo < hi; got {bracket!r}")
    if not (resolution > 0 and math.isfinite(resolution)):
        raise ValueError(f"push limit: resolution must be > 0 N s; got {resolution!r}")
    if not (duration > 0 and onset >= 0 and sample_time > 0):
        raise ValueError(
            f"push limit: need duration > 0, onset >= 0 and sample_time > 0 (s); got {duration}, {onset}, {sample_time}"
        )
    if int(steps) != steps or steps < 1:
        raise ValueError(f"push limit: steps must be an integer >= 1; got {steps!r}")
    from .tasks import InlineExecutor

    longer = tuple(float(d) for d in longer)
    if any(not (duration < d <= 1.0) for d in longer):
        raise ValueError(f"push limit: longer push lengths must be in (duration, 1] s; got {longer}")
    args = (onset, duration, sample_time, int(steps), lo, hi, float(resolution))
    jobs = [(ct, label, None, args) for label, ct in REFERENCE_DESIGNS]
    jobs += [(_OF, "H-inf output feedback told the push", k, args) for k in samples]
    middle = onset + 0.5 * duration
    for d in longer:
        jobs += [
            (ct, label, None, (middle - 0.5 * d, d, sample_time, int(steps), lo, hi, float(resolution), d))
            for label, ct in REFERENCE_DESIGNS
        ]
    ex = executor if executor is not None else InlineExecutor()
    handles = {}
    rows: list = [None] * len(jobs)
    payloads = [[gait, ct, label, k, *a] for ct, label, k, a in jobs]
    for i, (ct, label, k, a) in enumerate(jobs):
        cached = cache.get(_ROW_KIND, payloads[i]) if cache is not None else None
        if cached is not None:
            rows[i] = PushLimitRow(**cached)
            if progress is not None:
                progress(f"{_describe(rows[i])}: reused")
            continue
        # the informed rows compile at every evaluation: start them first
        h = ex.submit(_row_task, gait, ct, label, k, *a, priority=0 if k is None else 1, key=f"push_limit_{i}")
        handles[h.key] = i
    for h in ex.as_completed():
        row = h.result()
        rows[handles[h.key]] = row
        if cache is not None:
            cache.put(_ROW_KIND, payloads[handles[h.key]], asdict(row))
        if progress is not None:
            progress(f"{_describe(row)}: {row.max_push:.2f} N s")
    if executor is None:
        ex.close()
    best = max(r.max_push for r in rows if r.knows_from_sample is None and r.controller != _OF and r.duration is None)
    signature = _signature(gait, best, onset, duration, sample_time, samples)
    return PushLimitResult(
        rows=tuple(rows),
        signature=tuple(signature),
        signature_impulse=float(best),
        onset=float(onset),
        duration=float(duration),
        sample_time=float(sample_time),
        steps=int(steps),
        resolution=float(resolution),
        meta={"gait": gait, "bracket": [lo, hi]},
    )
