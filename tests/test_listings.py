"""Every listing command fits 80 columns, piped, with COLUMNS=80 and without it; names are never cut."""

import json
import os
import subprocess
import sys

import pytest

LISTINGS = [
    ["robots", "list"],
    ["model", "info"],
    ["model", "info", "--robot", "three_link"],
    ["model", "info", "--robot", "five_link_2003"],
    ["gait", "info"],
    ["gait", "info", "five_link_2003"],
    ["scenarios", "list"],
    ["control", "list"],
    ["atlas", "specs"],
    ["atlas", "show", "{atlas}"],
    ["--help"],
    ["simulate", "--help"],
    ["atlas", "--help"],
]

_DRIVER = r"""
import contextlib, io, json, sys
from hinfwalk.cli import main
out = {}
for i, args in enumerate(json.loads(sys.argv[1])):
    sys.argv = ["hinfwalk", *args]
    o = io.StringIO()
    code = None
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(io.StringIO()):
        try:
            main()
        except SystemExit as exc:
            code = exc.code
    out[i] = {"code": code, "out": o.getvalue()}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def atlas_folder(tmp_path_factory):
    from hinfwalk.experiments.atlas.store import MAX_SCHEMA, write_table

    d = tmp_path_factory.mktemp("atlas")
    base = {
        "spec": "t",
        "design": "hzd",
        "design_label": "HZD",
        "family": "slope_down",
        "family_label": "down",
        "unit": "deg",
        "direction": "max",
        "lo": 0.0,
        "hi": 8.0,
        "resolution": 2.0,
        "baseline_survived": True,
        "max_magnitude": 2.0,
        "capped": False,
        "first_failure": 4.0,
        "fall_reason": "stance foot slipped (|F_x/F_y| = 0.87 > mu = 0.6) at t = 0.6 s",
        "evaluations": 4,
        "probe_magnitudes": [1.0],
        "probe_survived": [True],
        "probe_max_poincare_deviation": [0.05],
        "probe_time_10_steps": [None],
        "paper_claim": 2.0,
        "claim_met": True,
        "note": "",
        "survived_beyond": [21.0, 22.0],
    }
    rows = [
        dict(base, design=dsg, family=fam)
        for dsg in ("hzd", "hinf_output_feedback_robust_with_a_long_name")
        for fam in ("slope_down", "measurement_sine", "alternating_slope", "joint_friction_scale")
    ]
    write_table(d / "max_magnitude.parquet", rows, MAX_SCHEMA)
    return d


@pytest.fixture(scope="module", params=["COLUMNS=80", "no COLUMNS"])
def listings(request, atlas_folder):
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}
    if request.param == "COLUMNS=80":
        env["COLUMNS"] = "80"
    cases = [[a.format(atlas=atlas_folder) for a in args] for args in LISTINGS]
    r = subprocess.run(
        [sys.executable, "-c", _DRIVER, json.dumps(cases)], capture_output=True, text=True, env=env, timeout=600
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.splitlines()[-1])


@pytest.mark.parametrize("i", range(len(LISTINGS)), ids=[" ".join(a) for a in LISTINGS])
def test_listing_fits_80_columns(listings, i):
    got = listings[str(i)]
    assert got["code"] in (0, None), got
    lines = got["out"].splitlines()
    assert lines and max(len(ln) for ln in lines) <= 80, "\n".join(ln for ln in lines if len(ln) > 80)


def test_names_are_never_cut(listings):
    from hinfwalk.experiments.atlas.families import FAMILIES
    from hinfwalk.experiments.atlas.spec import list_specs

    specs = listings[str(LISTINGS.index(["atlas", "specs"]))]["out"]
    words = set(specs.replace(",", " ").split())
    assert set(FAMILIES) <= words and set(list_specs()) <= words  # the keys a spec needs
    show = listings[str(LISTINGS.index(["atlas", "show", "{atlas}"]))]["out"]
    assert "hinf_output_feedback_robust_with_a_long_name" in show.split() and "joint_friction_scale" in show.split()
    assert (
        "walks again at 21, 22" in show and "--json" in show
    )  # non-monotone survival shown; what is not shown is said
