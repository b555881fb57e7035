"""The result of a hybrid simulation: sampled trajectory, impacts, and how the run ended."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .._io import atomic_save_npz_quick, atomic_write_json, result_stem

__all__ = ["SimResult", "Diagnostics", "PHASE_WEIGHTS", "LOAD_FRACTION"]

#: Share of the robot's weight below which the stance foot counts as unloaded (no friction ratio there).
LOAD_FRACTION = 0.05

from ..model.parameters import PHASE_WEIGHTS  # noqa: E402  (results saved before runs recorded their phase row)

_ARRAYS = (
    "t",
    "q",
    "dq",
    "torque",
    "grf",
    "step",
    "stance_foot",
    "controller_state",
    "measurement",
    "diagnostics",
    "impact_t",
    "impact_q_minus",
    "impact_dq_minus",
    "impact_q_plus",
    "impact_dq_plus",
    "impact_impulse",
    "impact_slope",
    "section_t",
    "section_x",
    "section_z",
    "section_step",
)


class Diagnostics(np.ndarray):
    """A controller's per-sample diagnostics (M, n_d): an array whose columns are also reachable by name.

    ``run.diagnostics["qp_correction"]`` is the column of that name (M,);
    ``run.diagnostics[:, 0]`` and every NumPy operation work as on the plain
    array (whose values it is, bit for bit). The names are the controller's
    ``diagnostic_names`` (``SimResult.meta["diagnostic_names"]``).

    Parameters
    ----------
    values : (M, n_d) array_like
        The diagnostics.
    names : sequence of str
        One name per column (or none).

    Raises
    ------
    ValueError
        If the names are not one per column.

    Examples
    --------
    >>> d = Diagnostics(np.zeros((3, 2)), ("qp_correction", "predicted_fy"))
    >>> d["qp_correction"].shape
    (3,)
    """

    def __new__(cls, values, names=()):
        arr = np.asarray(values, dtype=float).view(cls)
        names = tuple(str(n) for n in names)
        if arr.ndim == 2 and names and len(names) != arr.shape[1]:
            raise ValueError(f"diagnostics: {len(names)} names for {arr.shape[1]} columns")
        arr.names = names
        return arr

    def __array_finalize__(self, obj):
        self.names = getattr(obj, "names", ())

    def __getitem__(self, key):
        if isinstance(key, str):
            try:
                j = self.names.index(key)
            except ValueError:
                raise KeyError(f"no diagnostic named {key!r}; the run's are {list(self.names)}") from None
            return np.asarray(self)[:, j]
        return np.asarray(self)[key]

    def __reduce__(self):  # pickled as the plain array and its names
        return (Diagnostics, (np.asarray(self), self.names))

    def keys(self) -> tuple:
        """The diagnostics' names (the columns in order).

        Returns
        -------
        tuple of str
        """
        return self.names

    def __contains__(self, key) -> bool:
        if isinstance(key, str):
            return key in self.names
        return np.asarray(self).__contains__(key)

    def as_dict(self) -> dict[str, np.ndarray]:
        """Each diagnostic by name (copies of the columns).

        Returns
        -------
        dict
        """
        return {n: np.asarray(self)[:, j].copy() for j, n in enumerate(self.names)}


@dataclass(frozen=True)
class SimResult:
    """A simulated run (arrays in SI units, one row per controller sample).

    Attributes
    ----------
    t : ndarray (M,)
        Sample instants (s).
    q, dq : ndarray (M, n)
        Plant state at each sample instant (the stance-leg labels of that step).
    torque : ndarray (M, n_u)
        Torque applied (held) from each sample instant (N m).
    grf : ndarray (M, 2)
        Stance-foot ground force (F_x, F_y) at each sample instant (N).
    step : ndarray (M,) int
        Index of the step each sample belongs to (0 before the first impact).
    stance_foot : ndarray (M, 2)
        World position (m) of the stance foot (for animation and distance).
    controller_state : ndarray (M, n_z)
        The controller's internal state (e.g. an observer's estimate).
    measurement : ndarray (M, n_y)
        What the sensor gave the controller at each sample (NaN where not recorded).
    diagnostics : Diagnostics (M, n_d)
        The controller's per-sample diagnostics, by name
        (``run.diagnostics["qp_correction"]``: how much the contact-aware
        torque changed the command, N m) or by column; the names are also in
        ``meta["diagnostic_names"]``; NaN where not recorded, (M, 0) if none.
    impact_t : ndarray (K,)
        Impact instants (s), located to the event tolerance.
    impact_q_minus, impact_dq_minus, impact_q_plus, impact_dq_plus : ndarray (K, n)
        State just before and just after each impact (post-impact relabeled).
    impact_impulse : ndarray (K, 2)
        Ground impulse on the new stance foot (N s).
    impact_slope : ndarray (K,)
        Virtual slope (rad) of the ground the foot landed on.
    section_t, section_x, section_z, section_step : ndarray (P,), (P, 2n), (P, n_z or 0), (P,)
        Exact crossings of the Poincaré section theta = ``meta["options"]["section"]``
        (decreasing theta): time, plant state, controller state (continuous mode), step.
    status : str
        ``"completed"`` (the requested steps), ``"t_max"`` (time limit) or ``"fall"``.
    fall_reason : str or None
        Why the run ended early.
    end_time : float
        Time (s) at which the run ended.
    meta : dict
        Settings and diagnostics (sample time, tolerances, wall time ...).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    torque: np.ndarray
    grf: np.ndarray
    step: np.ndarray
    stance_foot: np.ndarray
    controller_state: np.ndarray
    measurement: np.ndarray
    diagnostics: np.ndarray
    impact_t: np.ndarray
    impact_q_minus: np.ndarray
    impact_dq_minus: np.ndarray
    impact_q_plus: np.ndarray
    impact_dq_plus: np.ndarray
    impact_impulse: np.ndarray
    impact_slope: np.ndarray
    section_t: np.ndarray
    section_x: np.ndarray
    section_z: np.ndarray
    section_step: np.ndarray
    status: str
    fall_reason: str | None
    end_time: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        d = self.diagnostics
        names = tuple(self.meta.get("diagnostic_names") or ())
        if np.ndim(d) == 2 and len(names) != np.shape(d)[1]:
            names = ()  # (an old file without the names) only by column
        object.__setattr__(self, "diagnostics", Diagnostics(d, names))

    # -- summaries ---------------------------------------------------------------------
    @property
    def completed(self) -> bool:
        """True unless the robot fell."""
        return self.status != "fall"

    @property
    def steps(self) -> int:
        """Number of impacts (completed steps)."""
        return int(len(self.impact_t))

    @property
    def phase_row(self) -> np.ndarray:
        """theta = phase_row @ q (n,), as the simulated model defines it (``meta["phase_row"]``)."""
        row = self.meta.get("phase_row")
        return np.asarray(row, dtype=float) if row is not None else PHASE_WEIGHTS[: self.q.shape[1]]

    @property
    def n(self) -> int:
        """Number of generalized coordinates of the simulated robot."""
        return int(self.q.shape[1])

    @property
    def theta(self) -> np.ndarray:
        """Phase variable theta = phase_row @ q at each sample (rad; RABBIT: q1 + q2/2)."""
        return self.q @ self.phase_row

    @property
    def dtheta(self) -> np.ndarray:
        """Phase velocity (rad/s) at each sample."""
        return self.dq @ self.phase_row

    def step_durations(self) -> np.ndarray:
        """Durations (s) of the completed steps after the first impact."""
        return np.diff(self.impact_t)

    def step_lengths(self) -> np.ndarray:
        """Horizontal distance (m) covered by each step (swing foot at impact)."""
        sf = self.stance_foot
        if len(self.impact_t) == 0:
            return np.zeros(0)
        # the stance foot position changes at each impact: take one value per step
        starts = [sf[0, 0]]
        for k in range(1, len(self.impact_t) + 1):
            idx = np.flatnonzero(self.step == k)
            if len(idx):
                starts.append(sf[idx[0], 0])
        return np.diff(np.array(starts))

    def poincare(self, theta_section: float = np.pi / 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Crossings of the section theta = ``theta_section`` (decreasing theta).

        The exact crossings located during the run are returned when the run
        recorded this section; otherwise they are interpolated between samples.

        Parameters
        ----------
        theta_section : float
            The section (rad).

        Returns
        -------
        t_cross : ndarray (P,)
            Crossing times (s), by linear interpolation between samples.
        x_cross : ndarray (P, 2n)
            Interpolated state (q, dq) at the crossings.
        step : ndarray (P,) int
            Step index of each crossing.
        """
        recorded = self.meta.get("options", {}).get("section")
        if recorded is not None and abs(recorded - theta_section) < 1e-12:
            return self.section_t.copy(), self.section_x.copy(), self.section_step.copy()
        th = self.theta
        same_step = self.step[1:] == self.step[:-1]
        idx = np.flatnonzero((th[:-1] > theta_section) & (th[1:] <= theta_section) & same_step)
        if len(idx) == 0:
            return np.zeros(0), np.zeros((0, 2 * self.n)), np.zeros(0, dtype=int)
        lam = (th[idx] - theta_section) / (th[idx] - th[idx + 1])
        x = np.hstack([self.q, self.dq])
        xc = x[idx] + lam[:, None] * (x[idx + 1] - x[idx])
        tc = self.t[idx] + lam * (self.t[idx + 1] - self.t[idx])
        return tc, xc, self.step[idx]

    def stance_force_summary(self, weight: float | None = None) -> dict:
        """The stance foot's force over the run: its smallest F_y and its friction use where it carries load.

        The friction ratio |F_x/F_y| is taken only over the samples where
        F_y >= :data:`LOAD_FRACTION` of the robot's weight: below that the foot
        is all but unloaded (lifting off, or bouncing after a soft impact) and
        the ratio of two small numbers says nothing about slipping (it reached
        1e14 on a run whose foot lifted off).

        Parameters
        ----------
        weight : float, optional
            The robot's weight m g (N); default ``meta["weight"]`` if the run
            recorded it, else the median of the positive F_y (on a walk about
            the weight).

        Returns
        -------
        dict
            ``min_normal_force`` (N, None without samples), ``max_friction_ratio``
            (None if the foot never carried load), ``unloaded_samples`` (samples
            with F_y below the threshold, NaN samples excluded) and
            ``load_threshold`` (N).
        """
        fy = self.grf[:, 1] if len(self.grf) else np.zeros(0)
        fx = self.grf[:, 0] if len(self.grf) else np.zeros(0)
        ok = np.isfinite(fy) & np.isfinite(fx)
        if weight is None:
            weight = self.meta.get("weight")
        if weight is None:
            pos = fy[ok & (fy > 0)]
            weight = float(np.median(pos)) if len(pos) else 0.0
        threshold = LOAD_FRACTION * float(weight)
        loaded = ok & (fy >= max(threshold, 1e-9))
        return {
            "min_normal_force": float(np.min(fy[ok])) if ok.any() else None,
            "max_friction_ratio": float(np.max(np.abs(fx[loaded]) / fy[loaded])) if loaded.any() else None,
            "unloaded_samples": int(np.count_nonzero(ok & ~loaded)),
            "load_threshold": threshold,
        }

    def summary(self) -> dict:
        """A few headline numbers (plain Python types); the stance force as :meth:`stance_force_summary` gives it."""
        return {
            "status": self.status,
            "completed": self.completed,
            "steps": self.steps,
            "fall_reason": self.fall_reason,
            "end_time": float(self.end_time),
            **self.stance_force_summary(),
        }

    # -- persistence ---------------------------------------------------------------------
    def to_table(self) -> dict[str, np.ndarray]:
        """The samples as columns (one row per sample): ``t``, ``step``, ``theta``, ``dtheta``,
        ``q1..qn``, ``dq1..dqn`` (rad, rad/s), ``tau1..tau_nu`` (N m), ``Fx``, ``Fy`` (N), ``foot_x``, ``foot_y`` (m).

        The columns' units are :meth:`table_units`, the run's description
        :meth:`table_metadata` (the coordinates' meanings in
        ``coordinate_labels``). For :meth:`to_pandas`, :meth:`write_table` or
        ``hinfwalk export``.
        """
        cols: dict[str, np.ndarray] = {"t": self.t, "step": self.step, "theta": self.theta, "dtheta": self.dtheta}
        cols.update({f"q{i + 1}": self.q[:, i] for i in range(self.n)})
        cols.update({f"dq{i + 1}": self.dq[:, i] for i in range(self.n)})
        cols.update({f"tau{i + 1}": self.torque[:, i] for i in range(self.torque.shape[1])})
        cols.update(
            {
                "Fx": self.grf[:, 0],
                "Fy": self.grf[:, 1],
                "foot_x": self.stance_foot[:, 0],
                "foot_y": self.stance_foot[:, 1],
            }
        )
        return {k: np.asarray(v) for k, v in cols.items()}

    def table_units(self) -> dict[str, str]:
        """The unit of each column of :meth:`to_table` (SI; ``"1"`` for the step index)."""
        units = {"t": "s", "step": "1", "theta": "rad", "dtheta": "rad/s"}
        units.update({f"q{i + 1}": "rad" for i in range(self.n)})
        units.update({f"dq{i + 1}": "rad/s" for i in range(self.n)})
        units.update({f"tau{i + 1}": "N m" for i in range(self.torque.shape[1])})
        units.update({"Fx": "N", "Fy": "N", "foot_x": "m", "foot_y": "m"})
        return units

    def table_metadata(self) -> dict[str, str]:
        """What the exported table says about the run (strings): robot, scenario, controller, engine, hinfwalk version,
        labels, status.
        """
        import hinfwalk

        meta = self.meta
        labels = list(meta.get("coordinate_labels") or [f"q{i + 1}" for i in range(self.n)])
        torques = list(meta.get("torque_labels") or [])
        info = {
            "robot": str(meta.get("robot", "")),
            "scenario": str(meta.get("scenario", "")),
            "controller": str(meta.get("controller", "")),
            "engine": str(meta.get("engine", "rigid")),
            "hinfwalk_version": hinfwalk.__version__,
            "sample_time": f"{meta.get('sample_time', '')}",
            "status": self.status,
            "fall_reason": self.fall_reason or "",
            "coordinates": "; ".join(
                lab if lab.startswith(f"q{i + 1} ") else f"q{i + 1}: {lab}" for i, lab in enumerate(labels)
            ),
        }
        if torques:
            info["torques"] = "; ".join(f"tau{i + 1}: {lab}" for i, lab in enumerate(torques))
        return info

    def write_table(self, path: str | Path, format: str | None = None) -> Path:
        """Write :meth:`to_table` as CSV or Parquet, atomically, with the units and the run's metadata.

        Parameters
        ----------
        path : path
            The file (its folder is created).
        format : {"csv", "parquet"}, optional
            Default: from the suffix of ``path``.

        Notes
        -----
        CSV: comment lines (``# key: value``, then ``# units: t [s], ...``)
        before the header row (read with ``pandas.read_csv(path, comment="#")``).
        Parquet: each field's ``unit`` in its field metadata, and the run's
        metadata (:meth:`table_metadata`) in the schema's metadata under
        ``hinfwalk`` (JSON).

        Returns
        -------
        Path
        """
        from .._io import atomic_output

        path = Path(path)
        fmt = (format or path.suffix.lstrip(".")).lower()
        if fmt not in ("csv", "parquet"):
            raise ValueError(f"format must be 'csv' or 'parquet'; got {fmt!r}")
        table, units, info = self.to_table(), self.table_units(), self.table_metadata()
        with atomic_output(path, suffix=f".tmp.{fmt}") as tmp:
            if fmt == "csv":
                import csv

                with open(tmp, "w", newline="") as fh:
                    for k, v in info.items():
                        fh.write(f"# {k}: {' '.join(str(v).split())}\n")
                    fh.write("# units: " + ", ".join(f"{k} [{u}]" for k, u in units.items()) + "\n")
                    w = csv.writer(fh)
                    w.writerow(list(table))
                    w.writerows(zip(*[np.asarray(v).tolist() for v in table.values()]))
            else:
                import pyarrow as pa
                import pyarrow.parquet as pq

                fields = [
                    pa.field(k, pa.from_numpy_dtype(np.asarray(v).dtype), metadata={"unit": units[k]})
                    for k, v in table.items()
                ]
                schema = pa.schema(fields, metadata={"hinfwalk": json.dumps(info)})
                pq.write_table(pa.table({k: np.asarray(v) for k, v in table.items()}, schema=schema), tmp)
        return path

    def to_pandas(self):
        """:meth:`to_table` as a :class:`pandas.DataFrame`; ``df.attrs`` holds the units and the run's metadata.

        Needs pandas (``pip install 'hinfwalk[pandas]'``).

        Raises
        ------
        ImportError
            Without pandas, naming the extra to install.
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError(
                "SimResult.to_pandas needs pandas: pip install 'hinfwalk[pandas]' (or pip install pandas)"
            ) from None
        df = pd.DataFrame(self.to_table())
        df.attrs.update({"units": self.table_units(), **self.table_metadata()})
        return df

    def plot(self, path: str | Path | None = None):
        """Six panels of the run: theta' against theta (the limit cycle), the Poincaré map of theta', the joint angles,
        the torques, the ground force and its friction ratio.

        The joints and torques are named from the run's labels, every axis
        has its unit, a fall is a labelled marker at its instant, the title
        names the robot, the scenario, the controller and the engine; impact
        peaks far above the walking force (MuJoCo's soft impacts: kN for a
        millisecond) are left off the force panel's scale, with their size
        written in it. No global state is touched (a
        :class:`matplotlib.figure.Figure` on an Agg canvas, no pyplot).
        Saved as PNG (atomically) if ``path`` is given.

        Parameters
        ----------
        path : str or Path, optional
            Where to save the PNG; None: not saved.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        meta = self.meta
        labels = list(meta.get("coordinate_labels") or [f"q{i + 1}" for i in range(self.n)])
        n_u = self.torque.shape[1]
        torque_labels = list(meta.get("torque_labels") or labels[self.n - n_u :])
        fig = Figure(figsize=(15, 8), layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(2, 3)
        fell = self.status == "fall"
        t_fall = float(self.end_time)
        fall_label = f"fall at t = {t_fall:.3f} s"

        ax = axes[0, 0]
        steps = np.unique(self.step) if len(self.step) else np.zeros(0, dtype=int)
        cmap = matplotlib_colormap("viridis")
        for k in steps:
            sel = self.step == k
            ax.plot(self.theta[sel], self.dtheta[sel], lw=1.0, color=cmap(k / max(1, int(self.step.max()))))
        if fell and len(self.t):
            ax.plot(self.theta[-1], self.dtheta[-1], "rX", ms=9, label=fall_label)
            ax.legend(fontsize=7, loc="best")
        ax.set_xlabel("theta (rad)")
        ax.set_ylabel("theta' (rad/s)")
        ax.set_title("phase portrait (one colour per step)")

        ax = axes[0, 1]
        section = meta.get("options", {}).get("section") if isinstance(meta.get("options"), dict) else None
        section = section or np.pi / 2
        _, xs, _ = self.poincare(section)
        if len(xs) > 1:
            dth = xs[:, self.n :] @ self.phase_row
            ax.plot(dth[:-1], dth[1:], "o-", ms=3, lw=0.8, label="crossings k -> k + 1")
            lo, hi = float(dth.min()), float(dth.max())
            ax.plot([lo, hi], [lo, hi], "k--", lw=0.6, label="fixed points (diagonal)")
            ax.legend(fontsize=7, loc="best")
        else:
            ax.text(0.5, 0.5, "fewer than two crossings", transform=ax.transAxes, ha="center", va="center", color="0.4")
        ax.set_xlabel("theta' at crossing k (rad/s)")
        ax.set_ylabel("theta' at crossing k + 1 (rad/s)")
        ax.set_title(f"Poincaré map at theta = {section:.3f} rad")

        ax = axes[0, 2]
        for i in range(self.n):
            ax.plot(self.t, self.q[:, i], lw=0.9, label=labels[i])
        ax.set_ylabel("joint angle (rad)")
        ax.set_title("coordinates (stance-leg labels of each step)")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))

        ax = axes[1, 0]
        for i in range(n_u):
            ax.plot(
                self.t, self.torque[:, i], lw=0.9, label=torque_labels[i] if i < len(torque_labels) else f"tau{i + 1}"
            )
        limit = meta.get("torque_limit")
        if limit:
            ax.axhline(limit, color="r", ls=":", lw=0.8, label=f"motor limit {limit:g} N m")
            ax.axhline(-limit, color="r", ls=":", lw=0.8)
        ax.set_ylabel("joint torque (N m)")
        ax.set_title("torques")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))

        ax = axes[1, 1]
        fx, fy = self.grf[:, 0], self.grf[:, 1]
        ax.plot(self.t, fy, lw=0.9, color="k", label="F_y (normal)")
        ax.plot(self.t, fx, lw=0.9, color="m", label="F_x (tangential)")
        clipped = _clip_force_axis(ax, fx, fy)
        ax.set_ylabel("stance ground force (N)")
        ax.set_title(
            "stance foot force"
            + (f" (impact peaks up to {clipped / 1000:.3g} kN off the scale)" if clipped is not None else ""),
            fontsize=10 if clipped is None else 9,
        )
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))

        ax = axes[1, 2]
        force = self.stance_force_summary()
        with np.errstate(divide="ignore", invalid="ignore"):
            loaded = np.isfinite(fy) & (fy >= max(force["load_threshold"], 1e-9))
            ratio = np.where(loaded, np.abs(fx) / np.where(loaded, fy, 1.0), np.nan)
        ax.plot(self.t, ratio, lw=0.9, color="0.3", label=f"|F_x / F_y| where F_y >= {force['load_threshold']:.0f} N")
        mu = meta.get("friction_coefficient")
        if mu:
            ax.axhline(mu, color="r", ls="--", lw=0.8, label=f"ground mu = {mu:g}")
        ax.set_ylabel("friction ratio |F_x / F_y| (1)")
        ax.set_title("friction use")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))

        for a in (axes[0, 2], axes[1, 0], axes[1, 1], axes[1, 2]):
            a.set_xlabel("t (s)")
            for ti in self.impact_t:
                a.axvline(ti, color="0.85", lw=0.6, zorder=0)
            if fell:
                a.axvline(t_fall, color="r", lw=1.2, ls="--", label=fall_label)
                handles, names = a.get_legend_handles_labels()
                a.legend(handles, names, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        robot = meta.get("robot", "")
        what = ", ".join(x for x in (str(robot), str(meta.get("scenario", "")), str(meta.get("controller", ""))) if x)
        engine = meta.get("engine", "rigid")
        verdict = f"FELL at t = {t_fall:.2f} s: {self.fall_reason}" if fell else f"{self.status}, {self.steps} steps"
        fig.suptitle(f"{what} on the {engine} engine: {verdict}", fontsize=10)
        if path is not None:
            from .._io import atomic_output

            with atomic_output(Path(path), suffix=".tmp.png") as tmp:
                fig.savefig(tmp, dpi=110, format="png")
        return fig

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<path>.npz`` (arrays) and ``<path>.json`` (status, meta), each atomically.

        Parameters
        ----------
        path : str or Path
            The stem.

        Returns
        -------
        (Path, Path)
            The two files.
        """
        stem = result_stem(path)
        arrays = {name: np.asarray(getattr(self, name)) for name in _ARRAYS}
        npz = atomic_save_npz_quick(stem.with_suffix(".npz"), arrays)  # what deflates well is deflated
        js = atomic_write_json(
            stem.with_suffix(".json"),
            {
                "status": self.status,
                "fall_reason": self.fall_reason,
                "end_time": self.end_time,
                "meta": self.meta,
                "summary": self.summary(),
            },
        )
        return npz, js

    @classmethod
    def load(cls, path: str | Path) -> "SimResult":
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The stem.

        Returns
        -------
        SimResult
        """
        stem = result_stem(path)
        with np.load(stem.with_suffix(".npz")) as data:
            arrays = {name: data[name] for name in _ARRAYS if name in data}
        if "diagnostics" not in arrays:  # written before diagnostics existed
            arrays["diagnostics"] = np.zeros((len(arrays["t"]), 0))
        info = json.loads(stem.with_suffix(".json").read_text())
        return cls(
            **arrays,
            status=info["status"],
            fall_reason=info["fall_reason"],
            end_time=info["end_time"],
            meta=info["meta"],
        )

    def __eq__(self, other) -> bool:  # arrays compare elementwise; define equality as "same data"
        if not isinstance(other, SimResult):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray):
                if a.shape != b.shape or not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                    return False
            elif f.name != "meta" and a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]


def matplotlib_colormap(name: str):
    """A registered matplotlib colormap (no pyplot)."""
    import matplotlib

    return matplotlib.colormaps[name]


def _clip_force_axis(ax, fx: np.ndarray, fy: np.ndarray, factor: float = 3.0) -> float | None:
    """Scale the force axis to the walking force when short peaks exceed it ``factor`` times; the peak (N) if clipped.

    The scale is set from the 99th percentiles of |F_x| and F_y (soft impacts
    last a millisecond or two of a step: far fewer than 1 % of the samples).
    """
    f = np.concatenate([fx[np.isfinite(fx)], fy[np.isfinite(fy)]])
    if len(f) < 20:
        return None
    top = float(np.percentile(fy[np.isfinite(fy)], 99)) if np.isfinite(fy).any() else 0.0
    side = float(np.percentile(np.abs(fx[np.isfinite(fx)]), 99)) if np.isfinite(fx).any() else 0.0
    scale = max(top, side, 1.0)
    peak = float(np.max(np.abs(f)))
    if peak <= factor * scale:
        return None
    ax.set_ylim(-1.3 * side - 0.05 * scale, 1.3 * scale)
    return peak
