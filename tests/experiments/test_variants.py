"""Controller variants (paper / robust), the robust options' validation, and the contact models."""

import numpy as np
import pytest

from hinfwalk.control.config import VARIANT_VALUES, controller_config
from hinfwalk.control.registry import build_controller
from hinfwalk.control.synthesis import Syntheses
from hinfwalk.experiments.runner import load_gait, run_scenario, scenario_options
from hinfwalk.experiments.schema import ScenarioError, scenario_from_dict


@pytest.fixture(scope="module")
def designs():
    return Syntheses(load_gait("rabbit"))


def test_variants_resolve_their_defaults():
    paper = controller_config("hinf_output_feedback", "rabbit", "paper")
    assert paper.blend is None and not paper.contact_aware and paper.torque_limit is None and paper.jump == "impact"
    assert paper.gamma == 1e4 and paper.rho == (1.0, 200.0, 10.0)
    robust = controller_config("hinf_output_feedback", "rabbit")
    assert robust.variant == "robust" and robust.blend == VARIANT_VALUES["robust"]["blend"] and robust.contact_aware
    assert robust.torque_limit == 150.0 and robust.jump == "blended"
    # explicit fields override the variant; false switches a part off
    mixed = controller_config("hinf_output_feedback", "rabbit", "robust", blend=False, torque_limit=False, gamma=50.0)
    assert mixed.blend is None and mixed.torque_limit is None and mixed.gamma == 50.0 and mixed.contact_aware
    # the scenario's table resolves to the same configuration
    assert (
        scenario_from_dict(
            {"name": "x", "controller": {"blend": False, "torque_limit": False, "gamma": 50.0}}
        ).controller
        == mixed
    )


@pytest.mark.parametrize(
    "controller, field",
    [
        ({"blend": 0.0}, "controller.blend"),
        ({"blend": 1.5}, "controller.blend"),
        ({"blend": True}, "controller.blend"),
        ({"f_min": -1.0}, "controller.f_min"),
        ({"torque_limit": 0.0}, "controller.torque_limit"),
        ({"torque_limit": -10.0}, "controller.torque_limit"),
        ({"mu_c": 0.0}, "controller.mu_c"),
        ({"gamma": float("inf")}, "controller.gamma"),
        ({"rho": [1.0, float("inf"), 10.0]}, "controller.rho"),
        ({"variant": "fast"}, "controller.variant"),
        ({"jump": "none"}, "controller.jump"),
    ],
)
def test_bad_controller_options_name_the_field(controller, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        scenario_from_dict({"name": "x", "controller": controller})


def test_mu_c_must_be_below_the_grounds_mu():
    with pytest.raises(ScenarioError, match=r"controller\.mu_c.*terrain\.friction_coefficient"):
        scenario_from_dict({"name": "x", "controller": {"mu_c": 0.6}})
    with pytest.raises(ScenarioError, match=r"controller\.mu_c"):
        scenario_from_dict({"name": "x", "controller": {"mu_c": 0.45}, "terrain": {"friction_coefficient": 0.4}})
    # without the contact-aware torque mu_c is not used
    scenario_from_dict({"name": "x", "controller": {"mu_c": 0.7, "contact_aware": False}})


@pytest.mark.parametrize(
    "change, field",
    [
        ({"disturbances": {"hip_force": [float("nan"), 0.0]}}, "disturbances.hip_force"),
        ({"disturbances": {"push": [float("inf"), 0.0]}}, "disturbances.push"),
        ({"terrain": {"friction_coefficient": 0.0}}, "terrain.friction_coefficient"),
        ({"contact": "sticky"}, "contact"),
        ({"plant": {"torso_mass_error": -1.0}}, "plant.torso_mass_error"),
        ({"sensor": {"type": "imu"}, "controller": {"type": "hzd"}}, "sensor.type"),
    ],
)
def test_bad_scenario_fields(change, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        scenario_from_dict({"name": "x", **change})


def test_paper_variant_builds_the_plain_controllers(designs):
    gait = designs.gait
    for t in ("hzd", "hinf_state_feedback", "hinf_output_feedback", "pd_luenberger"):
        plain = build_controller(gait, controller_config(t, gait, "paper"), designs)
        robust = build_controller(gait, controller_config(t, gait), designs)
        assert plain.blend is None and plain.contact is None and plain.diagnostic_names == ()
        assert robust.blend is not None and robust.contact is not None and len(robust.diagnostic_names) == 3
        # the blend state, and: the last measurement (full-state controllers: the blend restarts from the impact map's
        # prediction), or the disturbance estimate and the "started" flag of the measured initial positions
        # (observer-based ones)
        extra = 2 * gait.model.n if robust.measures_velocities else robust.disturbance.size + 1
        assert robust.n_state == plain.n_state + 9 + extra


def _slope_run(designs, variant, contact, steps=3, compile=True):
    sc = scenario_from_dict(
        {
            "name": "x",
            "steps": steps,
            "contact": contact,
            "controller": {"variant": variant},
            "terrain": {"slopes_deg": [-5.0, 5.0], "repeat": True},
        }
    )
    return run_scenario(sc, designs, options=scenario_options(sc, compile=compile)).result


def test_robust_variant_walks_where_the_paper_variant_falls(designs):
    """The alternating -5/+5 degree slopes: the paper design pulls the foot off the ground, the robust one does not."""
    paper = _slope_run(designs, "paper", "unilateral")
    assert paper.status == "fall" and "lifted off" in paper.fall_reason
    robust = _slope_run(designs, "robust", "unilateral")
    assert robust.completed and robust.steps == 3


def test_contact_aware_torque_acts_and_is_logged(designs):
    """On a -6 degree landing the QP changes a few commands (diagnostics logged per sample)."""
    sc = scenario_from_dict({"name": "x", "steps": 3, "terrain": {"slopes_deg": [-6.0]}})
    res = run_scenario(sc, designs).result
    assert res.completed
    names = res.meta["diagnostic_names"]
    assert names == ["torque_correction", "predicted_fy", "predicted_friction_ratio"]
    corr = res.diagnostics[:, 0]
    acted = corr > 1e-9
    assert np.nanmax(corr) > 1.0 and 0 < acted.sum() < 0.05 * len(corr)
    # where it acted, the predicted force sits on the limits it enforces
    fy, ratio = res.diagnostics[acted, 1], res.diagnostics[acted, 2]
    assert np.all((fy > 40.0 - 1e-3) & (ratio < 0.45 + 1e-4))
    assert np.any(np.isclose(fy, 40.0, atol=1e-3) | np.isclose(ratio, 0.45, atol=1e-4))


def test_pinned_contact_counts_violations_instead_of_falling(designs):
    # CasADi's VM: the same numbers as the compiled chunk, without 7 s of C for this one run
    pinned = _slope_run(designs, "paper", "pinned", compile=False)
    assert pinned.completed and pinned.steps == 3
    v = pinned.meta["contact_violations"]
    assert pinned.meta["contact"] == "pinned" and v["stance_pull"] > 0
    # the pull is visible in the logged forces
    assert (pinned.grf[:, 1] <= 0).sum() == v["stance_pull"]


def test_largest_survived_scans_before_bisecting():
    """A failure island below a survived magnitude is found by the scan (plain bisection would miss it)."""
    from hinfwalk.experiments.robustness import largest_survived

    def survives(m):
        return (not (3.2 <= m <= 3.6) and m < 9.0), "island" if 3.2 <= m <= 3.6 else "too big"

    plain = largest_survived(survives, high=16.0, resolution=0.1)
    scanned = largest_survived(survives, high=16.0, resolution=0.1, scan_step=0.5)
    assert plain["max"] > 8.5  # bisection jumps over the island
    assert 3.1 < scanned["max"] < 3.2 + 1e-9 and scanned["fall_reason"] == "island"
    assert largest_survived(lambda m: (True, None), high=2.0, resolution=0.1, scan_step=0.5)["capped"]
    assert largest_survived(lambda m: (False, "x"), high=2.0, resolution=0.1)["max"] is None
