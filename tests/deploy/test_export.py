"""The exported files: the header from the robot's description, the checksum, the Makefile build, the errors,
the CLI.
"""

import ctypes
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hinfwalk.control.base import Controller
from hinfwalk.deploy import ExportError, export, export_controller, table_checksum
from hinfwalk.deploy.export import _tables, check_c_name
from hinfwalk.deploy.library import compile_library, find_compiler

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def test_the_header_is_generated_from_the_robots_description(cases):
    case = cases.get("three_link", "hinf_output_feedback", "robust")
    model = case.designs.gait.model
    text = case.exported.header.read_text()
    P = case.exported.name.upper()
    assert (
        f"#define {P}_N_Q {model.n} " in text
        and f"#define {P}_N_U {model.n_u} " in text
        and f"#define {P}_N_Y {model.n} " in text
    )
    for label in model.coordinate_labels:
        assert label in text
    d = model.description
    for lk in d.links:  # every joint of the description is named, in both stance labellings
        if lk.joint is not None:
            assert lk.joint.name in text
    assert "Motor limit: none given" in text  # the three-link description has no torque limit
    assert model.description.digest()[:16] in text
    # the state layout is the controller's state_labels, in order
    labels = re.search(rf"#define {P}_STATE_LABELS (\{{.*\}})", text).group(1)
    assert labels == "{" + ", ".join(f'"{s}"' for s in case.exported.manifest["state_labels"]) + "}"
    idx = [int(m) for m in re.findall(rf"#define {P}_Z_\w+ (\d+) ", text)]
    assert idx == list(range(case.library.n_z))
    # the relabelling matrix, as the model has it
    R = np.array([[float(v) for v in row.split()] for row in re.search(r"R = ([^(]*)\(rows", text).group(1).split(";")])
    np.testing.assert_array_equal(R, model.relabel)


def test_rabbits_header_names_its_joints_and_limit(robust_of):
    text = robust_of.exported.header.read_text()
    assert "q[1]   q2 stance knee          joint left_knee / right_knee" in text
    assert "tau[2] -> q[3] swing hip" in text and "joint right_hip / left_hip" in text
    assert "Motor limit: 150 N m per joint" in text
    assert "Phase theta = q1 + 0.5 q2" in text


def test_the_checksum_is_the_librarys(robust_of):
    tables = _tables(robust_of.exported.source.read_text())
    assert sum(len(v) for _, v in tables) == robust_of.exported.manifest["table_values"] > 100_000
    assert (
        robust_of.library.table_checksum()
        == table_checksum([v for _, v in tables])
        == int(robust_of.exported.manifest["table_checksum"], 16)
    )


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(allow_nan=False, width=64), min_size=1, max_size=50), st.data())
def test_the_checksum_sees_any_single_change(values, data):
    a = np.array(values)
    i = data.draw(st.integers(0, len(a) - 1))
    new = data.draw(st.floats(allow_nan=False, width=64).filter(lambda v: np.float64(v).tobytes() != a[i].tobytes()))
    b = a.copy()
    b[i] = new
    split = data.draw(st.integers(0, len(a)))
    assert table_checksum([a[:split], a[split:]]) == table_checksum(
        [a]
    )  # the order of the numbers, not the tables, counts
    assert table_checksum([b]) != table_checksum([a])


def test_the_checksum_sees_a_sign_flip_of_any_number():
    """A gain whose sign flipped is the corruption that matters most (hypothesis found 0.0 -> -0.0 unseen)."""
    a = np.random.default_rng(3).normal(size=257)
    a[17] = 0.0
    h = table_checksum([a])
    for i in range(len(a)):
        b = a.copy()
        b[i] = -b[i]
        assert table_checksum([b]) != h, i


@needs_cc
def test_the_makefile_builds_without_warnings_and_the_selftest_passes(cases, tmp_path):
    case = cases.get("three_link", "hinf_output_feedback", "robust")
    folder = tmp_path / "build"
    shutil.copytree(case.exported.folder, folder)
    proc = subprocess.run(
        ["make", "-C", str(folder), "check", "CFLAGS=-O1"], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr.lower(), proc.stderr
    assert f"{case.exported.name}: self-test OK" in proc.stdout
    for f in (f"lib{case.exported.name}.a", f"lib{case.exported.name}.so", f"{case.exported.name}_selftest"):
        assert (folder / f).is_file()
    if shutil.which("nm"):
        out = subprocess.run(["nm", str(folder / f"{case.exported.name}.o")], capture_output=True, text=True).stdout
        symbols = [line.split()[-2:] for line in out.splitlines() if len(line.split()) >= 2]  # (kind, name)
        assert ["T", f"{case.exported.name}_step"] in symbols
        # no global state: no writable data (data, bss, common) in the object, only code and read-only tables
        assert not [name for kind, name in symbols if kind in "dDbBC"]
        undefined = {name for kind, name in symbols if kind == "U"}
        assert not undefined & {"malloc", "calloc", "realloc", "free", "printf", "fprintf"}, (
            undefined
        )  # no allocation, no I/O


@needs_cc
def test_the_selftest_fails_on_a_changed_table(cases, tmp_path):
    """One gain changed in the source: the checksum and the known-answer test both see it."""
    case = cases.get("rabbit", "pd_luenberger", "paper")  # the smallest export with a table
    src = case.exported.source.read_text()
    m = re.search(r"(static const casadi_real casadi_c\d+\[\d+\] =\s*\{)([^,}]+)", src)
    changed = src[: m.end(1)] + repr(float(m.group(2)) * (1 + 1e-6)) + src[m.end(2) :]
    folder = tmp_path / "changed"
    shutil.copytree(case.exported.folder, folder)
    (folder / case.exported.source.name).write_text(changed)
    from hinfwalk.deploy.export import ExportedController

    altered = ExportedController.load(folder)
    path = compile_library(altered, cflags=("-O1",), cache=False)
    lib = ctypes.CDLL(str(path))
    lib[f"{altered.name}_table_checksum"].restype = ctypes.c_ulonglong
    assert lib[f"{altered.name}_table_checksum"]() != int(altered.manifest["table_checksum"], 16)
    scratch = (ctypes.c_double * 4096)()
    assert lib[f"{altered.name}_selftest"](scratch) == -6  # SELFTEST_FAILED
    with pytest.raises(ExportError, match="table checksum"):
        from hinfwalk.deploy import ExportedLibrary

        ExportedLibrary(path, altered.manifest)


def test_the_readme_gives_the_calling_sequence(robust_of):
    text = robust_of.exported.readme.read_text()
    P = robust_of.exported.name
    for call in (
        f"{P}_default_config(&cfg)",
        f"{P}_init(&ctl, &cfg, t0, y0, NULL)",
        f"{P}_step(&ctl, t, y, impact, tau)",
        f"{P}_selftest(&ctl)",
    ):
        assert call in text
    for code in ("BAD_MEASUREMENT", "PHASE_OUT_OF_RANGE", "SATURATED", "NONFINITE_OUTPUT"):
        assert code in text


class PythonOnly(Controller):
    name = "python_only"

    def update(self, t, h, y, impact, z):
        return np.zeros(4), z


def test_export_errors(tmp_path):
    from hinfwalk.gait import load

    g = load("rabbit")
    with pytest.raises(ExportError, match="no CasADi form"):
        export_controller(PythonOnly(), g, tmp_path)
    from hinfwalk.control.hzd import HZDController

    c = HZDController(g.model, g)
    for kw, match in (({"sample_time": 0.0}, "sample_time"), ({"sample_time": 0.2}, "sample_time"),
                      ({"name": "2bad"}, "C identifier"), ({"name": "int"}, "C identifier"),
                      ({"torque_limit": -3.0}, "torque_limit"), ({"max_hold_samples": -1}, "max_hold_samples"),
                      ({"phase_margin": np.nan}, "phase_margin")):  # fmt: skip
        with pytest.raises(ExportError, match=match):
            export_controller(c, g, tmp_path, **kw)
    (tmp_path / "file").write_text("")
    with pytest.raises(ExportError, match="is a file"):
        export_controller(c, g, tmp_path / "file")
    with pytest.raises(ExportError, match="not both"):
        export("hzd", robot="rabbit", scenario="undisturbed", out=tmp_path)
    with pytest.raises(ExportError, match="must be one of hinf_output_feedback"):
        export("nope", out=tmp_path)
    with pytest.raises(ExportError, match="variant"):
        export("hzd", "fancy", out=tmp_path)
    with pytest.raises(ExportError, match="robot"):
        export("hzd", robot="no_such_robot", out=tmp_path)
    assert check_c_name("rabbit_hzd") == "rabbit_hzd"


def test_a_controller_whose_initial_state_cannot_be_reproduced_is_refused(tmp_path):
    from hinfwalk.control.hzd import HZDController
    from hinfwalk.gait import load

    g = load("rabbit")

    class Odd(HZDController):
        def initial_state(self, t0, y0):  # depends on y0, and nothing in CasADi reproduces it
            return super().initial_state(t0, y0) + np.sin(np.sum(y0))

    with pytest.raises(ExportError, match="initial_state depends on the first measurement"):
        export_controller(Odd(g.model, g, blend=0.5), g, tmp_path)


HINFWALK = shutil.which("hinfwalk", path=str(Path(sys.executable).parent))


@needs_cc
def test_the_command_line_exports_and_checks(tmp_path):
    out = tmp_path / "hzd"
    r = subprocess.run(
        [HINFWALK, "control", "export", "--controller", "hzd", "--variant", "paper", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert "compiled and self-tested: OK" in r.stdout
    assert {p.name for p in out.iterdir()} == {
        "rabbit_hzd_paper.h",
        "rabbit_hzd_paper.c",
        "rabbit_hzd_paper_selftest.c",
        "rabbit_hzd_paper.json",
        "Makefile",
        "README.md",
    }
    r = subprocess.run(
        [HINFWALK, "control", "export", "--robot", "rabbit", "--scenario", "undisturbed", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "not both" in r.stderr and len(r.stderr.strip().splitlines()) == 1
