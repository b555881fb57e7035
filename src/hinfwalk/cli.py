"""The ``hinfwalk`` command line (Typer + Rich)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape

app = typer.Typer(
    help="hinfwalk: robust orbital stabilization of underactuated walking robots (Montano et al. 2016, RABBIT).",
    no_args_is_help=True,
    add_completion=False,
)
model_app = typer.Typer(help="The biped model.", no_args_is_help=True)
app.add_typer(model_app, name="model")
gait_app = typer.Typer(help="Gait design: virtual constraints and hybrid zero dynamics.", no_args_is_help=True)
app.add_typer(gait_app, name="gait")
scen_app = typer.Typer(help="The numerical tests of section 5.4 as scenario files.", no_args_is_help=True)
app.add_typer(scen_app, name="scenarios")
control_app = typer.Typer(
    help="Controller syntheses (H-infinity state and output feedback, PD + Luenberger).", no_args_is_help=True
)
app.add_typer(control_app, name="control")


def _mount_atlas():
    from .experiments.atlas.cli import atlas_app

    app.add_typer(atlas_app, name="atlas")


_mount_atlas()

console = Console()
err_console = Console(stderr=True)


def _version_callback(value: bool):
    if value:
        from importlib.metadata import version

        print(f"hinfwalk {version('hinfwalk')}")
        raise typer.Exit()


@app.callback()
def _main_options(
    version: bool = typer.Option(
        False, "--version", callback=_version_callback, is_eager=True, help="Print the version and exit."
    ),
):
    """hinfwalk: robust orbital stabilization of underactuated walking robots."""


def _print_json(obj) -> None:
    import json

    from ._io import to_jsonable

    print(json.dumps(to_jsonable(obj), indent=2))


JSON_HELP = "Print JSON instead of the table."


robots_app = typer.Typer(help="The robots shipped as description files.", no_args_is_help=True)
app.add_typer(robots_app, name="robots")

ROBOT_HELP = "A shipped robot (hinfwalk robots list) or a robot description file (.toml, .urdf)."


def _one_line(message) -> str:
    """A message (a pydantic or scenario error may span lines) as one line: its lines joined by "; "."""
    lines = [" ".join(ln.split()) for ln in str(message).splitlines()]
    lines = [ln for ln in lines if ln]
    if not lines:
        return type(message).__name__ if isinstance(message, BaseException) else ""
    head, rest = lines[0], lines[1:]
    return head + (" " + "; ".join(rest) if rest else "")


def _fail(message, code: int = 2):
    """Print the project's error as one line and exit (2: bad input)."""
    err_console.print(f"[red]error:[/] {escape(_one_line(message))}", soft_wrap=True, highlight=False)
    raise typer.Exit(code)


def _model(robot: str):
    from .model import load

    try:
        return load(robot)
    except (ValueError, OSError) as exc:
        _fail(f"--robot: {exc}")


@robots_app.command("list")
def robots_list(
    as_json: bool = typer.Option(False, "--json", help="Print JSON (name, title, n, n_u) instead of names."),
):
    """The shipped robots, one name per line."""
    from .model import list_robots, load_description

    if as_json:
        _print_json(
            [
                {
                    "name": r,
                    "title": (d := load_description(r)).title,
                    "n": d.n,
                    "n_u": sum(1 for lk in d.links if lk.joint is not None and lk.joint.actuated),
                }
                for r in list_robots()
            ]
        )
        return
    for name in list_robots():
        print(name)


@model_app.command("info")
def model_info(
    robot: str = typer.Option("rabbit", help=ROBOT_HELP),
    rotor_inertia: bool = typer.Option(
        None, help="Add (or not) the reflected rotor inertia to the actuated joints; default: the description's."
    ),
    as_json: bool = typer.Option(
        False, "--json", help="Print the description as JSON (the TOML's content, validated)."
    ),
):
    """A robot's links (masses, lengths, inertias, CoMs), joints, points, contact, limits, and totals."""
    from .model import load

    m = _model(robot)
    if rotor_inertia is not None:
        m = load(m.description, rotor_inertia=rotor_inertia)
    d = m.description
    if as_json:
        _print_json(
            {
                **d.to_dict(),
                "n": m.n,
                "n_u": m.n_u,
                "total_mass": d.total_mass,
                "leg_length": m.leg_length,
                "digest": d.digest(),
            }
        )
        return
    from rich.table import Table

    table = Table(title=f"{d.name}: {d.title}" if d.title else d.name)
    for col in ("link", "joint", "m (kg)", "l (m)", "I (kg m^2)", "CoM (m)"):
        table.add_column(col, no_wrap=True)
    for lk in d.links:
        j = lk.joint
        jtext = "-" if j is None else j.name + ("" if j.actuated else " (passive)")
        table.add_row(
            lk.name, jtext, f"{lk.mass:g}", f"{lk.length:g}", f"{lk.inertia:g}", f"({lk.com[0]:g}, {lk.com[1]:g})"
        )
    console.print(table)
    children = {}
    for lk in d.links:
        children.setdefault(lk.parent, []).append(lk.name)

    def chains(name):
        kids = children.get(name, [])
        return [[name]] if not kids else [[name] + c for k in kids for c in chains(k)]

    rotors = {
        (j.rotor_inertia, j.gear_ratio)
        for j in (lk.joint for lk in d.links)
        if j is not None and j.actuated and j.rotor_inertia
    }
    rotor_text = "; ".join(f"{r:g} kg m^2 x gear {g:g}^2 = {r * g * g:.3g} kg m^2" for r, g in sorted(rotors)) or "none"
    limit = d.actuators.torque_limit
    fields = [
        (
            "links",
            "; ".join(" -> ".join(c) for c in chains(d.links[0].name))
            + " (m: mass, l: length, I: inertia about the CoM, CoM in the link's frame)",
        ),
        ("coordinates", f"{', '.join(m.coordinate_labels)} (n = {m.n}, n_u = {m.n_u})"),
        ("total mass", f"{d.total_mass:g} kg;  leg length {m.leg_length:g} m;  gravity {d.gravity:g} m/s^2"),
        ("rotor inertia", f"{rotor_text} ({'added to' if d.rotor_inertia else 'not added to'} the actuated joints)"),
        ("points", ", ".join(m.point_names)),
        ("falls", f"when {', '.join(m.fall_points) or 'nothing'} touches the ground"),
        (
            "contact",
            f"ground friction coefficient {d.contact.friction_coefficient:g}; swing-foot scuffing {d.contact.scuffing}",
        ),
        ("actuators", f"torque limit {f'{limit:g} N m' if limit is not None else 'none given'}"),
    ]
    if d.source:
        fields.append(("source", d.source))
    _print_fields(fields)


def _print_fields(fields: list[tuple[str, str]], label_width: int = 16) -> None:
    """``label  text`` lines, the text wrapped under itself within the console's width (at most 100 columns)."""
    import textwrap

    width = max(40, min(console.width, 100))
    for label, text in fields:
        lines = textwrap.wrap(
            text,
            width=width,
            initial_indent=f"{label:<{label_width}}",
            subsequent_indent=" " * label_width,
            break_on_hyphens=False,
        )
        for line in lines:
            console.print(escape(line), highlight=False, soft_wrap=True)


def _load_gait(source: str | None, robot: str | None = None):
    """A gait: a shipped name or a gait JSON file; without one, the robot's shipped gait (RABBIT's by default)."""
    from .gait import Gait, load, shipped_gaits

    if source is None:
        name = _model(robot).description.name if robot else "rabbit"
        if name not in shipped_gaits():
            _fail(f"robot {robot!r} has no shipped gait (shipped: {shipped_gaits()}); give a gait JSON file")
        return load(name)
    p = Path(source)
    if p.is_dir():
        _fail(f"{p} is a folder, not a gait file (a shipped gait name {shipped_gaits()} or a gait JSON file)")
    if p.suffix == ".json" or p.exists():
        if not p.exists():
            _fail(f"gait file {p} does not exist")
        try:
            return Gait.load(p)
        except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
            _fail(f"{p} is not a gait file: {type(exc).__name__}: {exc}")
    if source not in shipped_gaits():
        _fail(f"no shipped gait named {source!r}; shipped: {shipped_gaits()} (or give a gait JSON file)")
    return load(source)


def _check_output(path: Path, suffix: str) -> Path:
    """An output file path checked before any work: the suffix, a writable folder, not a folder itself."""
    if path.is_dir():
        _fail(f"--out {path} is a folder; give a file name ending in {suffix}")
    if path.suffix.lower() != suffix:
        _fail(f"--out {path} must end in {suffix}")
    problem = _unwritable(path.parent)
    if problem:
        _fail(f"--out {path}: {problem}")
    return path


def _unwritable(folder: Path) -> str | None:
    """Why files cannot be written in ``folder`` (created later if missing), or None."""
    import os

    p = folder.absolute()
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        return f"{p} is a file, not a folder"
    if not os.access(p, os.W_OK | os.X_OK):
        return f"{p} is not writable"
    return None


FORCE_HELP = "Replace existing output files (without it, the command stops before any work if an output exists)."


class _Claim:
    """The output files of one command: refused if they exist (unless ``force``), locked while it runs.

    * An existing output stops the command before any work (exit 2) unless
      ``force``: nothing is replaced without being asked.
    * A lock file ``.<first output>.lock`` (this process's pid, created with
      ``O_EXCL``) beside the outputs: a second command writing the same files
      at the same time stops (exit 2); a lock whose process is gone is taken over.
    * If the command fails or is interrupted, the outputs it wrote or replaced
      are removed, and so are the folders it created (if left empty): nothing
      partial is left.
    """

    def __init__(self, paths, force: bool, option: str = "--out"):
        self.paths = [Path(p) for p in paths]
        self.force = force
        self.option = option
        self.created: list[Path] = []
        self.lock: Path | None = None
        self.before: dict[Path, tuple | None] = {}

    def __enter__(self):
        import os

        _refuse_existing(self.paths, self.force, self.option)
        folder = self.paths[0].parent
        missing = []
        p = folder.absolute()
        while not p.exists():
            missing.append(p)
            p = p.parent
        folder.mkdir(parents=True, exist_ok=True)
        self.created = missing  # deepest first
        self.before = {p: _stat_key(p) for p in self.paths}
        self.lock = folder / f".{self.paths[0].name}.lock"
        for _ in range(2):
            try:
                fd = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = _lock_pid(self.lock)
                from ._io import pid_alive

                if pid and pid != os.getpid() and pid_alive(pid):
                    self.lock = None
                    self._cleanup_folders()
                    _fail(
                        f"{self.option}: another hinfwalk process (pid {pid}) is writing {self.paths[0]}; "
                        f"wait for it to finish or choose another {self.option}"
                    )
                try:  # its process is gone: a stale lock
                    self.lock.unlink()
                except FileNotFoundError:
                    pass
                continue
            with os.fdopen(fd, "w") as fh:
                fh.write(f"{os.getpid()}\n")
            return self
        self.lock = None
        _fail(f"{self.option}: cannot lock {folder} for {self.paths[0].name}")

    def __exit__(self, exc_type, exc, tb):
        failed = exc_type is not None and not (issubclass(exc_type, typer.Exit) and getattr(exc, "exit_code", 1) == 0)
        if failed:
            for p in self.paths:
                if _stat_key(p) != self.before.get(p):
                    try:
                        p.unlink()
                    except OSError:
                        pass
        if self.lock is not None:
            try:
                self.lock.unlink()
            except OSError:
                pass
        if failed:
            self._cleanup_folders()
        return False

    def _cleanup_folders(self):
        for d in self.created:
            try:
                d.rmdir()
            except OSError:
                break


def _refuse_existing(paths, force: bool, option: str = "--out") -> None:
    """Stop (exit 2) if one of ``paths`` exists and ``force`` is not given: the rule against silent overwrites."""
    existing = [Path(p) for p in paths if Path(p).exists() or Path(p).is_symlink()]
    if existing and not force:
        more = f" (and {len(existing) - 1} more of its files)" if len(existing) > 1 else ""
        _fail(f"{option}: {existing[0]} already exists{more}; pass --force to replace it, or choose another {option}")


def _stat_key(p: Path):
    try:
        st = p.lstat()
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def _lock_pid(path: Path) -> int:
    try:
        return int(path.read_text().strip() or 0)
    except (OSError, ValueError):
        return 0


def _check_folder(folder: Path, option: str = "--out") -> Path:
    """An output folder checked before any work."""
    if folder.exists() and not folder.is_dir():
        _fail(f"{option} {folder} is a file; give a folder")
    problem = _unwritable(folder)
    if problem:
        _fail(f"{option} {folder}: {problem}")
    return folder


@gait_app.command("optimize")
def gait_optimize(
    robot: str = typer.Option("rabbit", help=ROBOT_HELP),
    step_length: float = typer.Option(None, help="Step length (m); default: the robot's \\[gait] target, else 0.45."),
    speed: float = typer.Option(None, help="Average speed (m/s); default: the robot's target, else 0.80."),
    mu: float = typer.Option(
        None, help="Friction ratio allowed along the step (margin below the ground's); default 0.4."
    ),
    impact_mu: float = typer.Option(None, help="Bound on |F_x/F_y| of the impact impulse; default 0.45."),
    strike_window: float = typer.Option(
        None, help="Fraction of the step end where an early strike must be admissible; default 0.1."
    ),
    degree: int = typer.Option(
        None, help="Bezier degree M of the virtual constraints (alpha has M + 1 columns); default 5."
    ),
    out: Path = typer.Option(Path("gait.json"), help="Where to write the gait (JSON)."),
    verbose: bool = typer.Option(False, help="Show IPOPT's log."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Optimize a gait (IPOPT): minimal sthenic cost for a step length and speed; \
the defaults regenerate the shipped gait."""
    from .gait import GaitOptimizationError, GaitSettings, optimize_gait

    _check_output(out, ".json")
    model = _model(robot)
    try:
        settings = GaitSettings.for_model(
            model,
            step_length=step_length,
            speed=speed,
            mu=mu,
            impact_mu=impact_mu,
            strike_window=strike_window,
            degree=degree,
        )
    except (ValueError, TypeError) as exc:
        _fail(exc)
    with _Claim([out], force), console.status(f"optimizing a gait for {model.description.name} with IPOPT ..."):
        try:
            gait = optimize_gait(model, settings=settings, verbose=verbose)
        except GaitOptimizationError as exc:
            err_console.print(
                f"[red]error:[/] gait optimization failed: {escape(_one_line(exc))}", soft_wrap=True, highlight=False
            )
            raise typer.Exit(1) from None
        gait.save(out)
    _print_gait(gait)
    console.print(f"wrote {out} ({gait.meta['total_time']:.1f} s)")


def _print_gait(gait):
    m = gait.meta.get("margins") or gait.margins()
    from rich.table import Table

    table = Table(title="gait")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    rows = [
        ("period", f"{gait.period:.5f} s"),
        ("step length", f"{gait.step_length:.5f} m"),
        ("speed", f"{gait.speed:.5f} m/s"),
        ("sthenic cost", f"{gait.cost:.2f} N^2 m s / m"),
        ("theta+ / theta-", f"{gait.theta_plus:.4f} / {gait.theta_minus:.4f} rad"),
        ("theta'+ / theta'-", f"{gait.dtheta_plus:.4f} / {gait.dtheta_minus:.4f} rad/s"),
        ("delta (theta'+ / theta'-)", f"{m['delta']:.4f}"),
        (
            "delta^2 Psi (restricted Poincare map)",
            f"{m['delta2_psi']:.4f}  ({'stable' if m['delta2_psi'] < 1 else 'UNSTABLE'})",
        ),
        ("min normal force F_y", f"{m['min_normal_force']:.1f} N"),
        ("max friction ratio |F_x/F_y|", f"{m['max_friction_ratio']:.4f}"),
        ("impact impulse (F_x, F_y)", f"({m['impact_impulse'][0]:.3f}, {m['impact_impulse'][1]:.3f}) N s"),
        ("impact friction ratio", f"{m['impact_friction_ratio']:.4f}"),
        ("lift-off velocity of the new swing foot", f"{m['lift_off_velocity']:.4f} m/s"),
        ("swing-foot clearance at mid-step", f"{100 * m['min_swing_clearance_mid_step']:.2f} cm"),
        ("peak torque", f"{m['peak_torque']:.2f} N m"),
        ("min alpha_bar (virtual inertia)", f"{m['min_alpha_bar']:.3f} kg m^2"),
    ]
    if "min_knee_angle" in m:  # robots with knees
        rows.append(("min knee angle", f"{m['min_knee_angle']:.4f} rad"))
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)


GAIT_HELP = "A shipped gait name or a gait JSON file (default: the robot's shipped gait)."


@gait_app.command("info")
def gait_info(
    gait: str = typer.Argument(None, help=GAIT_HELP),
    robot: str = typer.Option(None, help=ROBOT_HELP + " Its shipped gait, when no gait is given."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Period, speed, cost and constraint margins of a gait (recomputed for the gait's stored robot; \
a file whose robot does not match its digest is refused)."""
    g = _load_gait(gait, robot)
    if as_json:
        _print_json(
            {
                "robot": g.model.description.name,
                "period": g.period,
                "step_length": g.step_length,
                "speed": g.speed,
                "cost": g.cost,
                "theta_plus": g.theta_plus,
                "theta_minus": g.theta_minus,
                "dtheta_plus": g.dtheta_plus,
                "dtheta_minus": g.dtheta_minus,
                "alpha": g.alpha,
                "margins": g.meta.get("margins") or g.margins(),
            }
        )
        return
    _print_gait(g)


@gait_app.command("plot")
def gait_plot(
    gait: str = typer.Argument(None, help=GAIT_HELP),
    robot: str = typer.Option(None, help=ROBOT_HELP + " Its shipped gait, when no gait is given."),
    out: Path = typer.Option(Path("out/gait.png"), help="PNG file to write (its folder is created)."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Virtual constraints, theta'*(theta), torques, ground forces and stick figures of one step."""
    _check_output(out, ".png")
    g = _load_gait(gait, robot)
    with _Claim([out], force):
        g.plot(out)
    console.print(f"wrote {out}")


@scen_app.command("list")
def scenarios_list(
    robot: str = typer.Option(None, help="Only the scenarios of this robot."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """The shipped scenarios (use their names with `hinfwalk simulate`)."""
    from .experiments.schema import list_scenarios

    scenarios = [sc for sc in list_scenarios() if robot is None or sc.robot == robot]
    if not scenarios:
        _fail(f"no shipped scenario for robot {robot!r}")
    if as_json:
        _print_json(
            [
                {
                    "name": sc.name,
                    "robot": sc.robot,
                    "steps": sc.steps,
                    "controller": sc.controller.type,
                    "paper": sc.paper,
                    "title": sc.title,
                    "claim": sc.claim,
                }
                for sc in scenarios
            ]
        )
        return
    # the name is what users type: never cut; one line per scenario, its paper section and title below
    width = max(len(sc.name) for sc in scenarios)
    for sc in scenarios:
        console.print(
            f"[bold]{sc.name:<{width}}[/]  {sc.robot:<14} {sc.steps:>3} steps  {sc.controller.type}",
            soft_wrap=True,
            highlight=False,
        )
        about = " - ".join(x for x in (sc.paper, sc.title) if x)
        if about:
            console.print("    " + escape(about), highlight=False)


@scen_app.command("show")
def scenarios_show(name: str = typer.Argument(..., help="A shipped scenario's name.")):
    """Print a shipped scenario's TOML file (a template for your own)."""
    from importlib import resources

    from .experiments.schema import list_scenarios

    names = [sc.name for sc in list_scenarios()]
    if name not in names:
        _fail(f"no shipped scenario named {name!r}; shipped: {', '.join(names)}")
    folder = resources.files("hinfwalk.experiments") / "scenarios"
    for f in sorted(folder.iterdir(), key=lambda x: x.name):
        if f.name.endswith(".toml"):
            text = f.read_text()
            import tomllib

            if tomllib.loads(text).get("name") == name:
                print(text, end="" if text.endswith("\n") else "\n")
                return


def _tty() -> bool:
    return console.is_terminal


def run_stem(name: str, engine: str) -> str:
    """The file stem of a run: the scenario's name, with ``_mujoco`` for the MuJoCo engine
    (the engines' runs sit side by side).
    """
    return name if engine == "rigid" else f"{name}_{engine}"


@app.command("simulate")
def simulate_cmd(
    scenario: str = typer.Argument(..., help="A scenario TOML file, or the name of a shipped scenario."),
    out: Path = typer.Option(
        Path("out/runs"), help="Folder for the result: <name>.npz, .json, .metrics.json (<name>_mujoco.* on MuJoCo)."
    ),
    engine: str = typer.Option(
        None, help="Simulator: rigid (hinfwalk's) or mujoco (soft contact); default the scenario's."
    ),
    robot: str = typer.Option(
        None, help=ROBOT_HELP + " Replaces the scenario's robot (and its gait by the robot's shipped gait)."
    ),
    steps: int = typer.Option(None, help="Replaces the scenario's number of steps."),
    seed: int = typer.Option(None, help="Replaces the scenario's noise seed."),
    as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Run one scenario and write its result and metrics (an existing result of the same name and engine is kept \
unless --force)."""
    import numpy as np

    from .experiments.runner import run_scenario
    from .experiments.schema import ScenarioError, load_scenario, scenario_from_dict

    _check_folder(out)
    try:
        sc = load_scenario(scenario)
        changes = {}
        if engine is not None:
            if engine not in ("rigid", "mujoco"):
                raise ScenarioError(f"--engine must be 'rigid' or 'mujoco'; got {engine!r}")
            changes["engine"] = engine
        if robot is not None:
            changes.update(robot=robot, gait=None)
        if steps is not None:
            changes["steps"] = steps
        if seed is not None:
            changes["seed"] = seed
        if changes:
            sc = scenario_from_dict(
                {**sc.model_dump(), **changes},
                f"{scenario} with " + ", ".join(f"--{k} {v}" for k, v in changes.items() if v is not None),
            )
    except (ScenarioError, ValueError, OSError) as exc:
        _fail(exc)
    for warning in _scenario_warnings(sc):
        err_console.print(f"[yellow]warning:[/] {escape(warning)}", soft_wrap=True, highlight=False)
    stem = run_stem(sc.name, sc.engine)
    files = [out / f"{stem}{x}" for x in (".npz", ".json", ".metrics.json")]
    with _Claim(files, force):
        with console.status(f"running {sc.name} ({sc.steps} steps) ...") as status:

            def progress(t, step):
                status.update(f"running {sc.name}: step {step}/{sc.steps}, t = {t:.2f} s simulated")

            try:
                run = run_scenario(sc, progress=progress)
            except (
                ValueError,
                ArithmeticError,
            ) as exc:  # a synthesis that the values make impossible, named by the library
                _fail(exc)
        run.save(out, stem=stem)
    m = run.metrics
    if as_json:
        _print_json(
            {
                "scenario": sc.name,
                "robot": sc.robot,
                "engine": sc.engine,
                "files": [str(f) for f in files],
                "metrics": m,
            }
        )
        return
    for line in _run_summary(sc, m, run.result.meta):
        console.print(escape(line), soft_wrap=True, highlight=False)
    limit = sc.robot_description().actuators.torque_limit
    peak = float(np.abs(run.result.torque).max()) if run.result.torque.size else 0.0
    if limit is not None and peak > limit + 1e-9:
        err_console.print(
            f"[yellow]warning:[/] the run's peak torque {peak:.0f} N m exceeds "
            f"{sc.robot}'s motor limit {limit:g} N m (controller.torque_limit caps it)",
            soft_wrap=True,
            highlight=False,
        )
    console.print(f"wrote {out}/{stem}.npz, .json, .metrics.json", soft_wrap=True, highlight=False)


def _num(v, fmt: str = ".3g") -> str:
    return "-" if v is None else format(v, fmt)


def _run_summary(sc, m: dict, meta: dict | None = None) -> list[str]:
    """The lines `simulate` prints (each <= 100 characters but a fall's reason): the verdict, the Poincare deviation,
    the stance force.
    """
    meta = meta or {}
    head = f"{sc.name} ({sc.robot}, {sc.engine}): "
    if m["status"] == "fall":
        verdict = f"FELL in step {m['steps'] + 1} of {sc.steps}, at t = {m['end_time']:.2f} s"
    elif m["status"] == "completed":
        verdict = f"walked {m['steps']} steps in {m['end_time']:.2f} s"
    else:
        verdict = f"{m['status']} after {m['steps']} steps, t = {m['end_time']:.2f} s"
    lines = [head + verdict]
    if m.get("fall_reason"):
        lines.append(f"  fall: {m['fall_reason']}")
    dev, last = m.get("max_poincare_deviation"), m.get("final_poincare_deviation")
    if dev is None:
        lines.append("  Poincare section: no crossing after the first impact")
    else:
        lines.append(
            f"  Poincare section: max |dtheta| {dev:.4g} rad/s after the first impact"
            + (f", last {last:.4g}" if last is not None else "")
        )
    ratio, unloaded = m.get("max_friction_ratio"), m.get("unloaded_samples") or 0
    fmin = m.get("min_normal_force")
    line = f"  stance foot: min F_y {(fmin or 0.0) + 0.0:.1f} N, max |F_x/F_y| {_num(ratio, '.3f')}"
    if unloaded:
        line += f" where F_y >= {m.get('load_threshold', 0):.0f} N (below in {unloaded} samples)"
    lines.append(line)
    mu = meta.get("friction_coefficient")
    if sc.engine == "mujoco" and ratio is not None and mu and ratio >= mu - 1e-3:
        slip = meta.get("stance_slip_mm")
        lines.append(
            f"  |F_x/F_y| reached MuJoCo's friction cone (mu {mu:g}): the stance foot slid"
            + (f", {slip:.2f} mm at most" if slip is not None else "")
        )
    return lines


def _scenario_warnings(sc) -> list[str]:
    """Settings that pass validation but will not act as written (stated before the run)."""
    from .experiments.runner import scenario_gait

    out = []
    d = sc.disturbances
    try:
        period = scenario_gait(sc).period
    except (ValueError, OSError):
        return out
    expected_end = sc.steps * period
    if any(d.push) and d.push_time > 1.5 * expected_end:
        out.append(
            f"disturbances.push_time = {d.push_time:g} s is after the run's expected end (about "
            f"{sc.steps} steps x {period:.2f} s = {expected_end:.1f} s): the push will not happen"
        )
    if len(sc.terrain.slopes_deg) > sc.steps and not sc.terrain.repeat:
        out.append(
            f"terrain.slopes_deg has {len(sc.terrain.slopes_deg)} entries for "
            f"{sc.steps} steps: the ones after step {sc.steps} are never walked"
        )
    return out


@app.command("animate")
def animate_cmd(
    result: Path = typer.Argument(..., help="A saved run (<name>.npz with its .json)."),
    out: Path = typer.Option(None, help="GIF to write (default: next to the result)."),
    fps: float = typer.Option(30.0, help="Frames per second, in (0, 100]."),
    robot: str = typer.Option(None, help=ROBOT_HELP + " Default: the robot the run names."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Animate a saved run as a GIF."""
    from ._io import result_stem
    from .report.animate import animate
    from .sim import SimResult

    if not (0 < fps <= 100):
        _fail(f"--fps must be in (0, 100]; got {fps:g}")
    stem = result_stem(result)
    if not stem.with_suffix(".npz").is_file() or not stem.with_suffix(".json").is_file():
        _fail(f"no saved run at {stem}.npz (with {stem.name}.json beside it)")
    target = _check_output(out if out is not None else stem.with_suffix(".gif"), ".gif")
    try:
        res = SimResult.load(stem)
    except Exception as exc:  # a truncated or foreign file: say so in one line, whatever NumPy raised
        _fail(f"{stem}.npz is not a saved run ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})")
    model = _model(robot if robot is not None else res.meta.get("robot", "rabbit"))
    if model.n != res.n:
        _fail(f"the run has {res.n} coordinates, robot {model.description.name!r} {model.n}: pass --robot")
    with _Claim([target], force), console.status("rendering ..."):
        path = animate(res, model, target, fps=fps)
    console.print(f"wrote {path}")


def _load_run(result: Path):
    from ._io import result_stem
    from .sim import SimResult

    stem = result_stem(result)
    if not stem.with_suffix(".npz").is_file() or not stem.with_suffix(".json").is_file():
        _fail(f"no saved run at {stem}.npz (with {stem.name}.json beside it)")
    try:
        return stem, SimResult.load(stem)
    except Exception as exc:  # a truncated or foreign file: one line, whatever NumPy raised
        _fail(f"{stem}.npz is not a saved run ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})")


@app.command("export")
def export_cmd(
    result: Path = typer.Argument(..., help="A saved run (<name>.npz with its .json)."),
    format: str = typer.Option("csv", "--format", help="csv or parquet."),
    out: Path = typer.Option(None, help="File to write (default: next to the run, .csv or .parquet)."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """A run's samples as a table (one row per sample: t, step, theta, q, dq, torques, ground force), \
with units and the run's metadata."""
    if format not in ("csv", "parquet"):
        _fail(f"--format must be 'csv' or 'parquet'; got {format!r}")
    stem, res = _load_run(result)
    target = _check_output(out if out is not None else stem.with_suffix(f".{format}"), f".{format}")
    with _Claim([target], force):
        res.write_table(target, format)
    console.print(
        f"wrote {target} ({len(res.t)} rows, {len(res.to_table())} columns; "
        f"units and metadata in the {'header comments' if format == 'csv' else 'schema'})",
        soft_wrap=True,
        highlight=False,
    )


@app.command("plot")
def plot_cmd(
    result: Path = typer.Argument(..., help="A saved run (<name>.npz with its .json)."),
    out: Path = typer.Option(None, help="PNG to write (default: next to the run)."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Figure of a run: phase plane, Poincaré map, joints, torques, ground forces."""
    stem, res = _load_run(result)
    target = _check_output(out if out is not None else stem.with_suffix(".png"), ".png")
    with _Claim([target], force):
        res.plot(target)
    console.print(f"wrote {target}")


@control_app.command("list")
def control_list():
    """The registered controller types (the names of a scenario's \\[controller] type)."""
    from rich.table import Table

    from .control.registry import CONTROLLERS

    table = Table(title="controllers")
    table.add_column("type", no_wrap=True)
    table.add_column("measures", no_wrap=True)
    table.add_column("synthesis", no_wrap=True)
    table.add_column("summary", overflow="fold")
    for e in CONTROLLERS.values():
        table.add_row(e.name, "q, q'" if e.measures_velocities else "q", e.synthesis or "-", escape(e.summary))
    console.print(table)


@control_app.command("gains")
def control_gains(
    robot: str = typer.Option("rabbit", help=ROBOT_HELP + " Its shipped gait is used."),
    controller: str = typer.Option(
        "hinf_output_feedback",
        help="hinf_output_feedback (K, L, P of (16), (17)) or hinf_state_feedback (K of Theorem 3).",
    ),
    variant: str = typer.Option("paper", help="paper or robust (the synthesis weights)."),
    out: Path = typer.Option(
        None, help="Folder for gains.npz (the tables over the step) and gains.png; default: print the PD averages only."
    ),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """The H-infinity gains over a step (with --out: saved and plotted) and the PD + Luenberger averages (91), (92)."""
    from .control.config import VARIANT_NAMES, controller_config
    from .control.output_feedback import pd_luenberger_gains
    from .control.synthesis import Syntheses

    if controller not in ("hinf_output_feedback", "hinf_state_feedback"):
        _fail(
            "--controller must be hinf_output_feedback or hinf_state_feedback (the Riccati designs); "
            f"got {controller!r}"
        )
    if variant not in VARIANT_NAMES:
        _fail(f"--variant must be one of {', '.join(VARIANT_NAMES)}; got {variant!r}")
    if out is not None:
        _check_folder(out)
        _refuse_existing([out / "gains.npz", out / "gains.png"], force)  # before the synthesis
    g = _load_gait(None, robot)
    cfg = controller_config(controller, g, variant)
    syn = Syntheses(g)
    with console.status("synthesizing (state feedback, then output feedback) ..."):
        if controller == "hinf_state_feedback":
            sf = syn.state_feedback(cfg)
            tables = {"t": sf.gain_t, "K": sf.gain, "P": np.array([sf.riccati.P_at(tk) for tk in sf.gain_t])}
            d = None
        else:
            d = syn.output_feedback(cfg)
            t, P, L, K = d.tables()
            tables = {"t": t, "K": K, "L": L, "P": P}
    if out is not None:
        from ._io import atomic_save_npz

        with _Claim([out / "gains.npz", out / "gains.png"], force):
            atomic_save_npz(out / "gains.npz", **tables)
            _plot_gains(
                tables,
                out / "gains.png",
                f"{g.model.description.name}, {controller} ({variant}): gains over one step",
                g.model,
            )
        console.print(f"wrote {out}/gains.npz and {out}/gains.png", soft_wrap=True, highlight=False)
        console.print(
            "  " + ", ".join(f"{k} {np.shape(v)}" for k, v in tables.items()), soft_wrap=True, highlight=False
        )
    if d is None:
        return
    gains = pd_luenberger_gains(d)
    n = g.model.n
    state = [f"q{i + 1}" for i in range(n)] + [f"dq{i + 1}" for i in range(n)]
    torques = list(g.model.torque_labels)
    rows = {"K_perp": torques, "K": torques, "L": state}
    for k in ("K_perp", "K", "L"):
        M = np.asarray(gains[k])
        if M.shape[1] == 2 * n:
            cols = state
        elif k == "K_perp":
            cols = [f"x_perp{j + 1}" for j in range(M.shape[1])]  # the transverse coordinates
        else:
            cols = [f"y{j + 1}" for j in range(M.shape[1])]  # the measured positions
        console.print(f"[bold]{k}[/] {M.shape}:", highlight=False)
        for line in _matrix_lines(
            M, rows[k] if len(rows[k]) == M.shape[0] else [f"row {i + 1}" for i in range(M.shape[0])], cols
        ):
            console.print(line, highlight=False, soft_wrap=True)
    console.print(
        "conditions: " + ", ".join(f"{k} {'ok' if v['ok'] else 'FAILS'}" for k, v in d.conditions.items()),
        soft_wrap=True,
        highlight=False,
    )


def _matrix_lines(M, row_labels: list[str], col_labels: list[str], width: int = 80) -> list[str]:
    """A matrix as lines of at most ``width`` characters: labelled rows, the columns in blocks that fit."""
    label_w = max(len(r) for r in row_labels) + 2
    cell = 10
    per_block = max(1, (width - label_w) // cell)
    out = []
    for c0 in range(0, M.shape[1], per_block):
        cs = range(c0, min(M.shape[1], c0 + per_block))
        out.append(" " * label_w + "".join(f"{col_labels[j]:>{cell}}" for j in cs))
        for i, r in enumerate(row_labels):
            out.append(f"{r:<{label_w}}" + "".join(f"{M[i, j]:>{cell}.4g}" for j in cs))
    return out


def _plot_gains(tables: dict, path: Path, title: str, model=None) -> None:
    """Norms of each gain row over the step, and the eigenvalues of P (log scale); a Figure on an Agg canvas
    (no pyplot).
    """
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ._io import atomic_output

    t = np.asarray(tables["t"])
    keys = [k for k in ("K", "L") if k in tables]
    fig = Figure(figsize=(5.5 * (len(keys) + 1), 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(keys) + 1)
    n = np.asarray(tables["P"]).shape[-1] // 2
    state = [f"q{i + 1}" for i in range(n)] + [f"dq{i + 1}" for i in range(n)]
    torques = list(getattr(model, "torque_labels", ())) if model is not None else []
    for ax, k in zip(axes, keys):
        G = np.asarray(tables[k])
        for i in range(G.shape[1]):
            if k == "K":
                name = torques[i] if i < len(torques) else f"tau{i + 1}"
            else:
                name = state[i] if i < len(state) else f"row {i + 1}"
            ax.semilogy(t, np.maximum(np.linalg.norm(G[:, i, :], axis=-1), 1e-12), lw=1.0, label=name)
        if k == "K":
            ax.set_title("state-feedback gain K(t) = B2^T P: one row per torque")
            ax.set_ylabel("row norm |K_i| (N m per rad, N m s per rad)")
        else:
            ax.set_title("observer gain L(t): one row per estimated state")
            ax.set_ylabel("row norm |L_i| (1/s for q, 1/s^2 for dq)")
        ax.set_xlabel("t since the impact (s)")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax = axes[-1]
    ax.semilogy(t, np.maximum(np.linalg.eigvalsh(np.asarray(tables["P"])), 1e-12), lw=0.8)
    ax.set_title("eigenvalues of the Riccati solution P(t)")
    ax.set_ylabel("eigenvalue of P(t) (mixed units of the error state)")
    ax.set_xlabel("t since the impact (s)")
    fig.suptitle(title, fontsize=10)
    with atomic_output(path, suffix=".tmp.png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")


@control_app.command("export")
def control_export(
    out: Path = typer.Option(
        ..., help="Folder for the C library: <name>.h, <name>.c, <name>_selftest.c, Makefile, README.md, <name>.json."
    ),
    controller: str = typer.Option(
        None,
        help="A registered controller type (hinfwalk control list); default hinf_output_feedback, or the scenario's.",
    ),
    variant: str = typer.Option(None, help="paper or robust; default robust, or the scenario's."),
    robot: str = typer.Option(None, help=ROBOT_HELP + " Its shipped gait is used; default rabbit."),
    scenario: str = typer.Option(
        None, help="A scenario (a shipped name or a TOML file): its robot, gait, controller settings and sample time."
    ),
    name: str = typer.Option(
        None, help="C prefix of every symbol; default <robot>_<type>_<variant> (<scenario>_<type> with --scenario)."
    ),
    sample_time: float = typer.Option(
        None, help="Default sample time (s), in (0, 0.1]; default the scenario's, else 0.001."
    ),
    check: bool = typer.Option(
        True, "--check/--no-check", help="Compile with the system C compiler and run the library's self-test."
    ),
):
    """Export a controller design as a self-contained C99 library (header, source, Makefile, README)."""
    from .deploy import ExportError, export

    _check_folder(out)
    try:
        with console.status("building the controller and generating C ..."):
            exported = export(
                controller, variant, robot=robot, scenario=scenario, out=out, name=name, sample_time=sample_time
            )
    except ExportError as exc:
        _fail(exc)
    m = exported.manifest
    console.print(
        f"wrote {out}/{exported.name}.h, .c, _selftest.c, .json, Makefile, README.md: {m['controller']} "
        f"({m['variant']}) on {m['robot']}, y {m['n_y']}, torque {m['n_u']}, state {m['n_z']}, {m['table_values']} "
        f"table values (checksum {m['table_checksum']})",
        soft_wrap=True,
    )
    if check:
        _export_selftest(exported)


def _export_selftest(exported) -> None:
    """Compile an export with the system C compiler and run its self-test (exit 1 if it fails)."""
    from .deploy import ExportedLibrary, ExportError

    try:
        with console.status("compiling with the system C compiler ..."):
            lib = ExportedLibrary.build(exported)
    except ExportError as exc:
        _fail(exc, code=1)
    status = lib.selftest()
    if status != 0:
        _fail(f"{exported.name}_selftest: {lib.status_name(status)}", code=1)
    console.print(
        f"compiled and self-tested: {lib.status_name(status)} (state {lib.state_size} bytes); "
        f"build it yourself with `make -C {exported.folder} check`"
    )


@app.command("reproduce")
def reproduce_cmd(
    out: Path = typer.Option(Path("out/paper"), help="Output folder."),
    force: bool = typer.Option(False, help="Recompute runs even if saved ones match."),
    workers: int = typer.Option(
        None, help="Processes of the local pool or Dask cluster (>= 1; default 2 for the pool, 1: no pool)."
    ),
    animations: bool = typer.Option(True, help="Write the GIF animations."),
    scheduler: str = typer.Option(
        None,
        "--scheduler",
        help="Run the tasks on Dask: a scheduler's address (default: $DASK_SCHEDULER_ADDRESS), or 'local' for an "
        "embedded cluster; neither: a local process pool.",
    ),
):
    """Synthesis, every scenario of section 5.4, figures, animations, summary.json and report.md."""
    import time

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from .experiments.reproduce import reproduce
    from .experiments.tasks import ExecutorError

    if workers is not None and workers < 1:
        _fail(f"--workers must be >= 1; got {workers}")
    _check_folder(out)
    t0 = time.perf_counter()

    def run(report):
        try:
            return reproduce(
                out, force=force, workers=workers, animations=animations, progress=report, scheduler=scheduler
            )
        except ExecutorError as exc:  # an unreachable scheduler, workers on other code: found before any work
            _fail(str(exc))

    if _tty():
        with Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.completed}/{task.total}"),
            TimeElapsedColumn(),
            console=console,
        ) as prog:
            tasks = {}

            def report(stage, done, total, event):
                if stage not in tasks:
                    tasks[stage] = prog.add_task(stage, total=max(total, 1))
                prog.update(tasks[stage], completed=done if total else 1, total=max(total, 1))
                if event.event == "end":
                    prog.stop_task(tasks[stage])  # its timer stops at the stage's end

            summary = run(report)
    else:  # a log, not a terminal: a plain line when a stage starts and ends, and per unit (scenario, task, figure)

        def report(stage, done, total, event):
            stamp = f"[{time.perf_counter() - t0:6.0f} s] {stage}"
            if event.event == "start":
                print(f"{stamp}: start, {total} to do" + (f" ({event.detail})" if event.detail else ""), flush=True)
            elif event.event == "item":
                print(f"{stamp}: {done}/{total} {event.item or ''}".rstrip(), flush=True)
            else:
                print(f"{stamp}: done in {event.elapsed:.0f} s" + (" (reused)" if event.cached else ""), flush=True)

        summary = run(report)
    sc = summary["scenarios"]
    from rich.table import Table

    table = Table(title="scenarios (robust configuration, unilateral contact; report.md has the others)")
    table.add_column("scenario", no_wrap=True)
    table.add_column("result", no_wrap=True)
    for col in ("max dev", "final", "10 st (s)"):
        table.add_column(col, justify="right", no_wrap=True)
    falls = []
    for name, r in sc.items():
        if name == "max_slope":
            continue
        fell = r["status"] != "completed"
        num = lambda v: f"{v:.3f}" if v is not None else "-"  # noqa: E731
        table.add_row(
            name,
            f"{'FELL' if fell else 'walked'} {r['steps']}",
            num(r["max_poincare_deviation"]),
            num(r["final_poincare_deviation"]) if not fell else "-",
            num(r["time_10_steps"] or None),
        )
        if fell:
            falls.append(f"  {name}: {r['fall_reason']}")
    console.print(table)
    if falls:
        console.print("falls:\n" + escape("\n".join(falls)), soft_wrap=True, highlight=False)
    console.print(
        "max dev / final: |theta' - theta'*| at the Poincaré section (rad/s), "
        "largest and last; 10 st: time of the first 10 steps",
        soft_wrap=True,
    )
    console.print(f"report: {out}/report.md ({time.perf_counter() - t0:.0f} s)")


@app.command("validate")
def validate_cmd(
    engine: str = typer.Option("mujoco", help="The independent engine (mujoco)."),
    out: Path = typer.Option(Path("out/validation"), help="Folder for validation.json, validation.md and the figures."),
    steps: int = typer.Option(20, help="Steps of each controller run (>= 2)."),
    variant: str = typer.Option("robust", help="Controller configuration of the controller runs: robust or paper."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Every controller from the orbit and 5 % off, the slope and persistent scenarios, \
on MuJoCo beside the rigid simulator."""
    if engine != "mujoco":
        _fail(f"--engine must be 'mujoco' (the only independent engine); got {engine!r}")
    if variant not in ("robust", "paper"):
        _fail(f"--variant must be 'robust' or 'paper'; got {variant!r}")
    if not 2 <= steps <= 500:
        _fail(f"--steps must be in [2, 500]; got {steps}")
    _check_folder(out)
    from .experiments.validate import validate

    files = [
        out / n for n in ("validation.json", "validation.md", "validation_rigid_vs_mujoco.png", "contact_stiffness.png")
    ]
    with _Claim(files, force), console.status("validating on MuJoCo ..."):
        s = validate(out, steps=steps, controller_options={"variant": variant})
    acc = s["acceptance"]
    console.print(f"wrote {out}/validation.json, validation.md and figures in {s['wall_time']:.0f} s")
    console.print(", ".join(f"{k}: {v}" for k, v in acc.items() if not isinstance(v, (dict, list))), soft_wrap=True)


@app.command("push-limit")
def push_limit_cmd(
    out: Path = typer.Option(Path("out/push_limit"), help="Folder for push_limit.json, push_limit.md and the figure."),
    workers: int = typer.Option(2, help="Processes of the local pool (>= 1; 1: no pool)."),
    resolution: float = typer.Option(0.25, help="Bisection resolution (N s), in (0, 10]."),
    steps: int = typer.Option(10, help="Steps a run must walk to survive, in [1, 100]."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """How late a position-only controller may learn of a mid-step shove: the largest forward push of HZD, \
the H-inf state and output feedback, and of the output feedback told the push from its k-th sample on.

Each finished row is kept in OUT/rows: an interrupted study, rerun into the same folder, resumes (--force
recomputes every row)."""
    if workers < 1:
        _fail(f"--workers must be >= 1; got {workers}")
    if not (0 < resolution <= 10):
        _fail(f"--resolution must be in (0, 10] N s; got {resolution:g}")
    if not 1 <= steps <= 100:
        _fail(f"--steps must be in [1, 100]; got {steps}")
    _check_folder(out)
    from .experiments.push_limit import push_limit, result_cache
    from .experiments.tasks import InlineExecutor, LocalPool

    files = [out / n for n in ("push_limit.json", "push_limit.md", "push_limit.png")]
    _refuse_existing(files, force)  # before any work
    with _Claim(files, force):
        with LocalPool(workers) if workers > 1 else InlineExecutor() as ex:
            res = push_limit(
                steps=steps,
                resolution=resolution,
                executor=ex,
                progress=lambda line: console.print(escape(line)),
                cache=result_cache(out, force=force),
            )
        res.write(out)
    console.print(res.to_markdown(), soft_wrap=True)
    console.print(f"wrote {out}/push_limit.json, push_limit.md and push_limit.png")


@app.command("demo")
def demo(
    out: Path = typer.Option(Path("out/demo"), help="Folder for the result files."),
    duration: float = typer.Option(1.0, help="Simulated time (s), in (0, 60]."),
    robot: str = typer.Option("rabbit", help=ROBOT_HELP + " Its shipped gait gives the posture."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Stance held by joint PD in the gait's mid-step posture (the ankle is passive, \
so it topples) and a passive collapse."""
    from .control import JointPD, ZeroTorque
    from .sim import SimOptions, simulate

    if not (0 < duration <= 60):
        _fail(f"--duration must be in (0, 60] s; got {duration:g}")
    _check_folder(out)
    files = [out / f"{stem}{x}" for stem in ("standing", "passive_fall") for x in (".npz", ".json")]
    _refuse_existing(files, force)  # before any work
    gait = _load_gait(None, robot)
    m = gait.model
    orb = gait.orbit()  # the mid-step posture: the swing foot off the ground (at the step's start it touches it behind)
    q0 = np.asarray(orb.q[(orb.i_plus + orb.i_minus) // 2], dtype=float)
    held = np.asarray(m.B).T @ q0  # the actuated joints' angles
    opts = SimOptions(max_step_time=duration + 1.0)
    zero = np.zeros(m.n)
    stand = simulate(m, JointPD(held, 300.0, 30.0), q0, zero, steps=1, t_max=duration, options=opts)
    fall = simulate(m, ZeroTorque(), q0, zero, steps=1, t_max=duration, options=opts)
    with _Claim(files, force):
        stand.save(out / "standing")
        fall.save(out / "passive_fall")
    for name, r in (("stance, joint PD", stand), ("passive", fall)):
        rtf = r.end_time / max(r.meta["wall_time"], 1e-9)
        console.print(
            f"[bold]{name}[/]: {r.status}{' - ' + escape(r.fall_reason) if r.fall_reason else ''}; {r.steps} "
            f"impact(s); {len(r.t)} samples, {r.meta['wall_time'] * 1e3:.1f} ms wall ({rtf:.0f}x real time)",
            soft_wrap=True,
        )
    console.print(f"results in {out}/")


#: What an interrupted command has left: the commands that resume say so; the others wrote nothing.
_RESUMING = ("reproduce", "atlas", "push-limit")


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in the chain of ``exc`` (see ``hinfwalk._io.caused_by_interrupt``)."""
    from ._io import caused_by_interrupt

    return caused_by_interrupt(exc)


def _install_sigint_handler() -> None:
    """Ctrl-C records itself (``hinfwalk._io.note_interrupt``) and raises KeyboardInterrupt, as Python's does.

    The record makes a Ctrl-C that a C extension swallows act at the next simulator chunk or output commit.
    """
    import signal

    from ._io import note_interrupt

    def on_sigint(signum, frame):
        note_interrupt()
        raise KeyboardInterrupt

    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not when the user chose to ignore it
        signal.signal(signal.SIGINT, on_sigint)


def _interrupted(argv: list[str]) -> int:
    """The one line of a Ctrl-C (exit 130): whether rerunning resumes or starts again."""
    import sys

    words = [a for a in argv if not a.startswith("-")]
    if words and words[0] in _RESUMING:
        print("interrupted; rerun the same command to resume where it stopped", file=sys.stderr)
    else:
        print("interrupted; nothing was written (rerun the command to start again)", file=sys.stderr)
    return 130


def _usage_line(exc) -> str:
    """A usage error as one line: the problem, then the command's usage and where its help is."""
    ctx = getattr(exc, "ctx", None)
    msg = " ".join(exc.format_message().split())
    if ctx is None:
        return f"error: {msg}"
    usage = " ".join(ctx.get_usage().split()).removeprefix("Usage: ")
    return f"error: {msg} (usage: {usage}; see {ctx.command_path} --help)"


def _exception_classes():
    """(exit, abort, no-args-help, usage error, click exception) classes of the installed Typer and of click.

    Typer >= 0.20 vendors click (``typer._click``) and raises its own classes;
    the standalone click is caught too, should a Typer raise those.
    """
    from typer import _click as tclick
    from typer import exceptions as texc

    exit_, abort, noargs, usage, clickexc = (
        [texc.Exit],
        [texc.Abort],
        [tclick.exceptions.NoArgsIsHelpError],
        [tclick.exceptions.UsageError],
        [tclick.exceptions.ClickException],
    )
    import sys

    # a Typer that raises click's own classes has imported click; if nothing has, nothing raises them (import: 10 ms)
    click = sys.modules.get("click")
    if click is not None:
        exit_.append(click.exceptions.Exit)
        abort.append(click.exceptions.Abort)
        usage.append(click.exceptions.UsageError)
        clickexc.append(click.exceptions.ClickException)
        if hasattr(click.exceptions, "NoArgsIsHelpError"):
            noargs.append(click.exceptions.NoArgsIsHelpError)
    return tuple(exit_), tuple(abort), tuple(noargs), tuple(usage), tuple(clickexc)


def main():  # pragma: no cover - exercised through subprocess tests
    """Console entry point: usage errors and the project's errors as one line (exit 2), Ctrl-C as one line (exit 130).

    Set ``HINFWALK_DEBUG=1`` to see the full traceback instead.
    """
    import os
    import sys

    if os.environ.get("HINFWALK_DEBUG"):
        return app()
    _install_sigint_handler()
    argv = sys.argv[1:]
    exit_, abort, noargs, usage, clickexc = _exception_classes()
    try:
        try:
            rc = app(standalone_mode=False)  # Typer returns the code of an Exit here (130 for a KeyboardInterrupt)
        except Exception as exc:
            # a Ctrl-C that lands inside a C extension's call or an import surfaces as another exception caused by
            # the KeyboardInterrupt ("DM.__array__ returned a result with an exception set", "ImportError:
            # initialization failed"): it is the interruption
            if _caused_by_interrupt(exc):
                raise KeyboardInterrupt from exc
            raise
    except exit_ as exc:
        rc = exc.exit_code
    except abort:
        sys.exit(_interrupted(argv))
    except KeyboardInterrupt:
        sys.exit(_interrupted(argv))
    except (
        noargs
    ) as exc:  # a bare command or group: its help (Typer's Rich help prints itself), the exit code of a usage error
        text = exc.format_message()
        if text.strip():
            print(text, file=sys.stderr)
        sys.exit(2)
    except usage as exc:
        print(_usage_line(exc), file=sys.stderr)
        sys.exit(2)
    except clickexc as exc:
        print(f"error: {' '.join(exc.format_message().split())}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except (ValueError, OSError, RuntimeError, ArithmeticError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"error: {msg}", file=sys.stderr)
        sys.exit(2)
    if rc == 130:
        sys.exit(_interrupted(argv))
    sys.exit(rc if isinstance(rc, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
