"""Replay a simulation's measurement log through an exported library and compare the torques.

The simulator logs, at each controller sample, the time, the measurement the
controller received, its internal state at the start of the sample (after the
reset of an impact) and the torque it commanded. :func:`replay` initializes the
library with the logged initial state, calls ``<name>_step`` with each logged
(t, y) and the impact flag (1 at the first sample of each new step, as the
simulator passes it) and compares the library's torque and state with the log.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from .library import STATUS, ExportedLibrary

__all__ = ["ReplayReport", "replay", "sample_rows"]


@dataclass(frozen=True)
class ReplayReport:
    """The comparison of a replay with its log.

    Attributes
    ----------
    n_samples, n_impacts : int
        Samples replayed, and how many carried the impact flag.
    torque_error : float
        max |tau_C - tau_sim| (N m) over every sample and joint, where tau_C is
        the library's torque before its motor limit.
    output_error : float
        max |tau_out - clip(tau_sim, -limit, limit)| (N m): the library's output.
    state_error : float
        max |z_C - z_sim| / (1 + |z_sim|) over the samples whose logged state
        follows from the previous sample alone (not the first of a step).
    statuses : dict
        Status name -> number of samples.
    expected_saturated, saturated : int
        Samples whose logged torque exceeds the limit, and samples the library
        reported ``SATURATED``.
    status, torque_raw, torque_out, state : ndarray
        Per sample: the status code, the torques (M, n_u) and the state after the sample (M, n_z).
    """

    n_samples: int
    n_impacts: int
    torque_error: float
    output_error: float
    state_error: float
    statuses: dict
    expected_saturated: int
    saturated: int
    status: np.ndarray = field(repr=False)
    torque_raw: np.ndarray = field(repr=False)
    torque_out: np.ndarray = field(repr=False)
    state: np.ndarray = field(repr=False)

    @property
    def accepted(self) -> bool:
        """Every sample accepted (status >= 0)."""
        return bool(np.all(self.status >= 0))


def sample_rows(result) -> tuple[np.ndarray, np.ndarray]:
    """(row indices of the controller samples, impact flag of each) of a simulation result.

    Rows without a recorded measurement are not samples (the instant of the
    last impact, the point of a fall). A sample is the first after an impact
    when its step index exceeds the previous sample's.

    Parameters
    ----------
    result : SimResult
        A sampled run (its ``measurement``, ``step`` and ``t``).

    Returns
    -------
    rows : (K,) int array
        Indices of the samples in the result's rows.
    flags : (K,) int array
        1 at the first sample after an impact, else 0.
    """
    y = np.asarray(result.measurement, dtype=float)
    rows = np.flatnonzero(np.all(np.isfinite(y), axis=1)) if y.shape[1] else np.arange(len(result.t))
    steps = np.asarray(result.step)[rows]
    flags = np.zeros(len(rows), dtype=int)
    flags[1:] = steps[1:] > steps[:-1]
    return rows, flags


def replay(library: ExportedLibrary, result, *, config=None) -> ReplayReport:
    """Feed the logged measurements of ``result`` through ``library`` (module docstring).

    Parameters
    ----------
    library : ExportedLibrary
        The compiled export of the controller that ran the simulation.
    result : SimResult
        A sampled-mode simulation (``controller_state`` and ``measurement`` logged).
    config : ctypes structure, optional
        The library's configuration; default its defaults with the run's sample time.

    Returns
    -------
    ReplayReport

    Raises
    ------
    ValueError
        If the result's sizes are not the library's.
    """
    m = library.manifest
    y_log = np.asarray(result.measurement, dtype=float)
    z_log = np.asarray(result.controller_state, dtype=float)
    tau_log = np.asarray(result.torque, dtype=float)
    if y_log.shape[1] != library.n_y or z_log.shape[1] != library.n_z or tau_log.shape[1] != library.n_u:
        raise ValueError(
            f"the run's measurement/state/torque have {y_log.shape[1]}/{z_log.shape[1]}/{tau_log.shape[1]} columns; "
            f"library {m['name']!r} takes {library.n_y}/{library.n_z}/{library.n_u}"
        )
    if config is None:
        config = library.config(sample_time=float(result.meta.get("sample_time", m["defaults"]["sample_time"])))
    rows, flags = sample_rows(result)
    if not len(rows):
        raise ValueError("the run has no controller samples to replay")
    inst = library.instance()
    status0 = inst.init(float(result.t[rows[0]]), None, z_log[rows[0]], config)
    if status0 != 0:
        raise ValueError(f"{library.name}_init with the logged initial state: {library.status_name(status0)}")
    M = len(rows)
    status = np.zeros(M, dtype=int)
    tau_raw = np.zeros((M, library.n_u))
    tau_out = np.zeros((M, library.n_u))
    state = np.zeros((M, library.n_z))
    for k, (row, flag) in enumerate(zip(rows, flags)):
        status[k], tau_out[k] = inst.step(float(result.t[row]), y_log[row], int(flag))
        tau_raw[k] = inst.raw_torque()
        state[k] = inst.state()
    limit = np.array([np.inf if v is None else float(v) for v in (config.torque_limit[j] for j in range(library.n_u))])
    expected = np.clip(tau_log[rows], -limit, limit)
    # the logged state at a sample is the state after the previous one, except after an impact (reset)
    follow = np.flatnonzero(flags[1:] == 0)
    if library.n_z and len(follow):
        z_next_log = z_log[rows[1:][follow]]
        state_error = float(np.max(np.abs(state[follow] - z_next_log) / (1.0 + np.abs(z_next_log))))
    else:
        state_error = 0.0
    names = {v: k for k, v in STATUS.items()}
    return ReplayReport(
        n_samples=M,
        n_impacts=int(flags.sum()),
        torque_error=float(np.max(np.abs(tau_raw - tau_log[rows]))),
        output_error=float(np.max(np.abs(tau_out - expected))),
        state_error=state_error,
        statuses={names.get(int(s), str(int(s))): int(c) for s, c in Counter(status.tolist()).items()},
        expected_saturated=int(np.count_nonzero(np.any(np.abs(tau_log[rows]) > limit, axis=1))),
        saturated=int(np.count_nonzero(status == STATUS["SATURATED"])),
        status=status,
        torque_raw=tau_raw,
        torque_out=tau_out,
        state=state,
    )
