"""Cart-pole: a pendulum swing (a smooth periodic orbit) stabilized by transverse LQR and by H-infinity
output feedback from the two positions, with Floquet certificates.

Unforced, the swings are a family (energy, cart momentum and position are free): every Floquet
multiplier is 1. Run ``python examples/orbital_cart_pole.py``; ``main()`` returns the numbers.
"""

from __future__ import annotations

import time

import numpy as np

from hinfwalk.orbital import (
    TransverseOutputFeedback,
    TransverseStateFeedback,
    design_hinf,
    design_lqr,
    design_output_feedback,
    deviation_check,
    find_orbit,
    gamma_min,
    gamma_min_output_feedback,
    linearize_transverse,
    poincare_certificate,
)
from hinfwalk.orbital.models import cart_pole

AMPLITUDE = 1.0  # rad: the swing's turning point (57 degrees from hanging)


def main(verbose: bool = True) -> dict:
    sys = cart_pole()
    mc, mp, l = 1.0, 0.2, 0.5
    # start at the turning point, at rest, with the centre of mass at x = 0
    x0 = np.array([-mp * l * np.sin(AMPLITUDE) / (mc + mp), AMPLITUDE, 0.0, 0.0])
    out = {}
    t0 = time.perf_counter()
    orbit = find_orbit(sys, x0, fixed=[0, 1], n_grid=1201)
    lin = linearize_transverse(sys, orbit)
    lqr = design_lqr(lin, Q=[10.0, 10.0, 10.0], R=1.0)
    out["design_time_lqr"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    Q = [10.0, 10.0, 10.0]
    search = gamma_min(lin, Q=Q, R=1.0, sigma_w=0.1, rtol=1e-2)
    gamma = 3.0 * search.gamma_min
    hinf = design_hinf(lin, gamma, Q=Q, R=1.0, sigma_w=0.1)
    of = design_output_feedback(sys, hinf, sigma_y=1e-3)
    out["design_time_output_feedback"] = out["design_time_lqr"] + time.perf_counter() - t1
    out["period"] = orbit.period
    out["open_loop_multipliers"] = orbit.multipliers.tolist()
    out["gamma_min"] = search.gamma_min
    out["gamma"] = gamma
    out["lqr_multipliers"] = lqr.multipliers.tolist()
    out["hinf_multipliers"] = hinf.multipliers.tolist()
    out["filter_spectral_radius"] = of.filter.spectral_radius
    out["conditions_ok"] = all(c["ok"] for c in of.conditions.values())
    # the output feedback's own gamma_min (16) and (17) together: the design's gamma must exceed it
    out["gamma_min_output_feedback"] = gamma_min_output_feedback(
        sys, lin, Q=Q, R=1.0, sigma_w=0.1, sigma_y=1e-3, rtol=1e-2
    ).gamma_min
    sf = TransverseStateFeedback(lqr)
    cert = poincare_certificate(sys, lin, sf, dt=1e-3)
    out["lqr_certificate_radius"] = cert.spectral_radius
    chk = deviation_check(sys, lin, sf, fraction=0.05, returns=8, dt=1e-3, sample_time=2e-3)
    out["lqr_deviation_ratio"], out["lqr_deviation_converged"] = chk.ratio, chk.converged
    ofc = TransverseOutputFeedback(sys, of)
    cert_of = poincare_certificate(sys, lin, ofc, dt=5e-4)
    out["output_feedback_certificate_radius"] = cert_of.spectral_radius
    out["output_feedback_certificate_eigenvalues_abs"] = np.abs(cert_of.eigenvalues).tolist()
    chk_of = deviation_check(sys, lin, ofc, fraction=0.05, returns=8, dt=5e-4, sample_time=1e-3)
    out["output_feedback_deviation_ratio"], out["output_feedback_deviation_converged"] = chk_of.ratio, chk_of.converged
    if verbose:
        for k, v in out.items():
            print(f"{k:44s} {np.round(v, 6) if not isinstance(v, bool) else v}")
    return out


if __name__ == "__main__":
    main()
