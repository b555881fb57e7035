"""The ``Gait`` result: virtual constraints q_a = phi_a(theta) and their nominal orbit."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .._io import atomic_write_json
from .._store import digest, library_versions, load_or_compute, source_digest, store_dir, store_enabled
from .._validation import as_array
from ..model.biped import PlanarBiped
from ..model.interface import HybridBipedModel
from ..model.parameters import BipedParameters
from .bezier import constraint_profile
from .orbit import NominalOrbit, compute_orbit

__all__ = ["Gait", "load", "shipped_gaits", "gait_robot", "model_for", "model_spec"]

_MODELS: dict[str, HybridBipedModel] = {}


def model_for(params: dict) -> HybridBipedModel:
    """A (cached) model built from what a gait file stores (:func:`model_spec`).

    ``{"description": {...}}`` is a robot description
    (:mod:`hinfwalk.model.description`); any other dictionary is the
    ``BipedParameters`` of RABBIT's topology (the format of the shipped
    RABBIT gait).

    Parameters
    ----------
    params : dict
        The gait file's ``model_params``.

    Returns
    -------
    HybridBipedModel

    Raises
    ------
    ValueError
        If a stored description does not match its stored digest.
    """
    key = json.dumps(params, sort_keys=True)
    m = _MODELS.get(key)
    if m is None:
        if "description" in params:
            from ..model import RobotDescription, load

            desc = RobotDescription.from_dict(params["description"])
            if "digest" in params and params["digest"] != desc.digest():
                raise ValueError(
                    f"gait file: the stored robot description does not match its digest {params['digest'][:12]}... "
                    "(edited by hand?)"
                )
            m = load(desc)
        else:
            m = PlanarBiped(BipedParameters(**params))
        _MODELS[key] = m
    return m


def gait_robot(source: str | Path) -> tuple[str, str]:
    """(robot name, description digest) of a shipped gait name or a gait JSON file, without building its model.

    Parameters
    ----------
    source : str or Path
        A shipped gait's name, or a gait JSON file.

    Returns
    -------
    (str, str)

    Raises
    ------
    ValueError
        If there is no such gait, or the file is not a gait file.
    """
    p = Path(source)
    if p.suffix == ".json" or p.exists():
        if not p.is_file():
            raise ValueError(f"no gait file at {str(p)!r} (a shipped gait name {shipped_gaits()} or a gait JSON file)")
        try:
            data = json.loads(p.read_text())
            params = data["model_params"]
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as exc:
            raise ValueError(f"{p} is not a gait file ({type(exc).__name__}: {exc})") from None
    else:
        if str(source) not in shipped_gaits():
            raise ValueError(
                f"no shipped gait named {str(source)!r}; available: {shipped_gaits()} (or give a gait JSON file)"
            )
        params = json.loads((resources.files("hinfwalk.gait") / "data" / f"{source}.json").read_text())["model_params"]
    from ..model.description import RobotDescription, description_from_parameters

    try:
        if isinstance(params, dict) and "description" in params:
            d = RobotDescription.from_dict(params["description"])
        else:
            d = description_from_parameters(BipedParameters(**params))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: the gait's robot is not valid: {exc}") from None
    return d.name, d.digest()


def model_spec(model: HybridBipedModel) -> dict:
    """What a gait file stores of its model: the whole robot description and its digest.

    (Files written before robot descriptions store RABBIT-topology
    ``BipedParameters`` instead; :func:`model_for` reads both.)

    Parameters
    ----------
    model : HybridBipedModel
        The gait's model.

    Returns
    -------
    dict
        ``description`` (its plain data) and ``digest``.
    """
    return {"description": model.description.to_dict(), "digest": model.description.digest()}


@dataclass(frozen=True, eq=False)
class Gait:
    """A periodic walking gait defined by virtual constraints (SPEC section 3.2).

    Attributes
    ----------
    alpha : ndarray (n_u, M + 1)
        Bézier coefficients: row i is the i-th actuated coordinate
        (``model.actuated``; RABBIT: q2..q5), column k coefficient k;
        s = (theta - theta+) / (theta- - theta+).
    theta_plus, theta_minus : float
        Phase theta = ``model.phase_row`` @ q (RABBIT: q1 + q2/2) just after and just before the impact (rad).
    dtheta_plus, dtheta_minus : float
        theta' just after and just before the impact on the orbit (rad/s, negative).
    period : float
        Step duration (s).
    step_length : float
        Distance between the feet at the impact (m).
    speed : float
        step_length / period (m/s).
    cost : float
        Sthenic criterion int Gamma^T Gamma dt / step_length (N^2 m s).
    model_params : dict
        The model the gait was designed for (:func:`model_spec`): RABBIT's
        ``BipedParameters``, or ``{"description": ...}``.
    meta : dict
        How it was obtained (optimizer status, settings, constraint margins).
    """

    alpha: np.ndarray
    theta_plus: float
    theta_minus: float
    dtheta_plus: float
    dtheta_minus: float
    period: float
    step_length: float
    speed: float
    cost: float
    model_params: dict
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        alpha = as_array(self.alpha, "alpha", (None, None))
        if alpha.shape[1] < 4:
            raise ValueError(f"alpha must have shape (n_u, M + 1) with a degree M >= 3; got shape {alpha.shape}")
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "_orbits", {})
        n_u = self.model.n_u
        if alpha.shape[0] != n_u:
            raise ValueError(
                f"alpha must have one row per actuated joint of the model ({n_u}); got shape {alpha.shape}"
            )

    @property
    def degree(self) -> int:
        """Degree M of the Bézier polynomials."""
        return int(self.alpha.shape[1]) - 1

    # -- the virtual constraints ----------------------------------------------------------
    def s_of(self, theta):
        """Normalized phase s(theta) = (theta - theta+) / (theta- - theta+).

        Parameters
        ----------
        theta : float or (N,) array
            Phase (rad).

        Returns
        -------
        float or (N,) array
            0 just after the impact, 1 just before the next.
        """
        return (np.asarray(theta, dtype=float) - self.theta_plus) / (self.theta_minus - self.theta_plus)

    def phi(self, theta) -> np.ndarray:
        """phi_a(theta): desired actuated coordinates, (n_u,) or (N, n_u) (rad); Bézier on the step,
        quadratic beyond.

        Parameters
        ----------
        theta : float or (N,) array
            Phase (rad).

        Returns
        -------
        (n_u,) or (N, n_u) array
        """
        return constraint_profile(self.alpha, self.s_of(theta))[0]

    def dphi(self, theta) -> np.ndarray:
        """d phi_a / d theta, (n_u,) or (N, n_u).

        Parameters
        ----------
        theta : float or (N,) array
            Phase (rad).

        Returns
        -------
        (n_u,) or (N, n_u) array
        """
        return constraint_profile(self.alpha, self.s_of(theta))[1] / (self.theta_minus - self.theta_plus)

    def ddphi(self, theta) -> np.ndarray:
        """d^2 phi_a / d theta^2, (n_u,) or (N, n_u).

        Parameters
        ----------
        theta : float or (N,) array
            Phase (rad).

        Returns
        -------
        (n_u,) or (N, n_u) array
        """
        return constraint_profile(self.alpha, self.s_of(theta))[2] / (self.theta_minus - self.theta_plus) ** 2

    def _surface(self, theta, which: int) -> np.ndarray:
        """q*, dq*/dtheta or d2q*/dtheta2 (``which`` 0, 1, 2) at one theta or an array of them (vectorized)."""
        th = np.asarray(theta, dtype=float)
        prof = (self.phi, self.dphi, self.ddphi)[which](th)
        m = self.model
        c = np.asarray(m.phase_row, dtype=float)
        u, act = m.unactuated, m.actuated
        lead = (th, np.ones_like(th), np.zeros_like(th))[which]
        qu = lead - prof @ c[act]
        if c[u] != 1.0:
            qu = qu / c[u]
        out = np.empty(th.shape + (m.n,))
        out[..., u] = qu
        out[..., act] = prof
        return out

    def q_star(self, theta) -> np.ndarray:
        r"""Full configuration on the zero-dynamics surface (theta = c q; RABBIT: q1 = theta - phi_2/2),
        (n,) or (N, n).

        The virtual constraints (60), with the unactuated coordinate from the phase (59):

        .. math::

            q_\star(\theta) = \Phi(\theta) = [\phi_1(\theta), \ldots, \phi_n(\theta)]^T, \qquad
            q_a = \phi_a(\theta), \quad c\, q_\star(\theta) = \theta
            \ \ (\text{RABBIT: } \theta = q_1 + q_2/2).

        Parameters
        ----------
        theta : float or (N,) array
            Phase (rad).

        Returns
        -------
        (n,) or (N, n) array
        """
        return self._surface(theta, 0)

    def dq_dtheta(self, theta) -> np.ndarray:
        r"""dq/dtheta on the zero-dynamics surface (n,) (RABBIT: (1 - phi_2'/2, phi_a')); dq = dq_dtheta theta'.

        The velocity on the orbit (61) is :math:`\dot q_\star = \Phi'(\theta)\, \dot\theta`.

        Parameters
        ----------
        theta : float or (N,) array
            Phase (rad).

        Returns
        -------
        (n,) or (N, n) array
        """
        return self._surface(theta, 1)

    def d2q_dtheta2(self, theta) -> np.ndarray:
        r"""d^2q/dtheta^2 on the zero-dynamics surface (n,) (RABBIT: (-phi_2''/2, phi_a'')).

        The acceleration on the orbit (62) is
        :math:`\ddot q_\star = \Phi'(\theta)\, \ddot\theta + \Phi''(\theta)\, \dot\theta^2`.

        Parameters
        ----------
        theta : float or (N,) array
            Phase (rad).

        Returns
        -------
        (n,) or (N, n) array
        """
        return self._surface(theta, 2)

    # -- the model and the orbit --------------------------------------------------------------
    @property
    def model(self) -> HybridBipedModel:
        """The biped this gait was designed for (built once and cached)."""
        return model_for(self.model_params)

    def orbit(self, n: int = 2000) -> NominalOrbit:
        """The nominal orbit by exact quadrature of the zero dynamics (cached per n).

        Parameters
        ----------
        n : int
            Grid points of the quadrature over the step.

        Returns
        -------
        NominalOrbit
        """
        orb = self._orbits.get(n)
        if orb is None:
            orb = self._orbits[n] = _stored_orbit(self, n)
        return orb

    def fixed_point(self) -> tuple[np.ndarray, np.ndarray]:
        """The state (q-, dq-) just before the impact on the periodic orbit."""
        q = self.q_star(self.theta_minus)
        return q, self.dq_dtheta(self.theta_minus) * self.dtheta_minus

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The state (q+, dq+) just after the impact on the periodic orbit (start of a step)."""
        q = self.q_star(self.theta_plus)
        return q, self.dq_dtheta(self.theta_plus) * self.dtheta_plus

    def deviated_initial_state(self, fraction: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
        """The start-of-step state scaled by (1 + fraction), or by (1 - fraction) if that is inadmissible.

        "Initial state off the orbit by 5 %" (section 5.4.1) scales every
        position and velocity of the post-impact state. At the start of a
        step the swing foot is on the ground, so one of the two signs puts it
        below the ground; the admissible one (swing foot above the ground) is
        returned. For RABBIT's gait and 5 % that is the -5 % deviation.

        Parameters
        ----------
        fraction : float
            Relative deviation.

        Returns
        -------
        q, dq : (n,) array

        Raises
        ------
        ValueError
            If neither sign keeps the swing foot above the ground.
        """
        q, dq = self.initial_state()
        for sign in (1.0, -1.0):
            qs, dqs = (1 + sign * fraction) * q, (1 + sign * fraction) * dq
            if self.model.swing_foot_height(qs) >= 0.0:
                return qs, dqs
        raise ValueError(
            f"no admissible {100 * fraction:g} % deviation of the initial state (swing foot below ground both ways)"
        )

    def state_on_section(self, theta: float = np.pi / 2) -> tuple[np.ndarray, np.ndarray]:
        """The orbit's state where it crosses theta = const (the Poincaré fixed point).

        Parameters
        ----------
        theta : float
            The section (rad).

        Returns
        -------
        q, dq : (n,) array
        """
        q = self.q_star(theta)
        return q, self.dq_dtheta(theta) * float(self.orbit().dtheta_at(theta))

    def margins(self) -> dict:
        """Constraint margins along the step (from the dense orbit)."""
        orb = self.orbit()
        st = orb.step
        grf = orb.grf[st]
        imp = orb.extra["impulse_per_dtheta"] * self.dtheta_minus
        lift = orb.extra["lift_per_dtheta"] * self.dtheta_minus
        inner = slice(orb.i_plus + 1, orb.i_minus)
        return {
            "min_normal_force": float(grf[:, 1].min()),
            "max_friction_ratio": float(np.max(np.abs(grf[:, 0]) / grf[:, 1])),
            "min_swing_clearance": float(orb.swing_foot[inner, 1].min()),
            "min_swing_clearance_mid_step": float(orb.swing_foot[orb.i_plus + (orb.i_minus - orb.i_plus) // 2, 1]),
            "peak_torque": float(np.abs(orb.torque[st]).max()),
            "impact_impulse": imp.tolist(),
            "impact_friction_ratio": float(abs(imp[0]) / imp[1]),
            "lift_off_velocity": float(lift[1]),
            "min_alpha_bar": float(orb.alpha_bar[st].min()),
            **self._knee_margin(orb.q[st]),
            "delta": float(orb.delta),
            "delta2_psi": float(orb.stability),
        }

    def _knee_margin(self, q: np.ndarray) -> dict:
        knees = [i for i, lab in enumerate(self.model.coordinate_labels) if "knee" in lab]
        return {"min_knee_angle": float(q[:, knees].min())} if knees else {}

    # -- persistence ----------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The gait as plain data (the JSON of :meth:`save`): the fields, ``alpha`` as nested lists."""
        return {
            "alpha": self.alpha.tolist(),
            "theta_plus": self.theta_plus,
            "theta_minus": self.theta_minus,
            "dtheta_plus": self.dtheta_plus,
            "dtheta_minus": self.dtheta_minus,
            "period": self.period,
            "step_length": self.step_length,
            "speed": self.speed,
            "cost": self.cost,
            "model_params": self.model_params,
            "meta": self.meta,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Gait":
        """The gait of :meth:`to_dict`'s data.

        Parameters
        ----------
        d : dict
            The fields (``meta`` optional).

        Returns
        -------
        Gait

        Raises
        ------
        ValueError
            If a field is missing or a number is not admissible.
        """
        required = (
            "alpha",
            "theta_plus",
            "theta_minus",
            "dtheta_plus",
            "dtheta_minus",
            "period",
            "step_length",
            "speed",
            "cost",
            "model_params",
        )
        missing = [k for k in required if k not in d]
        if missing:
            raise ValueError(f"gait file is missing the fields {missing}")
        _check_gait_numbers(d)
        return cls(
            alpha=np.array(d["alpha"], dtype=float),
            **{k: float(d[k]) for k in required[1:-1]},
            model_params=dict(d["model_params"]),
            meta=dict(d.get("meta", {})),
        )

    def save(self, path: str | Path) -> Path:
        """Write the gait as JSON (atomically).

        Parameters
        ----------
        path : str or Path
            The file.

        Returns
        -------
        Path
        """
        return atomic_write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> "Gait":
        """Read a gait written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The JSON file.

        Returns
        -------
        Gait
        """
        return cls.from_dict(json.loads(Path(path).read_text()))

    def plot(self, path: str | Path | None = None):
        """Figure of the gait (virtual constraints, theta'*, torques, ground forces, snapshots).

        Parameters
        ----------
        path : str or Path, optional
            Where to save it as a PNG; None: not saved.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from .plots import plot_gait

        return plot_gait(self, path)


def _check_gait_numbers(d: dict) -> None:
    """The scalars of a gait file: finite, of the right sign, consistent (ValueError naming the field)."""
    import math

    vals = {}
    for k in ("theta_plus", "theta_minus", "dtheta_plus", "dtheta_minus", "period", "step_length", "speed", "cost"):
        try:
            v = float(d[k])
        except (TypeError, ValueError):
            raise ValueError(f"gait file: {k} must be a number; got {d[k]!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"gait file: {k} must be finite; got {d[k]!r}")
        vals[k] = v
    for k, unit in (("period", "s"), ("step_length", "m"), ("speed", "m/s")):
        if vals[k] <= 0:
            raise ValueError(f"gait file: {k} must be > 0 {unit}; got {vals[k]:g}")
    if vals["cost"] < 0:
        raise ValueError(f"gait file: cost must be >= 0; got {vals['cost']:g}")
    if not vals["theta_plus"] > vals["theta_minus"]:
        raise ValueError(
            f"gait file: theta_plus ({vals['theta_plus']:g} rad) must exceed "
            f"theta_minus ({vals['theta_minus']:g}): theta decreases over a step"
        )
    for k in ("dtheta_plus", "dtheta_minus"):
        if not vals[k] < 0:
            raise ValueError(
                f"gait file: {k} must be < 0 rad/s (theta decreases while walking forward); got {vals[k]:g}"
            )
    if abs(vals["speed"] * vals["period"] - vals["step_length"]) > 1e-6 * vals["step_length"]:
        raise ValueError(
            f"gait file: speed x period ({vals['speed']:g} m/s x {vals['period']:g} s) "
            f"must equal step_length ({vals['step_length']:g} m)"
        )
    try:
        alpha = np.asarray(d["alpha"], dtype=float)
    except (TypeError, ValueError):
        raise ValueError("gait file: alpha must be a matrix of numbers (one row per actuated joint)") from None
    if alpha.ndim != 2 or alpha.shape[1] < 4 or not np.all(np.isfinite(alpha)):
        raise ValueError(
            "gait file: alpha must be a finite matrix with one row per actuated joint and at least 4 columns; "
            f"got shape {alpha.shape}"
        )


def shipped_gaits() -> list[str]:
    """Names of the gaits shipped with hinfwalk (each named as the robot it is for), sorted."""
    files = resources.files("hinfwalk.gait") / "data"
    return sorted(p.name[: -len(".json")] for p in files.iterdir() if p.name.endswith(".json"))


def load(name: str = "rabbit") -> Gait:
    """A gait shipped with hinfwalk (named as its robot), or a gait JSON file.

    ``"rabbit"`` (0.45 m, 0.80 m/s, SPEC section 3.2), ``"three_link"``
    (0.5 m, 0.8 m/s) and ``"five_link_2003"`` (0.45 m, 0.7 m/s): the targets in
    each robot description's ``[gait]`` section, optimized by
    :func:`hinfwalk.gait.optimize.optimize_gait`.

    Parameters
    ----------
    name : str or path
        A shipped gait's name, or a file written by :meth:`Gait.save` (``.json``).

    Returns
    -------
    Gait

    Raises
    ------
    ValueError
        Naming the shipped gaits, for a name that is neither one nor an existing file.
    """
    p = Path(name)
    if p.suffix == ".json" or p.exists():
        if not p.is_file():
            raise ValueError(f"gait: no gait file at {str(p)!r} (a shipped gait name or a gait JSON file)")
        return Gait.load(p)
    files = resources.files("hinfwalk.gait") / "data"
    available = shipped_gaits()
    if name not in available:
        raise ValueError(f"no shipped gait named {name!r}; available: {available}")
    return Gait.from_dict(json.loads((files / f"{name}.json").read_text()))


#: Version of the stored orbit's form (part of its digest).
ORBIT_STORE_FORMAT = 1
# the parts of the package an orbit depends on
_ORBIT_SOURCES = ("model", "gait", "_casadi.py", "_io.py", "_hermite.py", "_store.py")


def _stored_orbit(gait: Gait, n: int) -> NominalOrbit:
    """The orbit of ``gait`` on ``n`` points from the store (``<cache>/orbits``), or computed and stored.

    Its name is a digest of the gait's JSON form, the robot's description digest, ``n``, the sources of the
    model and gait stages and the library versions (the rules of :mod:`hinfwalk._store`); computing it takes
    0.1-0.3 s of every process that loads a gait.
    """
    name = digest([ORBIT_STORE_FORMAT, gait.to_dict(), gait.model.digest, int(n), library_versions(),
                   source_digest(_ORBIT_SOURCES)])  # fmt: skip
    compute = lambda: compute_orbit(gait.model, gait.alpha, gait.theta_plus, gait.theta_minus, n=n)  # noqa: E731
    if not store_enabled():
        return compute()
    return load_or_compute(store_dir("orbits") / f"orbit-{name}.pkl", compute)
