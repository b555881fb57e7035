"""The simulation loop every engine shares, and the contract an engine fulfils.

An engine (:class:`~hinfwalk.sim.simulator.Simulator`: rigid impacts and
compiled chunks; :class:`~hinfwalk.sim.mujoco.MuJoCoSimulator`: soft contact
stepped by MuJoCo) is a subclass of :class:`Engine`. It implements three
methods and inherits the loop, :meth:`Engine.run` and :meth:`Engine.run_batch`,
the checks of their arguments, the impact and section logs and the part of
the result's ``meta`` that every engine writes:

``_start(q0, dq0, *, steps, t_max, seed, z0, **run_options) -> run``
    Check the initial state and build the state of one run (any object with
    the attributes of :class:`RunState`: ``t``, ``step``, ``status``,
    ``reason``, ``wall0``, ``impacts``, ``sections`` ...). ``status`` is None
    while the run goes on; a run with ``steps == 0`` starts ``"completed"``.

``_advance(runs, batch) -> None``
    Advance every run of ``runs`` (all with ``status is None``) by at least
    one controller sample. Its rules:

    * every accepted sample is logged once, at its start time, with the
      state, the torque held over it, the ground force, the controller state,
      the measurement and the controller's diagnostics;
    * an impact (a touchdown of the swing foot) is recorded in
      ``run.impacts`` (time, pre- and post-impact states in the old and new
      labels, the impulse, the slope), the step counter grows by one, and the
      next sample is the controller's first of the new step (its impact
      flag set, the held torque relabelled);
    * a crossing of the Poincaré section (decreasing theta) is recorded in
      ``run.sections`` with the interpolated time and state;
    * a fall ends the run: ``status = "fall"`` and ``reason`` a sentence with
      the time and what happened (a point of the robot below the ground, the
      hip too low, the stance foot pulled up or slipping, a non-finite torque,
      a step that never ends, an unstable integration); ``end_time`` is then
      the last logged sample's;
    * ``status = "completed"`` once ``steps`` impacts have happened (an
      engine may finish the impact in progress first), ``"t_max"`` when the
      next sample would pass ``t_max``.

    ``batch`` is True inside :meth:`Engine.run_batch`: an engine whose
    :attr:`Engine.lockstep` is True advances all the runs together (the rigid
    engine calls one compiled map for them); each run must still be bit for
    bit its single run.

``_finish(run, wall) -> SimResult``
    The result of a finished run (``wall``: its wall time in seconds), with
    :meth:`Engine.common_meta` in its ``meta``.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence

import numpy as np

from .._io import check_interrupt
from .result import SimResult

__all__ = ["Engine", "RunState", "ImpactLog", "SectionLog", "estimate_keyword"]


class RunState:
    """The attributes every engine's run state has (an engine adds its own).

    Attributes
    ----------
    t : float
        Time of the next sample (s).
    step : int
        Impacts so far.
    status : str or None
        None while running, then ``"completed"``, ``"fall"`` or ``"t_max"``.
    reason : str or None
        Why a fall happened.
    wall0 : float
        ``time.perf_counter()`` at the start.
    impacts : ImpactLog
    sections : SectionLog
    """

    t: float
    step: int
    status: str | None
    reason: str | None
    wall0: float
    impacts: ImpactLog
    sections: SectionLog


class Engine(ABC):
    """A simulation engine: the shared loop over the three methods of the module docstring's contract.

    Subclasses set :attr:`engine_name` and :attr:`lockstep` and have the
    attributes ``model``, ``controller``, ``h`` (the sample time, s),
    ``sensor``, ``disturbance``, ``terrain``, ``hip_min`` and ``mu``.
    """

    #: The name of the engine in results (``meta["engine"]``) and in :data:`hinfwalk.sim.engines.ENGINES`.
    engine_name: str = ""
    #: Whether :meth:`_advance` advances several runs together (else :meth:`run_batch` runs them one by one).
    lockstep: bool = False

    @abstractmethod
    def _start(self, q0, dq0, *, steps: int, t_max: float | None, seed: int, z0, **run_options):
        """The state of a new run (see the module docstring)."""

    @abstractmethod
    def _advance(self, runs: list, batch: bool) -> None:
        """Advance every run of ``runs`` by at least one sample (see the module docstring)."""

    @abstractmethod
    def _finish(self, run, wall: float) -> SimResult:
        """The result of a finished run."""

    def _check_batch(self) -> None:  # noqa: B027 - a hook: engines that can batch every controller keep it
        """Raise if this engine cannot run a batch with its controller (default: it can)."""

    # -- the loop ----------------------------------------------------------------------------
    def run(
        self,
        q0,
        dq0,
        *,
        steps: int = 10,
        t_max: float | None = None,
        seed: int = 0,
        z0=None,
        progress: Callable[[float, int], None] | None = None,
        **run_options,
    ) -> SimResult:
        """Simulate from ``(q0, dq0)`` until ``steps`` impacts, ``t_max`` or a fall.

        Parameters
        ----------
        q0, dq0 : array_like (n,)
            Initial state (rad, rad/s): single support, stance foot at the origin.
        steps : int
            Number of impacts after which the run is complete (>= 0).
        t_max : float, optional
            Time limit (s); default ``2 * steps + 2``.
        seed : int
            Seed of the sensor-noise generator (same seed, same result).
        z0 : array_like (n_z,), optional
            Initial controller state; default ``controller.initial_state`` of the first measurement.
        progress : callable, optional
            Called as ``progress(t, steps_done)`` after each advance of the engine.
        **run_options
            ``estimate`` (array (2n,): an observer-based controller's initial state estimate
            for this run, default the one it was built with) and ``terrain`` (a Terrain for this
            run, default the engine's), on both engines; and the engine's
            own per-run options (the rigid engine: ``stop_after_sections``, ``disturbance``,
            ``sensor``).

        Returns
        -------
        SimResult
        """
        run = self._start(q0, dq0, steps=steps, t_max=t_max, seed=seed, z0=z0, **run_options)
        while run.status is None:
            self._advance([run], False)
            check_interrupt()  # a Ctrl-C a C extension swallowed (hinfwalk._io.note_interrupt)
            if progress is not None:
                progress(run.t, run.step)
        return self._finish(run, time.perf_counter() - run.wall0)

    def run_batch(
        self,
        q0,
        dq0,
        *,
        steps: int = 10,
        t_max: float | None = None,
        seeds: Sequence[int] | None = None,
        z0=None,
        disturbances: Sequence | None = None,
        sensors: Sequence | None = None,
        terrains: Sequence | None = None,
        progress: Callable[[int, int], None] | None = None,
    ) -> list[SimResult]:
        """Simulate many runs; each is bit for bit what :meth:`run` gives with the same arguments.

        A lockstep engine (the rigid one) advances the runs together, one
        compiled call per chunk for all of them, and a run that ends leaves
        the batch; another (MuJoCo) runs them one after the other.

        Parameters
        ----------
        q0, dq0 : array_like (B, n) or (n,)
            Initial states (one row per run; a single row is repeated).
        steps, t_max :
            As for :meth:`run`, common to every run.
        seeds : sequence of int, optional
            Noise seed of each run (default 0 for all).
        z0 : array_like (B, n_z), optional
            Initial controller states.
        disturbances, sensors : sequence, optional
            One per run, each of the simulator's structure (other magnitudes;
            the rigid engine only).
        terrains : sequence of Terrain, optional
            One per run (the slopes are run-time inputs: runs on other slopes share the batch).
        progress : callable, optional
            Called as ``progress(finished, B)`` after each advance.

        Returns
        -------
        list of SimResult
            In the order of the inputs; ``meta["batch_size"]`` is B and
            ``meta["wall_time"]`` each run's share of the batch's wall time.

        Raises
        ------
        ValueError
            If the per-run inputs have different lengths, or none gives the number of runs.
        """
        self._check_batch()
        q0 = np.asarray(q0, dtype=float)
        dq0 = np.asarray(dq0, dtype=float)
        lengths = [len(x) for x in (seeds, disturbances, sensors, terrains) if x is not None]
        if q0.ndim == 2:
            lengths.append(q0.shape[0])
        if dq0.ndim == 2:
            lengths.append(dq0.shape[0])
        if z0 is not None and np.ndim(z0) == 2:
            lengths.append(np.shape(z0)[0])
        if not lengths:
            raise ValueError(
                "run_batch needs several runs: give q0/dq0 of shape (B, n), or seeds, disturbances or sensors "
                "of length B"
            )
        B = lengths[0]
        if any(k != B for k in lengths):
            raise ValueError(
                f"run_batch: the per-run inputs have different lengths {sorted(set(lengths))}; give one entry per run"
            )
        if B < 1:
            raise ValueError("run_batch needs at least one run")
        z0 = None if z0 is None else np.asarray(z0, dtype=float)

        def row(a, i):
            return a[i] if a is not None and np.ndim(a) == 2 else a

        def start(i):
            extra = {}
            if disturbances is not None:
                extra["disturbance"] = disturbances[i]
            if sensors is not None:
                extra["sensor"] = sensors[i]
            if terrains is not None:
                extra["terrain"] = terrains[i]
            seed = 0 if seeds is None else int(seeds[i])
            return self._start(row(q0, i), row(dq0, i), steps=steps, t_max=t_max, seed=seed, z0=row(z0, i), **extra)

        wall0 = time.perf_counter()
        if self.lockstep:
            runs = [start(i) for i in range(B)]
            while True:
                active = [r for r in runs if r.status is None]
                if not active:
                    break
                self._advance(active, True)
                check_interrupt()
                if progress is not None:
                    progress(sum(r.status is not None for r in runs), B)
        else:
            runs = []
            for i in range(B):
                run = start(i)
                while run.status is None:
                    self._advance([run], True)
                    check_interrupt()
                runs.append(run)
                if progress is not None:
                    progress(i + 1, B)
        share = (time.perf_counter() - wall0) / B
        results = [self._finish(r, share) for r in runs]
        for res in results:
            res.meta["batch_size"] = B
        return results

    # -- what every result says about itself ----------------------------------------------------
    def common_meta(self, run, wall: float) -> dict:
        """The ``meta`` entries every engine writes (robot, labels, settings, wall time).

        Parameters
        ----------
        run : RunState
            The finished run (its ``sensor``/``disturbance`` if it has its own, else the engine's).
        wall : float
            Wall time of the run (s).

        Returns
        -------
        dict
        """
        model = self.model
        return {
            "robot": getattr(model, "name", type(model).__name__),
            "n": int(model.n),
            "phase_row": np.asarray(model.phase_row, dtype=float).tolist(),
            "coordinate_labels": list(getattr(model, "coordinate_labels", ())),
            "torque_labels": list(getattr(model, "torque_labels", ())),
            "engine": self.engine_name,
            "weight": model_weight(model),
            "sample_time": self.h,
            "controller": self.controller.name,
            "sensor": type(_own(run, "sensor", self.sensor)).__name__,
            "disturbance": type(_own(run, "disturbance", self.disturbance)).__name__,
            "terrain": type(_own(run, "terrain", self.terrain)).__name__,
            "hip_min": self.hip_min,
            "friction_coefficient": self.mu,
            "diagnostic_names": list(getattr(self, "diagnostic_names", ())),
            "controller_state_labels": list(getattr(self.controller, "state_labels", ())),
            "wall_time": wall,
        }


def estimate_keyword(estimate) -> dict:
    """``{"estimate": estimate}`` for ``Controller.initial_state``, or nothing when there is none.

    Parameters
    ----------
    estimate : array (2n,) or None
        A run's initial state estimate (observer-based controllers).

    Returns
    -------
    dict
        Empty for None, so that a controller whose ``initial_state`` predates the keyword still works.
    """
    return {} if estimate is None else {"estimate": np.asarray(estimate, dtype=float)}


def _own(run, name: str, default):
    value = getattr(run, name, None)
    return default if value is None else value


def model_weight(model) -> float | None:
    """The robot's weight m g (N), or None if the model does not give its mass.

    Parameters
    ----------
    model : HybridBipedModel

    Returns
    -------
    float or None
    """
    try:
        return float(model.total_mass) * float(model.gravity)
    except (AttributeError, TypeError, ValueError):
        return None


class SectionLog:
    """Crossings of the Poincaré section: time, state (2n,), controller state (continuous mode) and step.

    Parameters
    ----------
    n_x : int
        Size of the plant state (2n).
    n_z : int
        Size of the controller state.
    """

    def __init__(self, n_x: int, n_z: int):
        self.n_x = n_x
        self.n_z = n_z
        self.rows = []

    def add(self, t, x, z, step):
        """Record a crossing.

        Parameters
        ----------
        t : float
            Time of the crossing (s).
        x : array_like (2n,)
            Plant state at the crossing.
        z : array_like (n_z,) or None
            Controller state (None if the engine does not interpolate it).
        step : int
            The step the crossing is in.
        """
        self.rows.append(
            (float(t), np.array(x, dtype=float), None if z is None else np.array(z, dtype=float), int(step))
        )

    def __len__(self) -> int:
        return len(self.rows)

    def arrays(self) -> dict:
        """The ``section_*`` fields of :class:`~hinfwalk.sim.result.SimResult`.

        Returns
        -------
        dict
        """
        k = len(self.rows)
        has_z = k > 0 and self.rows[0][2] is not None
        return {
            "section_t": np.array([r[0] for r in self.rows], dtype=float),
            "section_x": np.array([r[1] for r in self.rows], dtype=float).reshape(k, self.n_x),
            "section_z": np.array([r[2] for r in self.rows], dtype=float).reshape(k, self.n_z)
            if has_z
            else np.zeros((k, 0)),
            "section_step": np.array([r[3] for r in self.rows], dtype=int),
        }


class ImpactLog:
    """The impacts of a run: time, pre- and post-impact states, impulse and slope.

    Parameters
    ----------
    n : int
        Number of generalized coordinates.
    """

    def __init__(self, n: int):
        self.n = n
        self.rows = []

    def add(self, t, qm, dqm, qp, dqp, impulse, slope):
        """Record an impact.

        Parameters
        ----------
        t : float
            Time of the impact (s).
        qm, dqm : array_like (n,)
            State before it (old labels; rad, rad/s).
        qp, dqp : array_like (n,)
            State after it (new labels).
        impulse : array_like (2,)
            Ground impulse on the new stance foot (N s).
        slope : float
            Slope (rad) under the new stance foot.
        """
        self.rows.append(
            (float(t), np.array(qm), np.array(dqm), np.array(qp), np.array(dqp), np.array(impulse), float(slope))
        )

    def __len__(self) -> int:
        return len(self.rows)

    def arrays(self) -> dict:
        """The ``impact_*`` fields of :class:`~hinfwalk.sim.result.SimResult`.

        Returns
        -------
        dict
        """
        n = self.n
        return {
            "impact_t": self._column(0, ()),
            "impact_q_minus": self._column(1, (n,)),
            "impact_dq_minus": self._column(2, (n,)),
            "impact_q_plus": self._column(3, (n,)),
            "impact_dq_plus": self._column(4, (n,)),
            "impact_impulse": self._column(5, (2,)),
            "impact_slope": self._column(6, ()),
        }

    def _column(self, j: int, shape: tuple) -> np.ndarray:
        return np.array([r[j] for r in self.rows], dtype=float).reshape((len(self.rows), *shape))
