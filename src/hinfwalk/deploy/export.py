"""Export one controller design as a self-contained C99 library.

:func:`export_controller` writes, for a :class:`~hinfwalk.control.base.Controller`
with a CasADi form, a folder ``DIR`` with

* ``DIR/<name>.c``: CasADi's code generation of the controller's sample (its
  :meth:`~hinfwalk.control.base.Controller.casadi_update`, its
  :meth:`~hinfwalk.control.base.Controller.casadi_sample_reset` and its
  initial state; every gain table is a ``static const`` array there) followed
  by a small hand-written wrapper;
* ``DIR/<name>.h``: the API, the sizes, the layouts of the state (from
  ``controller.state_labels``) and of the diagnostics, and the units, sign
  conventions, joint order and stance relabelling generated from the robot's
  description;
* ``DIR/Makefile``, ``DIR/README.md`` (the calling sequence),
  ``DIR/<name>_selftest.c`` and the manifest ``DIR/<name>.json``.

The export reads only the :class:`~hinfwalk.control.base.Controller` interface
(``casadi_update``, ``casadi_sample_reset``, ``initial_state``, ``n_state``,
``state_labels``, ``diagnostic_names``, ``measures_velocities``) and the
model's description, so a controller whose state grows keeps exporting.

The wrapper's step is the simulator's sample (:mod:`hinfwalk.sim.simulator`):
at the first sample after an impact the state is reset, z <- reset(z), then
(torque, z, diagnostics) = update(t, h, y, impact, z). Around it the wrapper
checks the measurement (NaN/Inf, the accepted range, the phase) and the motor
limit, with documented status codes and safe outputs (see the header).

The initial state the C ``init`` computes from the first measurement is the
controller's ``initial_state(t0, y0)``, reproduced generically: a constant when
it does not depend on (t0, y0) (checked at several measurements), else the
controller's ``casadi_initial_state()`` if it has one, else its continuous-mode
jump ``(z, y+) -> z+`` applied to the measurement when that equals
``initial_state`` (checked to 1e-10); otherwise the export refuses.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from importlib import resources
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import casadi as ca
import numpy as np

from .._io import atomic_write_json, atomic_write_text
from ..control.base import Controller
from ..gait.gait import Gait

__all__ = [
    "ExportError",
    "ExportedController",
    "export_controller",
    "table_checksum",
    "check_c_name",
    "default_c_name",
    "DEFAULT_POSITION_MARGIN",
    "DEFAULT_VELOCITY_MARGIN",
    "DEFAULT_PHASE_MARGIN",
    "DEFAULT_MAX_HOLD_SAMPLES",
    "KAT_SAMPLES",
]

#: Default widening (rad) of the orbit's range of each measured position: the accepted range.
DEFAULT_POSITION_MARGIN = 1.0
#: Default widening (rad/s) of the orbit's range of each measured velocity.
DEFAULT_VELOCITY_MARGIN = 10.0
#: Default widening of the step's phase range [theta-, theta+] on each side, as a share of theta+ - theta- (a robust
#: H-inf walk down an 18 degree step reaches 0.30 rad = 0.51 of the step below theta-: half a step is too little).
DEFAULT_PHASE_MARGIN = 1.0
#: Default number of rejected samples in a row during which the last torque is held.
DEFAULT_MAX_HOLD_SAMPLES = 20
#: Samples of the known-answer test embedded in the library (one of them with an impact).
KAT_SAMPLES = 4
#: The sample of the known-answer test that carries the impact flag.
KAT_IMPACT_SAMPLE = 2
#: Relative tolerance to which a CasADi form of the initial state must equal ``initial_state``.
INIT_TOLERANCE = 1e-10


class ExportError(ValueError):
    """A controller or an argument the export cannot take (the message names it)."""


@dataclass(frozen=True)
class ExportedController:
    """What :func:`export_controller` wrote.

    Attributes
    ----------
    name : str
        The C prefix of every symbol (``<name>_step``, ``<NAME>_OK``, ...).
    folder : Path
        The folder of the files.
    manifest : dict
        The content of ``<name>.json``: sizes, labels, defaults, checksum, design.
    """

    name: str
    folder: Path
    manifest: dict = field(repr=False)

    @property
    def header(self) -> Path:
        """``<name>.h``: the API, sizes, layouts and conventions."""
        return self.folder / f"{self.name}.h"

    @property
    def source(self) -> Path:
        """``<name>.c``: CasADi's generated code and the wrapper."""
        return self.folder / f"{self.name}.c"

    @property
    def selftest_source(self) -> Path:
        """``<name>_selftest.c``: the self-test program."""
        return self.folder / f"{self.name}_selftest.c"

    @property
    def makefile(self) -> Path:
        """``Makefile``."""
        return self.folder / "Makefile"

    @property
    def readme(self) -> Path:
        """``README.md``: the calling sequence."""
        return self.folder / "README.md"

    @property
    def manifest_path(self) -> Path:
        """``<name>.json``: the manifest."""
        return self.folder / f"{self.name}.json"

    def files(self) -> list[Path]:
        """Every file of the export."""
        return [self.header, self.source, self.selftest_source, self.makefile, self.readme, self.manifest_path]

    @classmethod
    def load(cls, folder: str | Path, name: str | None = None) -> "ExportedController":
        """An export written earlier: the folder (and the name, if it holds several manifests).

        Parameters
        ----------
        folder : str or Path
            The export's folder.
        name : str, optional
            The C prefix (the manifest ``<name>.json``); default: the folder's only manifest beside its header.

        Returns
        -------
        ExportedController

        Raises
        ------
        ExportError
            If the folder holds no manifest (or several and no ``name``).
        """
        folder = Path(folder)
        if name is None:
            found = [p for p in sorted(folder.glob("*.json")) if (folder / f"{p.stem}.h").is_file()]
            if len(found) != 1:
                raise ExportError(
                    f"{folder}: expected one exported controller (<name>.json "
                    f"beside <name>.h), found {len(found)}; pass name="
                )
            name = found[0].stem
        path = folder / f"{name}.json"
        if not path.is_file():
            raise ExportError(f"{folder}: no manifest {name}.json (not an exported controller)")
        return cls(name=name, folder=folder, manifest=json.loads(path.read_text()))


# ---- small helpers ---------------------------------------------------------------------------
_C_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,62}$")
_C_KEYWORDS = {"auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else", "enum",
               "extern", "float", "for", "goto", "if", "inline", "int", "long", "register", "restrict", "return",
               "short", "signed", "sizeof", "static", "struct", "switch", "typedef", "union", "unsigned", "void",
               "volatile", "while"}  # fmt: skip


def check_c_name(name: str) -> str:
    """``name`` if it can prefix C symbols (a letter, then letters, digits or _, at most 63; not a keyword).

    Names starting with ``hwcg`` (any case) are refused too.

    Parameters
    ----------
    name : str
        The prefix to check.

    Returns
    -------
    str
        ``name``.

    Raises
    ------
    ExportError
        Naming the rule.
    """
    if not isinstance(name, str) or not _C_NAME.match(name) or name in _C_KEYWORDS or name.lower().startswith("hwcg"):
        raise ExportError(
            "name must be a C identifier: a letter, then letters, digits or _ (at most 63), not a C keyword; "
            f"got {name!r}"
        )
    return name


def default_c_name(*parts: str) -> str:
    """A C prefix from ``parts`` (robot, controller, variant, ...): joined by ``_``, other characters replaced.

    Runs of characters other than letters, digits and ``_`` become ``_``; a name that does not start with a
    letter gets ``hw_`` in front; at most 63 characters. Empty parts are skipped.

    Parameters
    ----------
    *parts : str
        The words of the name.

    Returns
    -------
    str
    """
    text = "_".join(str(p) for p in parts if p)
    text = re.sub(r"[^A-Za-z0-9_]+", "_", text).strip("_")
    if not text or not text[0].isalpha():
        text = "hw_" + text
    return text[:63]


def _c_double(x: float) -> str:
    """An exact C99 literal of a double (hexadecimal), INFINITY or NAN."""
    x = float(x)
    if np.isnan(x):
        return "NAN"
    if np.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return float.hex(x)


def _c_array(values, per_line: int = 4, indent: str = "    ") -> str:
    """A C initializer of doubles (``{0}`` for none: C99 has no empty arrays)."""
    vals = [_c_double(v) for v in np.ravel(values)]
    if not vals:
        return "{0}"
    if len(vals) <= per_line:
        return "{" + ", ".join(vals) + "}"
    lines = [indent + ", ".join(vals[i : i + per_line]) for i in range(0, len(vals), per_line)]
    return "{\n" + ",\n".join(lines) + "}"


def _c_matrix(rows, width: int) -> str:
    """A C initializer of a 2-D array (rows of ``width`` doubles, at least one column)."""
    return (
        "{\n"
        + ",\n".join(
            "    " + _c_array(np.ravel(r) if width else [0.0], per_line=8, indent="        ").replace("\n", "\n    ")
            for r in rows
        )
        + "}"
    )


def _c_strings(labels) -> str:
    if not labels:
        return '{""}'
    return "{" + ", ".join(json.dumps(str(s)) for s in labels) + "}"


def _macro_names(labels, prefix: str) -> list[str]:
    """One C macro name per label (upper case, non-alphanumerics as _, made unique)."""
    out, seen = [], {}
    for lab in labels:
        base = re.sub(r"[^A-Za-z0-9]+", "_", str(lab).replace("^", "_hat")).strip("_").upper() or "ENTRY"
        k = seen.get(base, 0)
        seen[base] = k + 1
        out.append(f"{prefix}{base}" + (f"_{k + 1}" if k else ""))
    return out


def _hinfwalk_version() -> str:
    try:
        return version("hinfwalk")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def _template(name: str) -> str:
    return resources.files("hinfwalk.deploy").joinpath("templates", name).read_text()


def _render(text: str, values: dict) -> str:
    def sub(m):
        key = m.group(1)
        if key not in values:
            raise KeyError(f"template placeholder @@{key}@@ has no value")
        return str(values[key])

    return re.sub(r"@@([A-Z0-9_]+)@@", sub, text)


# ---- the tables' checksum ----------------------------------------------------------------------
_TABLE = re.compile(r"static const casadi_real (casadi_c\d+)\[(\d+)\] =\s*\{([^}]*)\};")


def _tables(code: str) -> list[tuple[str, np.ndarray]]:
    """The ``static const casadi_real`` arrays of CasADi's generated code (name, values)."""
    out = []
    for m in _TABLE.finditer(code):
        tokens = [t.strip() for t in m.group(3).split(",") if t.strip()]
        vals = np.array([float(t.replace("casadi_inf", "inf")) for t in tokens], dtype=float)
        if len(vals) != int(m.group(2)):
            raise ExportError(
                f"could not read table {m.group(1)} of the generated code ({len(vals)} of {m.group(2)} numbers)"
            )
        out.append((m.group(1), vals))
    return out


def table_checksum(tables) -> int:
    r"""The checksum the C library recomputes over its tables (``<name>_table_checksum``).

    With u_i the IEEE-754 bits (as unsigned 64-bit integers) of the i-th number
    of the tables taken in order,

    .. math::

        h = \sum_i u_i (2 i + 1) \pmod{2^{64}}.

    Any single changed number changes h (odd weights are invertible modulo
    2^64), its sign included. (An earlier form, h_1 xor (h_2 K) with h_2 the
    xor of the u_i and K odd, missed every single sign flip: both terms
    changed by 2^63 and cancelled.)

    Parameters
    ----------
    tables : sequence of array_like
        The tables' numbers (float64), in the order of the generated code.

    Returns
    -------
    int
        h, in [0, 2^64).
    """
    with np.errstate(over="ignore"):
        h = np.uint64(0)
        index = 0
        for vals in tables:
            u = np.ascontiguousarray(np.asarray(vals, dtype="<f8")).view("<u8").astype(np.uint64)
            w = (2 * np.arange(index, index + len(u), dtype=np.uint64) + np.uint64(1)).astype(np.uint64)
            h = np.uint64(h + np.sum(u * w, dtype=np.uint64))
            index += len(u)
        return int(h)


# ---- reading the controller ------------------------------------------------------------------
@dataclass
class _Forms:
    update: ca.Function
    reset: ca.Function | None
    init: ca.Function | None  # (t0, y0) -> z0, or None: constant z_default
    z_default: np.ndarray
    n_y: int
    n_z: int
    n_u: int
    n_diag: int
    init_kind: str


def _check_update(controller: Controller, fn: ca.Function, n_y: int, n_u: int) -> tuple[int, int]:
    name = controller.name
    n_z = int(controller.n_state)
    n_d = len(tuple(controller.diagnostic_names))
    if fn.n_in() != 5:
        raise ExportError(
            f"controller {name!r}: casadi_update must take (t, h, y, impact, z); it takes {fn.n_in()} inputs"
        )
    want_in = [(1, 1), (1, 1), (n_y, 1), (1, 1), (n_z, 1)]
    for i, (label, shape) in enumerate(zip(("t", "h", "y", "impact", "z"), want_in)):
        got = (fn.size1_in(i), fn.size2_in(i))
        if got != shape and not (shape[0] == 0 and fn.numel_in(i) == 0):
            raise ExportError(
                f"controller {name!r}: casadi_update input {label} is {got[0]}x{got[1]}, expected {shape[0]}x{shape[1]}"
            )
        if fn.numel_in(i) and not fn.sparsity_in(i).is_dense():
            raise ExportError(
                f"controller {name!r}: casadi_update input {label} is sparse; the export needs dense inputs"
            )
    want_out = 3 if n_d else 2
    if fn.n_out() != want_out:
        raise ExportError(
            f"controller {name!r}: casadi_update gives {fn.n_out()} outputs, "
            f"expected {want_out} (torque, z_next{', diagnostics' if n_d else ''})"
        )
    for i, (label, size) in enumerate(zip(("torque", "z_next", "diagnostics"), (n_u, n_z, n_d))):
        if i < fn.n_out() and fn.numel_out(i) != size:
            raise ExportError(
                f"controller {name!r}: casadi_update output {label} has {fn.numel_out(i)} entries, expected {size}"
            )
    return n_z, n_d


def _nominal_measurement(gait: Gait, measures_velocities: bool) -> np.ndarray:
    q0, dq0 = gait.initial_state()
    return np.concatenate([q0, dq0]) if measures_velocities else np.asarray(q0, dtype=float).copy()


def _initial_state_form(controller: Controller, y_nominal: np.ndarray, n_z: int):
    """(kind, init function or None, z_default) reproducing ``controller.initial_state`` (module docstring)."""
    name = controller.name
    n_y = len(y_nominal)
    z_ref = np.asarray(controller.initial_state(0.0, y_nominal.copy()), dtype=float).reshape(-1)
    if z_ref.shape != (n_z,):
        raise ExportError(f"controller {name!r}: initial_state gives {z_ref.size} entries, n_state is {n_z}")
    rng = np.random.default_rng(19)
    probes = [(0.0, y_nominal)] + [
        (t0, y_nominal + 0.02 * rng.standard_normal(n_y)) for t0 in (0.0, 0.37) for _ in range(2)
    ]
    z_probe = [np.asarray(controller.initial_state(t0, y.copy()), dtype=float).reshape(-1) for t0, y in probes]
    if n_z == 0 or all(np.array_equal(z, z_ref) for z in z_probe):
        return "constant", None, z_ref

    t0s, y0s = ca.SX.sym("t0"), ca.SX.sym("y0", n_y)
    candidates = []
    hook = getattr(controller, "casadi_initial_state", None)
    if callable(hook):
        f = hook()
        if f is not None:
            candidates.append(
                (
                    "casadi_initial_state",
                    ca.Function("hwcg_init", [t0s, y0s], [ca.densify(f(t0s, y0s))], ["t0", "y0"], ["z0"]),
                )
            )
    jump = controller.casadi_jump()
    if jump is not None and jump.n_in() == 2 and jump.numel_in(1) == n_y and jump.numel_out(0) == n_z:
        candidates.append(
            (
                "casadi_jump(z, y0)",
                ca.Function("hwcg_init", [t0s, y0s], [ca.densify(jump(ca.DM(z_ref), y0s))], ["t0", "y0"], ["z0"]),
            )
        )
    worst = {}
    for label, f in candidates:
        err = max(
            float(np.max(np.abs(np.asarray(f(t0, y), dtype=float).ravel() - z) / (1.0 + np.abs(z))))
            for (t0, y), z in zip(probes, z_probe)
        )
        worst[label] = err
        if err <= INIT_TOLERANCE:
            return label, f, z_ref
    found = (
        "; ".join(f"{k} differs by {v:.3g}" for k, v in worst.items())
        or "it has neither casadi_initial_state() nor a jump (z, y+) -> z+"
    )
    raise ExportError(
        f"controller {name!r}: its initial_state depends on the first measurement and no CasADi form reproduces it "
        f"({found}); give the controller a casadi_initial_state() -> Function (t0, y0) -> z0"
    )


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    """``fn`` under another name with dense outputs (an MX call: the generated code of ``fn`` is unchanged)."""
    ins = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    outs = [ca.densify(o) for o in fn.call(ins)]
    return ca.Function(
        name, ins, outs, [fn.name_in(i) for i in range(fn.n_in())], [fn.name_out(i) for i in range(fn.n_out())]
    )


def _forms(controller: Controller, gait: Gait) -> _Forms:
    model = gait.model
    fn = controller.casadi_update()
    if fn is None:
        raise ExportError(
            f"controller {controller.name!r} has no CasADi form (casadi_update() "
            "is None): only CasADi controllers can be exported to C"
        )
    n = int(model.n)
    n_u = int(model.n_u)
    n_y = 2 * n if controller.measures_velocities else n
    n_z, n_d = _check_update(controller, fn, n_y, n_u)
    reset = controller.casadi_sample_reset()
    if reset is not None and (
        reset.n_in() != 1 or reset.numel_in(0) != n_z or reset.n_out() != 1 or reset.numel_out(0) != n_z
    ):
        raise ExportError(f"controller {controller.name!r}: casadi_sample_reset must map z ({n_z}) to z+ ({n_z})")
    y_nom = _nominal_measurement(gait, controller.measures_velocities)
    kind, init, z_default = _initial_state_form(controller, y_nom, n_z)
    return _Forms(
        update=_renamed(fn, "hwcg_update"),
        reset=_renamed(reset, "hwcg_reset") if reset is not None else None,
        init=_renamed(init, "hwcg_init") if init is not None else None,
        z_default=z_default,
        n_y=n_y,
        n_z=n_z,
        n_u=n_u,
        n_diag=n_d,
        init_kind=kind,
    )


def _known_answer_test(forms: _Forms, y_nominal: np.ndarray, n: int, h: float) -> dict:
    """Inputs and hinfwalk's outputs of the embedded known-answer test (CasADi's evaluation)."""
    sign = np.where(np.arange(forms.n_y) % 2 == 0, 1.0, -1.0)
    scale = np.where(np.arange(forms.n_y) < n, 1e-3, 1e-2)
    y0 = y_nominal + sign * scale
    z0 = forms.z_default.copy() if forms.init is None else np.asarray(forms.init(0.0, y0), dtype=float).ravel()
    ts, ys, imps, taus, zs, ds = [], [], [], [], [], []
    z = z0.copy()
    for k in range(KAT_SAMPLES):
        t = k * h
        y = y0.copy()
        if forms.n_y == 2 * n:
            y[:n] += t * y0[n:]  # moving with the measured velocity
        else:
            y[:n] += t * np.linspace(-0.5, 0.5, n)  # and some motion of the positions
        impact = 1 if k == KAT_IMPACT_SAMPLE else 0
        if impact and forms.reset is not None:
            z = np.asarray(forms.reset(z), dtype=float).ravel()
        out = forms.update(t, h, y, float(impact), z)
        tau = np.asarray(out[0], dtype=float).ravel()
        z = np.asarray(out[1], dtype=float).ravel()
        d = np.asarray(out[2], dtype=float).ravel() if forms.n_diag else np.zeros(0)
        ts.append(t), ys.append(y), imps.append(impact), taus.append(tau), zs.append(z.copy()), ds.append(d)
    if not all(np.all(np.isfinite(v)) for v in (*taus, *zs)):
        raise ExportError(
            "the known-answer test of the export gave non-finite torques or states: "
            "the controller misbehaves near its nominal start"
        )
    return {"t0": 0.0, "y0": y0, "z0": z0, "t": ts, "y": ys, "impact": imps, "tau": taus, "z": zs, "diag": ds}


# ---- conventions, from the robot's description -----------------------------------------------
def _mirror_joints(model) -> dict:
    """Joint (and foot link) of the other leg, for the labels of a right-leg stance."""
    d = model.description
    mirror = {}
    for a, b in zip(d.legs.left, d.legs.right):
        la, lb = d.link(a), d.link(b)
        mirror[la.name], mirror[lb.name] = lb.name, la.name
        if la.joint is not None and lb.joint is not None:
            mirror[la.joint.name], mirror[lb.joint.name] = lb.joint.name, la.joint.name
    return mirror


def _conventions(model, gait: Gait, measures_velocities: bool, torque_limit) -> tuple[list[str], str]:
    """(lines of the header's comment, Markdown of the README) describing y, tau, the legs and the phase."""
    topo = getattr(model, "topology", None)  # a PlanarBiped's; another HybridBipedModel gives its labels only
    n, n_u = int(model.n), int(model.n_u)
    mirror = _mirror_joints(model) if topo is not None else {}
    first = (
        [topo.link_names[0]] + list(topo.coordinate_joints)
        if topo is not None
        else [lab.split(" ", 1)[-1] for lab in model.coordinate_labels]
    )
    labels = list(model.coordinate_labels)
    act = [int(i) for i in model.actuated]
    rows = []
    for k in range(n):
        left = first[k]
        kind = "absolute angle of link" if k == 0 else "joint"
        rows.append((k, labels[k], kind, left, mirror.get(left, left)))
    lines = ["Coordinates q (the stance labels: q[0] is the stance foot's link, then the joints):",
             "    index  label                   physical (left leg in stance / right leg in stance)"]  # fmt: skip
    for k, lab, kind, left, right in rows:
        lines.append(
            f"    q[{k}]   {lab:<23s} {kind} {left} / {right}"
            if left != right
            else f"    q[{k}]   {lab:<23s} {kind} {left}"
        )
    lines.append("Absolute link angles (rad, counter-clockwise from +x; leg links measured towards the hip):")
    for i, lab in enumerate(topo.link_labels if topo is not None else ()):
        terms = " ".join(
            f"{'+' if c > 0 else '-'} {'' if abs(c) == 1 else f'{abs(c):g} '}q{k + 1}"
            for k, c in enumerate(topo.T[i])
            if c != 0
        ).lstrip("+ ")
        lines.append(f"    a({lab}) = {terms}")
    if measures_velocities:
        lines.append(f"Measurement y ({2 * n}): y[i] = q[i] (rad), y[{n} + i] = dq[i]/dt (rad/s), i = 0..{n - 1}.")
    else:
        lines.append(
            f"Measurement y ({n}): y[i] = q[i] (rad), i = 0..{n - 1}: positions only (the controller estimates the "
            "velocities)."
        )
    lines.append(
        f"Torques tau ({n_u}, N m): tau[j] acts on q[k] (generalized force B tau), positive in the direction of "
        "increasing q[k]:"
    )
    for j, k in enumerate(act):
        left = first[k]
        lines.append(f"    tau[{j}] -> q[{k}] {model.torque_labels[j]:<14s} joint {left} / {mirror.get(left, left)}")
    R = np.asarray(model.relabel, dtype=float)
    Ru = np.asarray(model.torque_relabel, dtype=float)
    lines.append(
        "Impacts: when the swing foot touches down the legs swap roles. Pass impact = 1 at the first sample after the"
    )
    lines.append(
        "    touchdown and give y in the new stance labels from that sample on; "
        "the library resets its own state (q+ = R q-,"
    )
    lines.append(
        "    the impact map and its reference). Map tau to the physical joints by the current stance leg (table above)."
    )
    lines.append("    R = " + "; ".join(" ".join(f"{v:g}" for v in row) for row in R) + "  (rows; q+ = R q-)")
    lines.append(
        "    torque relabel = "
        + "; ".join(" ".join(f"{v:g}" for v in row) for row in Ru)
        + "  (a torque held across the impact)"
    )
    phase_terms = " ".join(
        f"{'+' if c > 0 else '-'} {'' if abs(c) == 1 else f'{abs(c):g} '}q{k + 1}"
        for k, c in enumerate(model.phase_row)
        if c != 0
    ).lstrip("+ ")
    orb = gait.orbit()
    lines.append(
        f"Phase theta = {phase_terms} (rad): the step runs from theta+ = {gait.theta_plus:.6g} to theta- = "
        f"{gait.theta_minus:.6g}"
    )
    lines.append(f"    (theta decreases walking forward); nominal step period {orb.period:.6g} s.")
    motor_limit = (
        f"{torque_limit:g} N m per joint"
        if torque_limit is not None
        else "none given by the description (cfg.torque_limit = INFINITY)"
    )
    lines.append(f"Motor limit: {motor_limit}.")

    md = ["| index | coordinate | physical: left leg in stance | right leg in stance |", "|---|---|---|---|"]
    md += [f"| `q[{k}]` | {lab} | {kind} `{left}` | `{right}` |" for k, lab, kind, left, right in rows]
    md.append("")
    if measures_velocities:
        md.append(f"The measurement is `y = (q, dq/dt)` ({2 * n} entries, rad and rad/s), the full state.")
    else:
        md.append(
            f"The measurement is `y = q` ({n} joint and foot-link angles, rad): the controller estimates the "
            "velocities."
        )
    md.append("Angles in rad, counter-clockwise from +x (x forward, y up); absolute link angles: "
              + ", ".join(ln.strip() for ln in lines if ln.startswith("    a(")) + ".")  # fmt: skip
    md.append("")
    md.append("| torque | acts on | joint (left leg in stance) | (right leg in stance) |")
    md.append("|---|---|---|---|")
    md += [
        f"| `tau[{j}]` | `q[{k}]` {model.torque_labels[j]} | `{first[k]}` | `{mirror.get(first[k], first[k])}` |"
        for j, k in enumerate(act)
    ]
    md.append("")
    md.append("Torques in N m, positive in the direction of increasing q (generalized force B τ). At a touchdown the "
              "legs swap roles: pass `impact = 1` at the first sample after it and give `y` in the new stance labels "
              "from that sample on; the library resets its state through the impact map and relabels it. Map `tau` to "
              f"the physical joints by the current stance leg. The phase θ = {phase_terms} runs from θ+ = "
              f"{gait.theta_plus:.6g} to θ− = {gait.theta_minus:.6g} rad over a step "
              f"({orb.period:.6g} s nominal).")  # fmt: skip
    return lines, "\n".join(md)


def _measurement_labels(model, measures_velocities: bool) -> list[str]:
    labels = [f"{lab} (rad)" for lab in model.coordinate_labels]
    if measures_velocities:
        labels += [f"d{lab.split(' ', 1)[0]}/dt (rad/s)" for lab in model.coordinate_labels]
    return labels


def _default_ranges(gait: Gait, n_y: int, position_margin: float, velocity_margin: float, phase_margin: float):
    """Accepted (y_min, y_max) and (phase_min, phase_max): the orbit's range over the step, widened."""
    orb = gait.orbit()
    step = orb.step
    q = np.asarray(orb.q[step], dtype=float)
    dtheta = -np.sqrt(2.0 * np.maximum(np.asarray(orb.zeta[step], dtype=float), 0.0))
    dq = np.asarray(orb.dq_dtheta[step], dtype=float) * dtheta[:, None]
    n = q.shape[1]
    lo = [q.min(axis=0) - position_margin]
    hi = [q.max(axis=0) + position_margin]
    if n_y == 2 * n:
        lo.append(dq.min(axis=0) - velocity_margin)
        hi.append(dq.max(axis=0) + velocity_margin)
    width = gait.theta_plus - gait.theta_minus
    return (
        np.concatenate(lo),
        np.concatenate(hi),
        gait.theta_minus - phase_margin * width,
        gait.theta_plus + phase_margin * width,
    )


def _plant_estimate_index(labels, n: int) -> list[int] | None:
    """Indices of q1^..qn^, dq1^..dqn^ in the state labels, if all are there."""
    pos = {str(lab): i for i, lab in enumerate(labels)}
    want = [f"q{i + 1}^" for i in range(n)] + [f"dq{i + 1}^" for i in range(n)]
    return [pos[w] for w in want] if all(w in pos for w in want) else None


# ---- the export ------------------------------------------------------------------------------
def export_controller(
    controller: Controller,
    gait: Gait,
    out: str | Path,
    *,
    name: str | None = None,
    sample_time: float = 1e-3,
    torque_limit: float | str | None = "robot",
    position_margin: float = DEFAULT_POSITION_MARGIN,
    velocity_margin: float = DEFAULT_VELOCITY_MARGIN,
    phase_margin: float = DEFAULT_PHASE_MARGIN,
    max_hold_samples: int = DEFAULT_MAX_HOLD_SAMPLES,
    design: dict | None = None,
) -> ExportedController:
    """Write the C99 library of one controller design (module docstring) into the folder ``out``.

    Parameters
    ----------
    controller : Controller
        A controller with a CasADi form (``casadi_update``), e.g. from
        :func:`hinfwalk.control.registry.build_controller`.
    gait : Gait
        Its gait; ``gait.model`` is the robot (sizes, labels, conventions).
    out : path
        Folder to write into (created; existing files of the same name are
        replaced, each atomically).
    name : str, optional
        The C prefix of every symbol; default ``<robot>_<controller.name>``.
    sample_time : float
        Default sample time h (s) of ``<name>_config`` and of the known-answer test, in (0, 0.1].
    torque_limit : float, "robot" or None
        Default motor limit (N m) of every joint the wrapper enforces;
        ``"robot"``: the description's (none if it gives none); None: none.
    position_margin, velocity_margin : float
        Widening (rad, rad/s) of the orbit's range of each measured entry: the
        default accepted measurement range.
    phase_margin : float
        Widening of [theta-, theta+] as a share of the step: the default accepted phase.
    max_hold_samples : int
        Default number of rejected samples in a row during which the last torque is held.
    design : dict, optional
        The configuration the controller was built with, recorded in the manifest.

    Returns
    -------
    ExportedController

    Raises
    ------
    ExportError
        If the controller has no CasADi form, its forms are inconsistent, its
        initial state cannot be reproduced, or an argument is out of range.
    """
    if not isinstance(controller, Controller):
        raise ExportError(f"controller must be a hinfwalk.control.Controller, got {type(controller).__name__}")
    if not isinstance(gait, Gait):
        raise ExportError(f"gait must be a hinfwalk.gait.Gait, got {type(gait).__name__}")
    model = gait.model
    controller = controller.bind(model)
    h, limit = _checked_settings(
        model, sample_time, torque_limit, position_margin, velocity_margin, phase_margin, max_hold_samples
    )
    robot = model.description.name
    name = check_c_name(name if name is not None else default_c_name(robot, controller.name))

    forms = _forms(controller, gait)
    generated = _generate_code(name, forms)
    y_nom = _nominal_measurement(gait, controller.measures_velocities)
    kat = _known_answer_test(forms, y_nom, int(model.n), h)
    y_min, y_max, phase_min, phase_max = _default_ranges(
        gait, forms.n_y, position_margin, velocity_margin, phase_margin
    )
    state_labels = [str(s) for s in controller.state_labels]
    if len(state_labels) != forms.n_z:
        raise ExportError(f"controller {controller.name!r}: {len(state_labels)} state_labels for n_state = {forms.n_z}")
    design = dict(design) if design is not None else {}
    plan = _ExportPlan(
        name=name,
        model=model,
        controller=controller,
        forms=forms,
        generated=generated,
        sample_time=h,
        limit=limit,
        position_margin=position_margin,
        velocity_margin=velocity_margin,
        phase_margin=phase_margin,
        max_hold_samples=max_hold_samples,
        y_nominal=y_nom,
        kat=kat,
        y_min=y_min,
        y_max=y_max,
        phase_min=phase_min,
        phase_max=phase_max,
        state_labels=state_labels,
        diag_labels=[str(s) for s in controller.diagnostic_names],
        estimate_index=_plant_estimate_index(state_labels, int(model.n)),
        conventions=_conventions(model, gait, controller.measures_velocities, limit),
        measurement_labels=_measurement_labels(model, controller.measures_velocities),
        torque_labels=[f"{lab} (N m)" for lab in model.torque_labels],
        design=design,
        controller_type=str(design.get("type", controller.name)),
        variant=str(design.get("variant", "custom")),
        hinfwalk_version=_hinfwalk_version(),
    )
    manifest = _manifest(plan)
    folder = _write_files(out, name, _template_values(plan), manifest)
    return ExportedController(name=name, folder=folder, manifest=json.loads(json.dumps(manifest)))


def _checked_settings(
    model, sample_time, torque_limit, position_margin, velocity_margin, phase_margin, max_hold_samples
) -> tuple[float, float | None]:
    """The sample time (s) and the motor limit (N m or None) after checking every setting (ExportError)."""
    h = float(sample_time)
    if not (np.isfinite(h) and 0.0 < h <= 0.1):
        raise ExportError(f"sample_time must be in (0, 0.1] s; got {sample_time!r}")
    for label, v in (
        ("position_margin", position_margin),
        ("velocity_margin", velocity_margin),
        ("phase_margin", phase_margin),
    ):
        if not (np.isfinite(v) and v >= 0):
            raise ExportError(f"{label} must be a finite number >= 0; got {v!r}")
    if int(max_hold_samples) != max_hold_samples or not (0 <= max_hold_samples <= 1_000_000):
        raise ExportError(f"max_hold_samples must be an integer in [0, 1000000]; got {max_hold_samples!r}")
    if torque_limit == "robot":
        limit = model.torque_limit
    elif torque_limit is None:
        limit = None
    else:
        limit = float(torque_limit)
        if not (np.isfinite(limit) and limit > 0):
            raise ExportError(f"torque_limit must be a positive number (N m), 'robot' or None; got {torque_limit!r}")
    return h, limit


@dataclass(frozen=True)
class _GeneratedCode:
    """CasADi's C code of the controller's functions, its gain tables and the work sizes the wrapper allocates."""

    code: str
    tables: list
    checksum: int
    n_table_values: int
    work: dict


def _generate_code(name: str, forms: _Forms) -> _GeneratedCode:
    """Generate the C code of update (and reset, init) with CasADi; read its tables and work sizes."""
    fns = (
        [forms.update]
        + ([forms.reset] if forms.reset is not None else [])
        + ([forms.init] if forms.init is not None else [])
    )
    cg = ca.CodeGenerator(f"{name}_cg.c", {"with_header": False, "verbose": False})
    for f in fns:
        cg.add(f)
    code = cg.dump()
    tables = _tables(code)
    checksum = table_checksum([v for _, v in tables])
    n_table_values = int(sum(len(v) for _, v in tables))
    sz = {k: max(1, max(int(getattr(f, k)()) for f in fns)) for k in ("sz_arg", "sz_res", "sz_iw", "sz_w")}
    return _GeneratedCode(code=code, tables=tables, checksum=checksum, n_table_values=n_table_values, work=sz)


@dataclass(frozen=True)
class _ExportPlan:
    """Everything an export writes, computed and checked: the templates' values and the manifest come from it."""

    name: str
    model: object
    controller: Controller
    forms: _Forms
    generated: _GeneratedCode
    sample_time: float
    limit: float | None
    position_margin: float
    velocity_margin: float
    phase_margin: float
    max_hold_samples: int
    y_nominal: np.ndarray
    kat: dict
    y_min: np.ndarray
    y_max: np.ndarray
    phase_min: float
    phase_max: float
    state_labels: list
    diag_labels: list
    estimate_index: list | None
    conventions: tuple
    measurement_labels: list
    torque_labels: list
    design: dict
    controller_type: str
    variant: str
    hinfwalk_version: str

    @property
    def robot(self) -> str:
        """The robot's name."""
        return self.model.description.name

    @property
    def title(self) -> str:
        """The robot's title (its name if it has none)."""
        return self.model.description.title or self.robot

    @property
    def limit_text(self) -> str:
        """The default motor limit, in words."""
        return f"{self.limit:g} N m (the robot's motors)" if self.limit is not None else "INFINITY (no limit given)"


def _template_values(p: _ExportPlan) -> dict:
    """The values of the templates' ``@@KEY@@`` placeholders."""
    return {
        **_identity_values(p),
        **_layout_values(p),
        **_default_values(p),
        **_code_values(p),
        **_known_answer_values(p),
    }


def _identity_values(p: _ExportPlan) -> dict:
    """Names, versions, the sample time and the conventions (header comment, README)."""
    conv_lines, conv_md = p.conventions
    return {
        "P": p.name,
        "PU": p.name.upper(),
        "CONTROLLER": p.controller_type,
        "VARIANT": p.variant,
        "ROBOT": p.robot,
        "ROBOT_TITLE": p.title,
        "ROBOT_DIGEST": p.model.description.digest()[:16],
        "HINFWALK_VERSION": p.hinfwalk_version,
        "CASADI_VERSION": ca.__version__,
        "SAMPLE_TIME": _c_double(p.sample_time),
        "SAMPLE_TIME_TEXT": f"{p.sample_time * 1e3:g} ms",
        "CONVENTIONS": "\n".join(" * " + ln for ln in conv_lines),
        "CONVENTIONS_MD": conv_md,
        "CONTROLLER_SUMMARY": str(p.design.get("summary", f"Controller {p.controller.name!r}")).rstrip("."),
    }


def _layout_values(p: _ExportPlan) -> dict:
    """Sizes, the layouts of the state and the diagnostics, the labels and the work sizes."""
    PU, forms, sz = p.name.upper(), p.forms, p.generated.work
    measures_velocities = p.controller.measures_velocities
    return {
        "N_Q": int(p.model.n),
        "N_Y": forms.n_y,
        "N_U": forms.n_u,
        "N_Z": forms.n_z,
        "N_DIAG": forms.n_diag,
        "Y_TEXT": "q, dq (rad, rad/s)" if measures_velocities else "q (rad)",
        "MEASURES_VELOCITIES": int(bool(measures_velocities)),
        "HAS_PLANT_ESTIMATE": int(p.estimate_index is not None),
        "STATE_INDEX": "\n".join(
            f"#define {m} {i} /* {lab} */"
            for i, (m, lab) in enumerate(zip(_macro_names(p.state_labels, f"{PU}_Z_"), p.state_labels))
        )
        or "/* (no internal state) */",
        "STATE_LABELS": _c_strings(p.state_labels),
        "DIAG_INDEX": "\n".join(
            f"#define {m} {i} /* {lab} */"
            for i, (m, lab) in enumerate(zip(_macro_names(p.diag_labels, f"{PU}_DIAG_"), p.diag_labels))
        )
        or "/* (no diagnostics) */",
        "DIAG_LABELS": _c_strings(p.diag_labels),
        "MEASUREMENT_LABELS": _c_strings(p.measurement_labels),
        "TORQUE_LABELS": _c_strings(p.torque_labels),
        "NOMINAL_Y0": _c_array(p.y_nominal, per_line=len(p.y_nominal) + 1),  # one line: a macro
        "INTERNAL_SIZES": "\n".join(
            [f"#define {PU}_N_Z_ALLOC {max(1, forms.n_z)}", f"#define {PU}_N_DIAG_ALLOC {max(1, forms.n_diag)}"]
            + [f"#define {PU}_{k.upper()} {v}" for k, v in sz.items()]
        ),
        "ESTIMATE_INDEX": "{" + ", ".join(str(i) for i in (p.estimate_index or [0])) + "}",
        "SZ_W": sz["sz_w"],
        "SZ_IW": sz["sz_iw"],
        "SZ_ARG": sz["sz_arg"],
        "SZ_RES": sz["sz_res"],
    }


def _default_values(p: _ExportPlan) -> dict:
    """The wrapper's default checks: motor limit, accepted measurement and phase, hold samples."""
    h = p.sample_time
    velocities = f" and {p.velocity_margin:g} rad/s (velocities)" if p.controller.measures_velocities else ""
    return {
        "TORQUE_LIMIT_TEXT": p.limit_text,
        "POSITION_MARGIN": f"{p.position_margin:g}",
        "VELOCITY_MARGIN": f"{p.velocity_margin:g}",
        "PHASE_MIN": f"{p.phase_min:.6g}",
        "PHASE_MAX": f"{p.phase_max:.6g}",
        "PHASE_MARGIN_TEXT": f"{p.phase_margin:g} (theta+ - theta-) on each side",
        "MAX_HOLD": int(p.max_hold_samples),
        "PHASE_ROW": _c_array(p.model.phase_row),
        "Y_MIN": _c_array(p.y_min),
        "Y_MAX": _c_array(p.y_max),
        "TORQUE_LIMIT": _c_array(np.full(p.forms.n_u, np.inf if p.limit is None else p.limit)),
        "PHASE_MIN_HEX": _c_double(p.phase_min),
        "PHASE_MAX_HEX": _c_double(p.phase_max),
        "DEFAULTS_MD": (
            f"sample time {h * 1e3:g} ms; motor limit {p.limit_text}; accepted measurement: the orbit's range widened "
            f"by {p.position_margin:g} rad (positions){velocities}; accepted phase [{p.phase_min:.4f}, "
            f"{p.phase_max:.4f}] rad (the step widened by {p.phase_margin:g} of its length on each side); torque held "
            f"for {int(p.max_hold_samples)} rejected samples."
        ),
    }


def _code_values(p: _ExportPlan) -> dict:
    """CasADi's code, its tables' checksum, the reset and the initial state."""
    forms, gen = p.forms, p.generated
    return {
        "CHECKSUM": f"0x{gen.checksum:016X}",
        "N_TABLE_VALUES": gen.n_table_values,
        "CHECKSUM_CALLS": "\n".join(f"    {p.name}_accumulate({t}, {len(v)}, &h, &index);" for t, v in gen.tables),
        "CASADI_CODE": gen.code,
        "INIT_TEXT": "z0 = the design's initial state, which does not depend on y0"
        if forms.init is None
        else f"z0 from y0 ({forms.init_kind})",
        "HAS_RESET": int(forms.reset is not None),
        "INIT_FROM_MEASUREMENT": int(forms.init is not None),
        "Z_DEFAULT": _c_array(forms.z_default),
    }


def _known_answer_values(p: _ExportPlan) -> dict:
    """The embedded known-answer test: inputs and hinfwalk's outputs."""
    kat, forms = p.kat, p.forms
    return {
        "KAT_N": KAT_SAMPLES,
        "KAT_T0": _c_double(kat["t0"]),
        "KAT_Y0": _c_array(kat["y0"]),
        "KAT_Z0": _c_array(kat["z0"]),
        "KAT_T": _c_array(kat["t"]),
        "KAT_IMPACT": "{" + ", ".join(str(int(i)) for i in kat["impact"]) + "}",
        "KAT_Y": _c_matrix(kat["y"], forms.n_y),
        "KAT_TAU": _c_matrix(kat["tau"], forms.n_u),
        "KAT_Z": _c_matrix(kat["z"], forms.n_z),
        "KAT_DIAG": _c_matrix(kat["diag"], forms.n_diag),
    }


def _manifest(p: _ExportPlan) -> dict:
    """The content of ``<name>.json``: sizes, labels, defaults, checksum, design."""
    forms, gen, limit, name = p.forms, p.generated, p.limit, p.name
    return {
        "format": "hinfwalk-c-export/1",
        "name": name,
        "robot": p.robot,
        "robot_title": p.title,
        "robot_digest": p.model.description.digest(),
        "controller": p.controller_type,
        "controller_name": p.controller.name,
        "variant": p.variant,
        "design": p.design,
        "hinfwalk_version": p.hinfwalk_version,
        "casadi_version": ca.__version__,
        "n_q": int(p.model.n),
        "n_y": forms.n_y,
        "n_u": forms.n_u,
        "n_z": forms.n_z,
        "n_diag": forms.n_diag,
        "measures_velocities": bool(p.controller.measures_velocities),
        "state_labels": p.state_labels,
        "diagnostic_names": p.diag_labels,
        "measurement_labels": p.measurement_labels,
        "torque_labels": p.torque_labels,
        "coordinate_labels": list(p.model.coordinate_labels),
        "phase_row": [float(v) for v in p.model.phase_row],
        "plant_estimate_index": p.estimate_index,
        "has_reset": forms.reset is not None,
        "initial_state": forms.init_kind,
        "defaults": {
            "sample_time": p.sample_time,
            "torque_limit": [None if limit is None else float(limit)] * forms.n_u,
            "y_min": [float(v) for v in p.y_min],
            "y_max": [float(v) for v in p.y_max],
            "phase_min": float(p.phase_min),
            "phase_max": float(p.phase_max),
            "max_hold_samples": int(p.max_hold_samples),
        },
        "table_checksum": f"0x{gen.checksum:016X}",
        "table_values": gen.n_table_values,
        "work": gen.work,
        "files": [f"{name}.h", f"{name}.c", f"{name}_selftest.c", "Makefile", "README.md", f"{name}.json"],
    }


def _write_files(out, name: str, values: dict, manifest: dict) -> Path:
    """Render the templates into the folder ``out`` (created) and write the manifest, each file atomically."""
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise ExportError(f"out: {folder} is a file; give a folder")
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / f"{name}.h", _render(_template("controller.h.in"), values))
    atomic_write_text(folder / f"{name}.c", _render(_template("controller.c.in"), values))
    atomic_write_text(folder / f"{name}_selftest.c", _render(_template("selftest.c.in"), values))
    atomic_write_text(folder / "Makefile", _render(_template("Makefile.in"), values))
    atomic_write_text(folder / "README.md", _render(_template("README.md.in"), values))
    atomic_write_json(folder / f"{name}.json", manifest)
    return folder
