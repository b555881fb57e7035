"""The command line as a user runs it: subprocesses of the installed entry point."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HINFWALK = shutil.which("hinfwalk", path=str(Path(sys.executable).parent))


def run(*args, cwd=None, env=None):
    return subprocess.run([HINFWALK, *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


def test_robots_list_one_name_per_line():
    from hinfwalk.model import list_robots

    r = run("robots", "list")
    assert r.returncode == 0
    assert r.stdout.splitlines() == list_robots()
    assert {"rabbit", "three_link", "five_link_2003"} <= set(r.stdout.split())


def test_scenario_names_are_never_cut_at_80_columns():
    from hinfwalk.experiments.schema import list_scenarios

    r = run("scenarios", "list")
    assert r.returncode == 0
    words = set(r.stdout.split())
    assert all(sc.name in words for sc in list_scenarios())
    assert max(len(line) for line in r.stdout.splitlines()) <= 80


def test_model_info_of_another_robot_keeps_its_units():
    r = run("model", "info", "--robot", "three_link")
    assert r.returncode == 0, r.stderr
    assert "m (kg)" in r.stdout and "I (kg m^2)" in r.stdout and "n = 3, n_u = 2" in r.stdout


ROBOTS = Path(__file__).resolve().parents[1] / "src" / "hinfwalk" / "model" / "robots"


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    import json
    import os

    d = tmp_path_factory.mktemp("bad")
    (d / "binary.toml").write_bytes(bytes(range(256)))
    (d / "garbage.npz").write_bytes(b"not a zip file at all")
    (d / "garbage.json").write_text("{}")
    (d / "truncated.toml").write_text('name = "x"\n[controller\n')
    (d / "unknown_gait.toml").write_text('name = "x"\ngait = "no_such_gait"\n')
    (d / "missing_gait.toml").write_text('name = "x"\ngait = "missing.json"\n')
    (d / "nan_force.toml").write_text('name = "x"\n[disturbances]\nhip_force = [nan, 0.0]\n')
    (d / "inf_gamma.toml").write_text('name = "x"\n[controller]\ngamma = inf\n')
    (d / "huge_gamma.toml").write_text('name = "x"\n[controller]\ngamma = 1e300\n')
    (d / "huge_rho.toml").write_text('name = "x"\n[controller]\nrho = [1e7, 1e7, 1e7]\n')
    (d / "negative_rho.toml").write_text('name = "x"\n[controller]\nrho = [1.0, -200.0, 3.0]\n')
    (d / "imu_with_velocities.toml").write_text('name = "x"\n[controller]\ntype = "hzd"\n[sensor]\ntype = "imu"\n')
    (d / "wrong_robot_gait.toml").write_text('name = "x"\nrobot = "three_link"\ngait = "rabbit"\n')
    (d / "unknown_controller.toml").write_text('name = "x"\n[controller]\ntype = "lqr"\n')
    (d / "unknown_key.toml").write_text('name = "x"\nstepz = 3\n')
    (d / "zero_steps.toml").write_text('name = "x"\nsteps = 0\n')
    (d / "bool_steps.toml").write_text('name = "x"\nsteps = true\n')
    (d / "long_sample.toml").write_text('name = "x"\nsample_time = 1.0\n')
    (d / "big_deviation.toml").write_text('name = "x"\n[initial]\ndeviation = 0.9\n')
    (d / "steep_slope.toml").write_text('name = "x"\n[terrain]\nslopes_deg = [45.0]\n')
    (d / "many_slopes.toml").write_text('name = "x"\n[terrain]\nslopes_deg = [' + ", ".join(["1.0"] * 20_000) + "]\n")
    (d / "negative_friction.toml").write_text(
        'name = "x"\n[disturbances]\nfriction = true\nfriction_coefficients = [0.0, -1.0, 1.0, 1.0, 1.0]\n'
    )
    (d / "negative_mu.toml").write_text('name = "x"\n[terrain]\nfriction_coefficient = -0.3\n')
    (d / "mujoco_pinned.toml").write_text('name = "x"\nengine = "mujoco"\ncontact = "pinned"\n')
    (d / "missing_robot.toml").write_text('name = "x"\nrobot = "no_robot_here.toml"\n')
    (d / "bad_name.toml").write_text('name = "has spaces"\n')
    three = (ROBOTS / "three_link.toml").read_text()
    (d / "heavy_robot.toml").write_text(three.replace("mass = 25.0", "mass = 1e300", 1))
    assert "mass = 1e300" in (d / "heavy_robot.toml").read_text()
    (d / "negative_mu_robot.toml").write_text(
        three.replace("friction_coefficient = 0.6", "friction_coefficient = -0.5", 1)
    )
    (d / "negative_joint_friction.toml").write_text(three + "\n[disturbances]\njoint_friction = [0.0, -1.0, 1.0]\n")
    (d / "unknown_robot_key.toml").write_text(
        three.replace('name = "three_link"', 'name = "three_link"\nweight = 3', 1)
    )
    urdf = (ROBOTS / "rabbit.urdf").read_text()
    (d / "truncated.urdf").write_text(urdf[: len(urdf) // 3])
    (d / "bad_parent.urdf").write_text(urdf.replace('<parent link="left_femur"/>', '<parent link="nope"/>', 1))
    (d / "not_robot.urdf").write_text('<?xml version="1.0"?>\n<model name="x"/>\n')
    from hinfwalk.gait import load

    gait = load("three_link").to_dict()
    (d / "negative_step.json").write_text(json.dumps({**gait, "step_length": -0.5}))
    (d / "nan_period.json").write_text(json.dumps({**gait, "period": "nan"}))
    (d / "rising_theta.json").write_text(json.dumps({**gait, "theta_plus": gait["theta_minus"] - 0.1}))
    (d / "a_file").write_text("")
    (d / "existing.png").write_bytes(b"an earlier figure")
    (d / "existing").mkdir()
    (d / "existing" / "undisturbed.npz").write_bytes(b"an earlier run")
    (d / "busy").mkdir()
    (d / "busy" / ".undisturbed.npz.lock").write_text(f"{os.getpid()}\n")  # this test process: alive, not the driver
    os.symlink(d / "nowhere" / "atlas", d / "dangling")
    (d / "spec_dir.toml").mkdir()
    return d


HELP = "Usage:"  # a bare command or group: its help, exit 2

BAD = {
    # usage
    "bare command": ([], HELP),
    "bare group": (["model"], HELP),
    "bare atlas": (["atlas"], HELP),
    "misspelt command": (["simulat", "undisturbed"], "No such command 'simulat'"),
    "misspelt subcommand": (["gait", "infos"], "No such command 'infos'"),
    "unknown flag": (["simulate", "undisturbed", "--bogus"], "No such option: --bogus"),
    "flag without its value": (["simulate", "undisturbed", "--steps"], "'--steps' requires an argument"),
    "simulate without a scenario": (["simulate"], "Missing argument"),
    "steps abc": (["simulate", "undisturbed", "--steps", "abc"], "Invalid value for '--steps'"),
    "seed 1.5": (["simulate", "undisturbed", "--seed", "1.5"], "Invalid value for '--seed'"),
    "extra argument": (["gait", "info", "rabbit", "three_link"], "unexpected extra argument"),
    "export without a run": (["export"], "Missing argument"),
    "scenarios show without a name": (["scenarios", "show"], "Missing argument"),
    "atlas show without a folder": (["atlas", "show"], "Missing argument"),
    "duration x": (["demo", "--duration", "x"], "Invalid value for '--duration'"),
    "flag of another command": (["robots", "list", "--robot", "rabbit"], "No such option: --robot"),
    # files
    "binary scenario": (["simulate", "{d}/binary.toml"], "UTF-8"),
    "folder as scenario": (["simulate", "{d}"], "not a file"),
    "truncated TOML": (["simulate", "{d}/truncated.toml"], "not valid TOML"),
    "unknown gait name": (["simulate", "{d}/unknown_gait.toml"], "no shipped gait named 'no_such_gait'"),
    "missing gait file": (["simulate", "{d}/missing_gait.toml"], "no gait file"),
    "missing robot file": (["simulate", "{d}/missing_robot.toml"], "no_robot_here.toml"),
    "unknown scenario key": (["simulate", "{d}/unknown_key.toml"], "stepz"),
    "scenario name with spaces": (["simulate", "{d}/bad_name.toml"], "name"),
    "unknown robot": (["model", "info", "--robot", "nope"], "unknown robot 'nope'"),
    "missing robot description": (["model", "info", "--robot", "{d}/none.toml"], "no robot description"),
    "truncated URDF": (["model", "info", "--robot", "{d}/truncated.urdf"], "not well-formed XML at line"),
    "URDF joint with an undefined parent": (
        ["model", "info", "--robot", "{d}/bad_parent.urdf"],
        "parent link 'nope' is not defined",
    ),
    "XML that is not a URDF": (["model", "info", "--robot", "{d}/not_robot.urdf"], "not <robot>"),
    "robot of 1e300 kg": (["model", "info", "--robot", "{d}/heavy_robot.toml"], "links[0].mass"),
    "robot with negative ground friction": (
        ["model", "info", "--robot", "{d}/negative_mu_robot.toml"],
        "contact.friction_coefficient",
    ),
    "robot with negative joint friction": (
        ["model", "info", "--robot", "{d}/negative_joint_friction.toml"],
        "joint_friction",
    ),
    "robot with an unknown key": (["model", "info", "--robot", "{d}/unknown_robot_key.toml"], "weight"),
    "gait with a negative step length": (["gait", "info", "{d}/negative_step.json"], "step_length must be > 0"),
    "gait with a NaN period": (["gait", "info", "{d}/nan_period.json"], "period must be finite"),
    "gait with theta rising": (["gait", "info", "{d}/rising_theta.json"], "theta_plus"),
    "gait file of another kind": (["gait", "info", "{d}/garbage.json"], "missing the fields"),
    "gait info of a folder": (["gait", "info", "{d}"], "is a folder"),
    "garbage npz": (["animate", "{d}/garbage.npz"], "is not a saved run"),
    "missing npz": (["animate", "{d}/missing.npz"], "no saved run"),
    "plot of a missing run": (["plot", "{d}/missing.npz"], "no saved run"),
    "export of a missing run": (["export", "{d}/missing.npz"], "no saved run"),
    "atlas spec that is a folder": (["atlas", "{d}/spec_dir.toml", "--out", "{d}/atlas"], "is a folder"),
    "unknown atlas spec": (["atlas", "nope", "--out", "{d}/atlas"], "no atlas spec named 'nope'"),
    "atlas show of a folder without results": (["atlas", "show", "{d}"], "max_magnitude.parquet"),
    # values
    "NaN hip force": (["simulate", "{d}/nan_force.toml"], "hip_force"),
    "infinite gamma": (["simulate", "{d}/inf_gamma.toml"], "gamma"),
    "gamma 1e300": (["simulate", "{d}/huge_gamma.toml"], "controller.gamma"),
    "rho 1e7": (["simulate", "{d}/huge_rho.toml"], "controller.rho"),
    "negative rho": (["simulate", "{d}/negative_rho.toml"], "controller.rho"),
    "IMU with a velocity controller": (["simulate", "{d}/imu_with_velocities.toml"], "positions only"),
    "gait of another robot": (["simulate", "{d}/wrong_robot_gait.toml"], "designed for robot 'rabbit'"),
    "unknown controller": (["simulate", "{d}/unknown_controller.toml"], "controller.type must be one of"),
    "zero steps": (["simulate", "{d}/zero_steps.toml"], "steps"),
    "steps = true": (["simulate", "{d}/bool_steps.toml"], "steps"),
    "sample time 1 s": (["simulate", "{d}/long_sample.toml"], "sample_time must be in [1e-4, 0.1] s"),
    "deviation 0.9": (["simulate", "{d}/big_deviation.toml"], "initial.deviation"),
    "slope 45 deg": (["simulate", "{d}/steep_slope.toml"], "slopes_deg[0]"),
    "20000 slopes": (["simulate", "{d}/many_slopes.toml"], "slopes_deg has 20000 entries"),
    "negative joint friction coefficients": (["simulate", "{d}/negative_friction.toml"], "friction_coefficients"),
    "negative ground mu": (["simulate", "{d}/negative_mu.toml"], "terrain.friction_coefficient"),
    "MuJoCo with pinned contact": (["simulate", "{d}/mujoco_pinned.toml"], "engine = 'mujoco'"),
    "engine bullet": (
        ["simulate", "undisturbed", "--engine", "bullet", "--out", "{d}/runs"],
        "--engine must be 'rigid' or 'mujoco'",
    ),
    "steps 0 on the command line": (["simulate", "undisturbed", "--steps", "0", "--out", "{d}/runs"], "steps"),
    "fps 0": (["animate", "{d}/garbage.npz", "--fps", "0"], "--fps"),
    "negative duration": (["demo", "--duration", "-1"], "--duration"),
    "workers 0": (["reproduce", "--workers", "0", "--out", "{d}/r"], "--workers"),
    "reproduce on no scheduler": (["reproduce", "--scheduler", "nowhere", "--out", "{d}/r"], "scheduler: 'nowhere'"),
    "reproduce workers on a scheduler": (
        ["reproduce", "--scheduler", "tcp://127.0.0.1:9", "--workers", "2", "--out", "{d}/r"],
        "workers: applies to the local pool or cluster only",
    ),
    "gait optimize bad speed": (["gait", "optimize", "--speed", "-1", "--out", "{d}/g.json"], "speed"),
    "gait optimize degree 2": (["gait", "optimize", "--degree", "2", "--out", "{d}/g.json"], "degree"),
    "control gains of an LQR": (["control", "gains", "--controller", "lqr"], "--controller must be"),
    "control gains variant": (["control", "gains", "--variant", "fast"], "--variant must be one of"),
    "validate with one step": (["validate", "--steps", "1", "--out", "{d}/v"], "--steps must be in [2, 500]"),
    "validate on bullet": (["validate", "--engine", "bullet", "--out", "{d}/v"], "--engine must be 'mujoco'"),
    "export as xml": (["export", "{d}/garbage.npz", "--format", "xml"], "--format must be 'csv' or 'parquet'"),
    "atlas progress fancy": (["atlas", "smoke", "--out", "{d}/atlas", "--progress", "fancy"], "--progress must be"),
    "atlas workers 0": (["atlas", "smoke", "--out", "{d}/atlas", "--workers", "0"], "workers"),
    # paths
    "gait plot into a folder": (["gait", "plot", "--out", "{d}"], "is a folder"),
    "gait plot to a jpg": (["gait", "plot", "--out", "{d}/g.jpg"], "must end in .png"),
    "gait optimize to a txt": (["gait", "optimize", "--out", "{d}/g.txt"], "must end in .json"),
    "out under a file": (["simulate", "undisturbed", "--out", "{d}/a_file/runs"], "is a file"),
    "simulate out is a file": (["simulate", "undisturbed", "--out", "{d}/a_file"], "is a file"),
    "atlas out is a file": (["atlas", "smoke", "--out", "{d}/a_file"], "is a file, not a folder"),
    "atlas out is a dangling link": (["atlas", "smoke", "--out", "{d}/dangling"], "does not exist"),
    "demo out is a file": (["demo", "--out", "{d}/a_file"], "is a file"),
    # no silent overwrite, concurrent runs
    "gait plot over an existing figure": (
        ["gait", "plot", "--out", "{d}/existing.png"],
        "already exists; pass --force",
    ),
    "simulate over an earlier run": (
        ["simulate", "undisturbed", "--out", "{d}/existing"],
        "already exists; pass --force",
    ),
    "simulate while another writes": (
        ["simulate", "undisturbed", "--out", "{d}/busy"],
        "another hinfwalk process (pid",
    ),
}


_DRIVER = r"""
import contextlib, io, json, os, sys, traceback
from hinfwalk.cli import main
root = sys.argv[1]
os.chdir(root)

def listing():
    out = {}
    for base, dirs, files in os.walk(root):
        for name in dirs + files:
            p = os.path.join(base, name)
            st = os.lstat(p)
            out[os.path.relpath(p, root)] = (st.st_size, st.st_mtime_ns)
    return out

out = {}
for case, args in json.loads(sys.argv[2]).items():
    before = listing()
    sys.argv = ["hinfwalk", *args]
    o, e = io.StringIO(), io.StringIO()
    code = None
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        try:
            main()
        except SystemExit as exc:
            code = exc.code
        except BaseException:
            e.write(traceback.format_exc())
    after = listing()
    changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
    out[case] = {"code": code, "stdout": o.getvalue(), "stderr": e.getvalue(), "changed": changed}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def battery(bad_files):
    """Every bad input through the console entry point (``hinfwalk.cli:main``), in one interpreter."""
    import json

    cases = {case: [a.format(d=bad_files) for a in args] for case, (args, _) in BAD.items()}
    r = subprocess.run(
        [sys.executable, "-c", _DRIVER, str(bad_files), json.dumps(cases)],
        capture_output=True,
        text=True,
        timeout=900,
        env={**__import__("os").environ, "COLUMNS": "80"},
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.splitlines()[-1])


def test_the_battery_is_broad():
    assert len(BAD) >= 60


@pytest.mark.xdist_group("battery")  # make test: one worker runs the battery's interpreter, not each
@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_input_is_one_line_exit_2_no_traceback(battery, bad_files, case):
    got = battery[case]
    err, expected = got["stderr"], BAD[case][1]
    assert got["code"] == 2, got
    assert "Traceback" not in err + got["stdout"], err
    assert expected in (err + got["stdout"] if expected == HELP else err), err
    if expected != HELP:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), err  # one line naming the problem
        assert not got["stdout"].strip(), got["stdout"]
    # nothing written, nothing replaced, no lock or folder left behind
    assert got["changed"] == [], got["changed"]


@pytest.mark.xdist_group("battery")
def test_an_existing_output_is_kept(bad_files, battery):
    assert (bad_files / "existing.png").read_bytes() == b"an earlier figure"
    assert (bad_files / "existing" / "undisturbed.npz").read_bytes() == b"an earlier run"


def _sigint_as_in_a_terminal():
    """In the child before exec: SIGINT at its default (pytest started as a background job ignores it, and so would
    the command, as it should: it keeps an ignored SIGINT ignored)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_sigint_during_simulate_exits_130_and_writes_nothing(tmp_path):
    """Ctrl-C in the middle of a run: one line saying so, exit 130, no file, no lock, no folder left."""
    import signal
    import time

    out = tmp_path / "runs"
    # on MuJoCo (real-time factor ~7): 500 steps take ~40 s; the rigid engine, its design stored, walks them in < 0.5 s
    p = subprocess.Popen(
        [HINFWALK, "simulate", "undisturbed", "--steps", "500", "--engine", "mujoco", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_sigint_as_in_a_terminal,
    )
    lock = out / ".undisturbed_mujoco.npz.lock"
    t0 = time.monotonic()
    while not lock.exists() and p.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.05)  # the lock is taken just before the run starts
    assert lock.exists(), p.communicate()
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr and stderr.strip().splitlines() == [
        "interrupted; nothing was written (rerun the command to start again)"
    ]
    assert not out.exists()


_SWALLOWED_SIGINT = """
import os, signal, sys
from hinfwalk import cli
from hinfwalk.sim.simulator import Simulator

calls = [0]
advance = Simulator._advance


def swallowing_advance(self, runs, batch):
    # a Ctrl-C that lands where a C extension swallows it (CasADi's SWIG overload dispatch clears the error)
    calls[0] += 1
    if calls[0] == 3:
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                pass  # the handler runs here and raises
        except BaseException:
            pass
    return advance(self, runs, batch)


Simulator._advance = swallowing_advance
sys.argv = ["hinfwalk", "simulate", "undisturbed", "--steps", "40", "--out", sys.argv[1]]
cli.main()
"""


def test_a_swallowed_ctrl_c_still_interrupts_and_writes_nothing(tmp_path):
    """A Ctrl-C whose KeyboardInterrupt a C extension swallows is recorded: the run stops at its next chunk (130)."""
    out = tmp_path / "runs"
    p = subprocess.run(
        [sys.executable, "-c", _SWALLOWED_SIGINT, str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_sigint_as_in_a_terminal,
    )
    assert p.returncode == 130, (p.stdout, p.stderr)
    assert p.stderr.strip().splitlines() == ["interrupted; nothing was written (rerun the command to start again)"]
    assert not out.exists()


def test_a_recorded_interrupt_commits_no_write_and_is_an_interruption(tmp_path, monkeypatch):
    from hinfwalk import _io

    monkeypatch.setattr(_io, "_INTERRUPT_REQUESTED", False)
    assert not _io.caused_by_interrupt(TypeError("Wrong number or type of arguments for function 'Function_call'"))
    _io.atomic_write_text(tmp_path / "before.txt", "x")
    _io.note_interrupt()
    assert _io.interrupt_requested()
    assert _io.caused_by_interrupt(TypeError("Wrong number or type of arguments for function 'Function_call'"))
    with pytest.raises(KeyboardInterrupt):
        _io.atomic_write_text(tmp_path / "after.txt", "y")
    assert sorted(f.name for f in tmp_path.iterdir()) == ["before.txt"]  # no file, no temporary left


def test_a_ctrl_c_inside_a_c_extension_is_an_interruption():
    """CPython turns a KeyboardInterrupt raised during a C extension's call into a SystemError caused by it."""
    from hinfwalk.cli import _caused_by_interrupt

    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as k:
            raise SystemError("<function DM.__array__> returned a result with an exception set") from k
    except SystemError as e:
        assert _caused_by_interrupt(e)
    assert not _caused_by_interrupt(SystemError("a real one"))
    assert not _caused_by_interrupt(ValueError("x"))


def test_the_entry_point_is_main():
    """The installed command is the wrapper that turns the project's errors into one line."""
    r = run("simulate", "no_such_scenario")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "no scenario named" in r.stderr


def test_version():
    from importlib.metadata import version

    r = run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"hinfwalk {version('hinfwalk')}"


def test_scenarios_show_prints_a_template_that_loads_back(tmp_path):
    from hinfwalk.experiments.schema import load_scenario

    r = run("scenarios", "show", "slope_5")
    assert r.returncode == 0
    (tmp_path / "mine.toml").write_text(r.stdout)
    assert load_scenario(tmp_path / "mine.toml") == load_scenario("slope_5")


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    r = run("simulate", "three_link_undisturbed", "--steps", "2", "--seed", "3", "--json", "--out", str(d))
    assert r.returncode == 0, r.stderr
    import json

    info = json.loads(r.stdout)
    assert info["metrics"]["steps"] == 2 and info["robot"] == "three_link"
    return d / "three_link_undisturbed"


def test_export_csv_and_parquet_hold_the_samples_with_units_and_metadata(saved_run):
    import csv
    import json

    import numpy as np
    import pyarrow.parquet as pq

    from hinfwalk import __version__
    from hinfwalk.sim import SimResult

    res = SimResult.load(saved_run)
    assert run("export", f"{saved_run}.npz", "--format", "parquet").returncode == 0
    table = pq.read_table(f"{saved_run}.parquet")
    assert table.num_rows == len(res.t) and {"t", "theta", "q1", "dq3", "tau2", "Fy"} <= set(table.column_names)
    np.testing.assert_array_equal(table.column("q2").to_numpy(), res.q[:, 1])
    units = {f.name: f.metadata[b"unit"].decode() for f in table.schema}
    assert (
        units["t"] == "s"
        and units["q1"] == "rad"
        and units["dq2"] == "rad/s"
        and units["tau1"] == "N m"
        and units["Fy"] == "N"
    )
    info = json.loads(table.schema.metadata[b"hinfwalk"])
    assert info["robot"] == "three_link" and info["scenario"] == "three_link_undisturbed" and info["engine"] == "rigid"
    assert info["controller"] == "hinf_output_feedback" and info["hinfwalk_version"] == __version__
    assert run("export", f"{saved_run}.npz", "--format", "csv").returncode == 0
    lines = open(f"{saved_run}.csv").read().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    assert (
        "# robot: three_link" in comments
        and "# engine: rigid" in comments
        and any(ln.startswith("# units: t [s], step [1]") for ln in comments)
    )
    rows = list(csv.reader([ln for ln in lines if not ln.startswith("#")]))
    assert rows[0][:3] == ["t", "step", "theta"] and len(rows) == len(res.t) + 1 and float(rows[-1][0]) == res.t[-1]
    # a second export into the same file is refused, --force replaces it
    again = run("export", f"{saved_run}.npz", "--format", "csv")
    assert again.returncode == 2 and "already exists; pass --force" in again.stderr
    assert run("export", f"{saved_run}.npz", "--format", "csv", "--force").returncode == 0


def test_to_pandas_carries_units_and_metadata(saved_run):
    pytest.importorskip("pandas")  # the [pandas] extra (in the test extra)
    from hinfwalk.sim import SimResult

    df = SimResult.load(saved_run).to_pandas()
    assert (
        list(df.columns[:3]) == ["t", "step", "theta"]
        and df.attrs["units"]["Fy"] == "N"
        and df.attrs["robot"] == "three_link"
    )


def test_a_stale_lock_is_taken_over_and_mujoco_runs_sit_beside_rigid_ones(tmp_path):
    """A lock whose process is gone does not block; the MuJoCo engine writes <name>_mujoco.* beside the rigid run."""
    import json

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / ".three_link_undisturbed.npz.lock").write_text(f"{dead.pid}\n")
    r = run("simulate", "three_link_undisturbed", "--steps", "2", "--out", str(tmp_path), "--json")
    assert r.returncode == 0, r.stderr
    r = run(
        "simulate", "three_link_undisturbed", "--steps", "2", "--out", str(tmp_path), "--engine", "mujoco", "--json"
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["files"][0].endswith("three_link_undisturbed_mujoco.npz")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(
        f"three_link_undisturbed{e}{x}" for e in ("", "_mujoco") for x in (".npz", ".json", ".metrics.json")
    ), names


def test_a_push_after_the_last_step_is_a_stated_warning(tmp_path):
    sc = tmp_path / "late_push.toml"
    sc.write_text(
        'name = "late_push"\nrobot = "three_link"\nsteps = 2\n[disturbances]\npush = [5.0, 0.0]\npush_time = 100.0\n'
    )
    # CasADi's VM (the same numbers as the compiled chunk) spares this one run 3-5 s of C
    r = run("simulate", str(sc), "--out", str(tmp_path / "runs"), env={**os.environ, "HINFWALK_COMPILE": "never"})
    assert r.returncode == 0, r.stderr
    assert (
        "warning: disturbances.push_time = 100 s is after the run's expected end" in r.stderr
        and "the push will not happen" in r.stderr
    )
    first = r.stdout.splitlines()[0]
    assert first.startswith("late_push (three_link, rigid): walked 2 steps") and len(first) <= 100
    assert all(len(ln) <= 100 for ln in r.stdout.splitlines() if not ln.startswith("wrote ")), (
        r.stdout
    )  # a path is as long as it is


def test_files_named_in_a_scenario_are_relative_to_it(tmp_path):
    """robot = "bot.toml" next to the scenario, run from another folder."""
    import shutil

    (tmp_path / "mine").mkdir()
    shutil.copy(ROBOTS / "three_link.toml", tmp_path / "mine" / "bot.toml")
    (tmp_path / "mine" / "gaits").mkdir()
    from hinfwalk.gait import load

    load("three_link").save(tmp_path / "mine" / "gaits" / "g.json")
    (tmp_path / "mine" / "sc.toml").write_text('name = "rel"\nrobot = "bot.toml"\ngait = "gaits/g.json"\nsteps = 1\n')
    from hinfwalk.experiments.schema import load_scenario

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    import os

    cwd = os.getcwd()
    try:
        os.chdir(elsewhere)
        sc = load_scenario(Path("..") / "mine" / "sc.toml")
    finally:
        os.chdir(cwd)
    assert (
        Path(sc.robot) == Path("..") / "mine" / "bot.toml" and Path(sc.gait) == Path("..") / "mine" / "gaits" / "g.json"
    )


def test_a_byte_order_mark_is_not_toml(tmp_path):
    from hinfwalk.experiments.schema import load_scenario
    from hinfwalk.model import load_description

    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + b'name = "bom"\nsteps = 3\n')
    assert load_scenario(tmp_path / "bom.toml").steps == 3
    (tmp_path / "bot.toml").write_bytes(b"\xef\xbb\xbf" + (ROBOTS / "three_link.toml").read_bytes())
    assert load_description(tmp_path / "bot.toml").name == "three_link"


def test_plot_and_animate_a_run(saved_run):
    assert run("plot", f"{saved_run}.npz").returncode == 0
    assert saved_run.with_suffix(".png").stat().st_size > 10_000
    assert run("plot", f"{saved_run}.npz").returncode == 2  # not replaced without --force
    assert run("plot", f"{saved_run}.npz", "--force").returncode == 0
    r = run("animate", f"{saved_run}.npz", "--fps", "10")
    assert r.returncode == 0, r.stderr
    assert saved_run.with_suffix(".gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_hinf_gains_saved_over_the_step(tmp_path):
    import numpy as np

    r = run("control", "gains", "--robot", "three_link", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert max(len(ln) for ln in r.stdout.splitlines() if not ln.startswith("wrote ")) <= 80, (
        r.stdout
    )  # the matrices in blocks that fit
    g = np.load(tmp_path / "gains.npz")
    n, n_u = 3, 2
    assert g["K"].shape[1:] == (n_u, 2 * n) and g["L"].shape[1:] == (2 * n, n) and g["P"].shape[1:] == (2 * n, 2 * n)
    assert (tmp_path / "gains.png").is_file()


def test_files_named_in_an_atlas_spec_are_relative_to_it(tmp_path):
    import shutil

    from hinfwalk.experiments.atlas import load_spec, make_plan
    from hinfwalk.experiments.atlas.worker import code_version
    from hinfwalk.gait import load

    (tmp_path / "specs").mkdir()
    shutil.copy(ROBOTS / "three_link.toml", tmp_path / "specs" / "bot.toml")
    load("three_link").save(tmp_path / "specs" / "g.json")
    (tmp_path / "specs" / "mine.toml").write_text(
        'name = "mine"\nsteps = 2\ngait = "g.json"\n[base]\nrobot = "bot.toml"\n[[designs]]\nname = "hzd"\ncontroller '
        '= { type = "hzd" }\n'
        "[families.slope_down]\nhi = 4.0\nresolution = 2.0\n"
    )
    spec = load_spec(tmp_path / "specs" / "mine.toml")  # read from this test's working folder, not from specs/
    assert (
        Path(spec.gait) == tmp_path / "specs" / "g.json" and Path(spec.base["robot"]) == tmp_path / "specs" / "bot.toml"
    )
    make_plan(spec, code_version())  # every case's scenario loads (robot and gait found)


@pytest.mark.slow
def test_ctrl_c_during_an_atlas_is_one_line_and_the_rerun_says_what_it_reuses(tmp_path):
    """Ctrl-C reaches the whole process group (the Dask workers too): one line, exit 130, no worker traceback,
    no "compiling ... failed"; the rerun resumes and says how many runs it reuses."""
    import os
    import signal
    import time

    out = tmp_path / "atlas"
    cmd = [HINFWALK, "atlas", "paper", "--out", str(out), "--workers", "1", "--progress", "lines"]

    def interrupted_run(wait_for):
        p = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            preexec_fn=_sigint_as_in_a_terminal,
        )
        t0 = time.monotonic()
        while not wait_for() and p.poll() is None and time.monotonic() - t0 < 300:
            time.sleep(0.2)
        time.sleep(1.0)
        os.killpg(p.pid, signal.SIGINT)
        stdout, stderr = p.communicate(timeout=120)
        return p.returncode, stdout, stderr

    code, stdout, stderr = interrupted_run(lambda: (out / "runs").is_dir() and any((out / "runs").iterdir()))
    assert code == 130, (stdout, stderr)
    assert stderr.strip().splitlines() == ["interrupted; rerun the same command to resume where it stopped"], stderr
    first = len(list((out / "runs").iterdir()))
    code, stdout, stderr = interrupted_run(lambda: len(list((out / "runs").iterdir())) > first)  # it ran something new
    assert code == 130 and "Traceback" not in stderr, stderr
    assert "resuming:" in stdout and "runs already in" in stdout, stdout
