"""The generic layer's contract, checked on every example system.

One abstract case (:class:`OrbitalSystemContract`), each system a short subclass (as Crocoddyl's
unittest/bindings/test_actions.py does for its action models). Properties checked: the orbit is a fixed
point of the return map; the variational Jacobian equals central differences of the nonlinear return
map; the transverse linearization's monodromy has the orbit's Floquet multipliers; the moving frames are
orthonormal bases of the sections; the projector inverts the transverse coordinates; results save and
load; and, for the systems with an input, LQR designs whose closed-loop Poincaré map (finite differences
of simulated returns) has the designed multipliers, below 1.
"""

import ast
from pathlib import Path

import numpy as np
import pytest

from hinfwalk.orbital import (
    PeriodicOrbit,
    SectionProjector,
    TransverseLinearization,
    TransverseStateFeedback,
    design_lqr,
    find_orbit,
    linearize_transverse,
    poincare_certificate,
    return_map,
)
from hinfwalk.orbital.models import cart_pole, compass_gait, rimless_wheel, simplest_walker


class OrbitalSystemContract:
    """Subclasses set ``build()`` -> (system, orbit kwargs, guess) and optionally ``design`` weights."""

    controlled = False
    Q = None
    R = 1.0
    fd_tol = 1e-6

    @pytest.fixture(scope="class")
    @classmethod
    def case(cls):
        system, kwargs, guess = cls.build()
        orbit = find_orbit(system, guess, **kwargs)
        lin = linearize_transverse(system, orbit)
        return system, kwargs, orbit, lin

    def test_orbit_is_a_fixed_point(self, case):
        system, kwargs, orbit, _ = case
        section = None if system.hybrid else (orbit.x0, orbit.section_normal)
        x1, _, seg = return_map(
            system, orbit.x0, feedforward=kwargs.get("feedforward"), section=section, t_max=kwargs.get("t_max", 100.0)
        )
        assert np.abs(x1 - orbit.x0).max() < 1e-9
        assert abs(seg.t_end - orbit.period) < 1e-9 * orbit.period

    def test_variational_jacobian_equals_finite_differences(self, case):
        system, kwargs, orbit, _ = case
        section = None if system.hybrid else (orbit.x0, orbit.section_normal)
        h = 1e-6
        cols = []
        for e in np.eye(system.n_x):
            plus = return_map(
                system,
                orbit.x0 + h * e,
                feedforward=kwargs.get("feedforward"),
                section=section,
                variational=False,
                t_max=kwargs.get("t_max", 100.0),
            )[0]
            minus = return_map(
                system,
                orbit.x0 - h * e,
                feedforward=kwargs.get("feedforward"),
                section=section,
                variational=False,
                t_max=kwargs.get("t_max", 100.0),
            )[0]
            cols.append((plus - minus) / (2 * h))
        fd = np.column_stack(cols)
        scale = max(1.0, np.abs(orbit.return_jacobian).max())
        assert np.abs(fd - orbit.return_jacobian).max() < self.fd_tol * scale

    def test_transverse_monodromy_has_the_orbits_multipliers(self, case):
        _, _, orbit, lin = case
        mt = lin.multipliers()
        mo = orbit.multipliers[: lin.n]
        # characteristic polynomials (well conditioned even for the cart-pole's defective multiplier 1)
        assert np.allclose(np.real(np.poly(mt)), np.real(np.poly(mo)), atol=1e-6)

    def test_frames_are_orthonormal_bases_of_the_sections(self, case):
        _, _, _, lin = case
        eye = np.eye(lin.n)
        assert np.abs(lin.frame @ np.swapaxes(lin.frame, 1, 2) - eye).max() < 1e-10
        assert np.abs(np.einsum("kij,kj->ki", lin.frame, lin.normal)).max() < 1e-10
        # parallel transport: Pi' Pi^T vanishes to first order, i.e. it is of the order of the grid spacing
        dPi = np.gradient(lin.frame, lin.t, axis=0)
        h = lin.t[1] - lin.t[0]
        assert np.abs(dPi @ np.swapaxes(lin.frame, 1, 2)).max() < 2 * h * max(1.0, np.abs(lin.A).max())

    def test_projector_inverts_the_transverse_coordinates(self, case):
        _, _, _, lin = case
        proj = SectionProjector(lin)
        rng = np.random.default_rng(0)
        for k in (len(lin.t) // 4, len(lin.t) // 2, (3 * len(lin.t)) // 4):
            xi = 1e-3 * rng.standard_normal(lin.n)
            tau, xp, _, _ = proj.project(lin.x_star[k] + lin.frame[k].T @ xi)
            assert abs(tau - lin.t[k]) < 1e-9 * lin.period
            assert np.abs(xp - xi).max() < 1e-9

    def test_save_and_load(self, case, tmp_path):
        _, _, orbit, lin = case
        orbit.save(tmp_path / "orbit")
        lin.save(tmp_path / "lin")
        o2 = PeriodicOrbit.load(tmp_path / "orbit")
        l2 = TransverseLinearization.load(tmp_path / "lin")
        assert np.array_equal(o2.x, orbit.x) and o2.period == orbit.period
        assert np.array_equal(l2.A, lin.A) and np.array_equal(l2.F, lin.F) and l2.section == lin.section

    def test_lqr_design_is_stabilizing(self, case):
        if not self.controlled:
            pytest.skip("no input")
        _, _, _, lin = case
        assert design_lqr(lin, Q=self.Q, R=self.R).spectral_radius < 1.0

    @pytest.mark.slow
    def test_closed_loop_certificate_matches_the_design(self, case):
        if not self.controlled:
            pytest.skip("no input")
        system, _, _, lin = case
        design = design_lqr(lin, Q=self.Q, R=self.R)
        assert design.spectral_radius < 1.0
        cert = poincare_certificate(system, lin, TransverseStateFeedback(design), step=1e-6, dt=1e-3)
        assert cert.spectral_radius < 1.0
        assert np.allclose(np.sort(np.abs(cert.eigenvalues)), np.sort(np.abs(design.multipliers)), atol=1e-4)


class TestRimlessWheel(OrbitalSystemContract):
    @staticmethod
    def build():
        sys, ex = rimless_wheel()
        return sys, {}, [ex.theta_plus, 1.2 * ex.omega_star]


class TestSimplestWalker(OrbitalSystemContract):
    @staticmethod
    def build():
        return simplest_walker(0.009), {}, [0.2, -0.2, 0.4, -0.2 * (1 - np.cos(0.4))]


class TestCompassGaitFlatWithHipTorque(OrbitalSystemContract):
    controlled = True
    Q = [10.0, 10.0, 1.0]

    @staticmethod
    def build():
        return (
            compass_gait(0.0),
            {"feedforward": lambda t: np.array([-2.0]), "t_max": 3.0, "n_grid": 1001},
            [-0.22, 0.32, 1.1, 0.38],
        )


class TestCartPole(OrbitalSystemContract):
    controlled = True
    Q = [10.0, 10.0, 10.0]

    @staticmethod
    def build():
        x0 = [-0.2 * 0.5 * np.sin(1.0) / 1.2, 1.0, 0.0, 0.0]
        return cart_pole(), {"fixed": [0, 1], "n_grid": 1201}, x0


def test_bad_inputs_name_the_field():
    sys, ex = rimless_wheel()
    orbit = find_orbit(sys, [ex.theta_plus, ex.omega_star])
    with pytest.raises(ValueError, match="section"):
        linearize_transverse(sys, orbit, section="bogus")
    with pytest.raises(ValueError, match="phase"):
        linearize_transverse(sys, orbit, section="phase")
    with pytest.raises(ValueError, match="slope"):
        rimless_wheel(alpha=0.3, slope=0.5)
    with pytest.raises(ValueError, match="fixed"):
        find_orbit(sys, [ex.theta_plus, ex.omega_star], fixed=[7])
    with pytest.raises(ValueError, match="no control input"):
        design_lqr(linearize_transverse(sys, orbit))


def test_orbital_imports_no_later_stage():
    """hinfwalk.orbital reads riccati (and model/gait/transverse for the biped adapter), never control,
    sim or experiments.
    """
    root = Path(__file__).resolve().parents[2] / "src" / "hinfwalk" / "orbital"
    bad = []
    for path in root.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.ImportFrom)
                and node.level >= 2
                and (node.module or "").split(".")[0] in ("control", "sim", "experiments")
            ):
                bad.append(f"{path.name}: from {'.' * node.level}{node.module}")
            if (
                isinstance(node, ast.ImportFrom)
                and node.level == 0
                and (node.module or "").startswith(("hinfwalk.control", "hinfwalk.sim", "hinfwalk.experiments"))
            ):
                bad.append(f"{path.name}: from {node.module}")
    assert not bad, bad


def test_dense_output_covers_the_whole_segment():
    """A crossing that is not an impact (the compass gait's swing foot passing the stance foot at mid-step) is
    stepped over; the dense output must still cover every time of the segment (its pieces are contiguous)."""
    from hinfwalk.orbital.flow import integrate_segment, system_guard

    sys = compass_gait(np.radians(3.0))
    seg = integrate_segment(sys, [-0.22, 0.32, 1.1, 0.38], (0.0, 3.0), guard=system_guard(sys))
    assert seg.event and len(seg.pieces) == 3  # before the foot passes, the step past it, after it
    assert seg.pieces[0][0] == seg.t0 and seg.pieces[-1][1] == seg.t_end
    assert all(a[1] == b[0] for a, b in zip(seg.pieces, seg.pieces[1:]))
    lo, hi = seg.pieces[1][:2]
    x = seg.state(np.concatenate([np.linspace(lo, hi, 11), np.linspace(seg.t0, seg.t_end, 401)]))
    assert np.all(np.isfinite(x)) and np.abs(seg.state([seg.t_end])[0] - seg.x_end).max() < 1e-9
