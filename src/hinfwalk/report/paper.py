"""``report.md``: each claim of the paper (SPEC section 4) beside what hinfwalk measured."""

from __future__ import annotations

import numpy as np

__all__ = ["write_report", "claims_table"]

REPRODUCED = "reproduced"
NOT = "NOT reproduced"
PARTLY = "partly reproduced"


def _fmt(x, digits=3):
    if x is None:
        return "n/a"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return f"{x:.{digits}g}"


def _run(summary, name):
    return summary["scenarios"].get(name)


def _status(rec):
    if rec is None:
        return "not run"
    if rec["completed"]:
        return f"completed {rec['steps']} steps"
    return f"FELL after {rec['steps']} steps: {rec['fall_reason']}"


def _last(rec, unit: str = "rad/s") -> str:
    """ ", last |Δθ̇| x rad/s" for a run that completed; nothing for a run that fell
    (its last crossing is where the fall interrupted it).
    """
    if rec is None or not rec.get("completed") or rec.get("final_poincare_deviation") is None:
        return ""
    return f", last |Δθ̇| {_fmt(rec['final_poincare_deviation'])} {unit}"


def _verdict(base: str, matches=(), differs=()) -> dict:
    """A verdict with what matches the paper and what differs from it (both shown in report.md)."""
    return {
        "verdict": base,
        "matches": "; ".join(m for m in matches if m),
        "differs": "; ".join(d for d in differs if d),
    }


def _same_magnitude(measured, paper, factor: float = 2.0) -> bool:
    """``measured`` within a factor ``factor`` of ``paper`` (both positive)."""
    return measured is not None and measured > 0 and paper / factor <= measured <= paper * factor


def distinct_count(eigs: np.ndarray, rtol: float = 0.02) -> int:
    """Number of distinct values among ``eigs`` (clusters within ``rtol``)."""
    v = np.sort(np.asarray(eigs))
    count = 1
    for a, b in zip(v[:-1], v[1:]):
        if b - a > rtol * max(abs(b), 1e-12):
            count += 1
    return count


def claims_table(summary: dict, runs: dict | None = None) -> list[dict]:
    """Rows ``{"where", "claim", "paper", "measured", "verdict", "matches", "differs"}``
    for every claim of SPEC section 4.

    ``verdict`` is :data:`REPRODUCED`, :data:`PARTLY` or :data:`NOT` (possibly
    followed by a parenthesis); ``matches`` and ``differs`` say, in words with
    the measured figures, what agrees with the paper and what does not (empty
    when nothing does), so that a "reproduced" is never a bare word.

    Parameters
    ----------
    summary : dict
        The content of ``summary.json``.
    runs : dict, optional
        Not used (the claims are read from ``summary``).

    Returns
    -------
    list of dict
    """
    rows = [
        _claim_gait(summary),
        _claim_gamma_min(summary),
        _claim_riccati(summary),
        _claim_undisturbed(summary),
        _claim_imu(summary),
        _claim_slopes(summary),
        _claim_friction(summary),
        _claim_sample_time(summary),
        _claim_persistent(summary),
        _claim_hinf_vs_pd(summary),
    ]
    return [r for r in rows if r is not None]


def _row(where, claim, paper, measured, verdict: dict) -> dict:
    """One row of :func:`claims_table`."""
    return {"where": where, "claim": claim, "paper": paper, "measured": measured, **verdict}


def _claim_gait(summary: dict) -> dict:
    """The gait's period, step length and speed (§5.4)."""
    g = summary["gait"]
    checks = [
        ("period", g["period"], 0.56, 0.01, "s"),
        ("step length", g["step_length"], 0.45, 0.005, "m"),
        ("speed", g["speed"], 0.80, 0.01, "m/s"),
    ]
    ok = [f"{n} {v:.4g} {u} (paper {p:g})" for n, v, p, tol, u in checks if abs(v - p) < tol]
    bad = [f"{n} {v:.4g} {u} against the paper's {p:g}" for n, v, p, tol, u in checks if abs(v - p) >= tol]
    return _row(
        "§5.4 gait",
        "period, step length, speed",
        "0.56 s, 0.45 m, 0.80 m/s",
        f"{g['period']:.4f} s, {g['step_length']:.4f} m, {g['speed']:.4f} m/s "
        f"(cost {g['cost']:.0f} N²·m·s/m, δ²Ψ = {_fmt(g.get('delta2_psi'))})",
        _verdict(REPRODUCED if not bad else (PARTLY if ok else NOT), ok, bad),
    )


def _claim_gamma_min(summary: dict) -> dict:
    """γ_min of the state feedback and the γ used (§5.4)."""
    gm, gp = summary["gamma_min"], summary["gamma_min_printed"]
    return _row(
        "§5.4 state feedback",
        "γ_min at ε = 0.001, ρ = (1, 200, 10); γ = 10000 used",
        "γ_min ≈ 8000",
        f"γ_min = {gm:.4g} (exact linearization), {gp:.4g} (printed (68)); with C3 (‖ω‖ = "
        f"1 ≤ γ√2/2) γ ≥ {summary['gamma_min_with_C3']:.4g}; γ = {summary['gamma']:.0f} used",
        _verdict(
            NOT + " (orders of magnitude lower; see the notes)"
            if gm < 800
            else (REPRODUCED if _same_magnitude(gm, 8000.0) else NOT),
            [f"γ = {summary['gamma']:.0f} is feasible, as in the paper" if summary["gamma"] > gm else ""],
            [f"γ_min = {gm:.4g}, not ≈ 8000" if not _same_magnitude(gm, 8000.0) else ""],
        ),
    )


def _claim_riccati(summary: dict) -> dict:
    """The Riccati solution P(t) along the period (Fig. 3)."""
    rs = summary["riccati"]["state_feedback"]
    distinct = rs.get("distinct_eigenvalues_mid_period")
    pos, jumps = rs["min_eigenvalue"] > 0, rs["jump_margin"] >= 0
    matches = [
        f"positive definite along the period (λ_min = {rs['min_eigenvalue']:.3g})" if pos else "",
        f"the jump condition at the impacts holds (margin {rs['jump_margin']:.3g})" if jumps else "",
        f"{distinct} distinct eigenvalues at mid-period" if distinct == 4 else "",
    ]
    differs = [
        f"not positive definite (λ_min = {rs['min_eigenvalue']:.3g})" if not pos else "",
        f"jump condition violated (margin {rs['jump_margin']:.3g})" if not jumps else "",
        f"{distinct} distinct eigenvalues at mid-period (2 % clusters), not 4" if distinct not in (None, 4) else "",
        "distinct eigenvalues not counted" if distinct is None else "",
    ]
    return _row(
        "Fig. 3",
        "P(t) positive definite along the period, jumps at the impacts, 4 distinct eigenvalues of 9",
        "positive definite; 4 distinct",
        f"eigenvalues in [{rs['min_eigenvalue']:.3g}, {rs['max_eigenvalue']:.3g}]; "
        f"jump margin λ_min(P(T⁻) − 𝓕ᵀP(0⁺)𝓕) = {rs['jump_margin']:.3g}; "
        + (f"{distinct} distinct at mid-period (2 % clusters)" if distinct is not None else "")
        + f"; closed-loop monodromy spectral radius {rs['spectral_radius']:.4f}",
        _verdict(NOT if not (pos and jumps) else (REPRODUCED if distinct == 4 else PARTLY), matches, differs),
    )


def _claim_undisturbed(summary: dict) -> dict | None:
    """Convergence to the limit cycle from 5 % off the orbit (Figs. 4–6)."""
    r = _run(summary, "undisturbed")
    if r is None:
        return None
    dev = r["poincare_deviation"]
    conv = r["completed"] and len(dev) > 2 and dev[-1] < 0.1 * max(dev[0], 1e-12)
    first = f"first {dev[0]:.3g}, " if dev else ""
    return _row(
        "Figs. 4–6",
        "from 5 % off the orbit: converges to the limit cycle in 18 steps, joints periodic after step 1",
        "converges in 18 steps",
        f"{_status(r)}; |Δθ̇| on the section: {first}after step 1 max {_fmt(r['max_poincare_deviation'])}"
        f"{_last(r)}; closed-loop Poincaré map with the observer: spectral radius "
        f"{_fmt(r.get('spectral_radius'), 4)}",
        _verdict(
            REPRODUCED if conv else NOT,
            [f"converges: |Δθ̇| falls from {dev[0]:.3g} to {dev[-1]:.3g} rad/s in {r['steps']} steps" if conv else ""],
            [
                "" if conv else (f"does not converge ({_status(r)})"),
                "the joints' periodicity after step 1 is shown in Fig. 6, not measured",
            ],
        ),
    )


def _claim_imu(summary: dict) -> dict | None:
    """Stability with IMU noise on q1, 1 % and 10 % (Figs. 8–10)."""
    r1, r10 = _run(summary, "imu_1pct"), _run(summary, "imu_10pct")
    if r1 is None or r10 is None:
        return None
    stable = r1["completed"] and r10["completed"]
    m10 = r10["max_poincare_deviation"]
    same = _same_magnitude(m10, 0.23)
    matches = [
        "both walk their 8 steps" if stable else "",
        f"max |Δθ̇| with 10 % noise {_fmt(m10)} rad/s, the paper's magnitude (0.23)" if same else "",
    ]
    differs = [
        "" if r1["completed"] else f"1 %: {_status(r1)}",
        "" if r10["completed"] else f"10 %: {_status(r10)}",
    ]
    if m10 is None:
        differs.append("no Poincaré crossing after the first impact with 10 % noise")
    elif not same:
        rel = f"{0.23 / m10:.2g}× smaller than" if m10 < 0.23 else f"{m10 / 0.23:.2g}× larger than"
        differs.append(f"max |Δθ̇| with 10 % noise {_fmt(m10)} rad/s, {rel} the paper's 0.23")
    return _row(
        "Figs. 8–10",
        "IMU 1 %: stable after 8 steps; 10 %: max deviation 0.23 rad/s on the Poincaré map",
        "stable; 0.23 rad/s",
        f"1 %: {_status(r1)}, max |Δθ̇| {_fmt(r1['max_poincare_deviation'])} rad/s; "
        f"10 %: {_status(r10)}, max |Δθ̇| {_fmt(m10)} rad/s",
        _verdict(REPRODUCED if stable and same else (PARTLY if stable else NOT), matches, differs),
    )


def _claim_slopes(summary: dict) -> dict | None:
    """The virtual slopes: stability and the return to the cycle (Fig. 12)."""
    sl = [(n, _run(summary, n)) for n in ("slope_5", "slope_m2_10", "slope_alternating_5")]
    if not all(x[1] is not None for x in sl):
        return None
    parts = [f"{n}: {_status(x)}{_last(x)}" for n, x in sl]
    walked = [n for n, x in sl if x["completed"]]
    # back to the cycle once the slope ends (slope_5, slope_m2_10): the last deviation a tenth of the largest
    back = [
        n
        for n, x in sl[:2]
        if x["completed"]
        and x["final_poincare_deviation"] is not None
        and x["max_poincare_deviation"]
        and x["final_poincare_deviation"] < 0.1 * x["max_poincare_deviation"]
    ]
    ms = summary["scenarios"].get("max_slope", {}).get("hinf_output_feedback", {})
    extra = (
        f"; largest single-step slope survived (H∞): up {_fmt(ms.get('up', {}).get('max_deg'))}°, "
        f"down {_fmt(ms.get('down', {}).get('max_deg'))}°"
        if ms
        else ""
    )
    fell = [n for n, x in sl if not x["completed"]]
    not_back = [n for n, _ in sl[:2] if n in walked and n not in back]
    ok = len(walked) == 3 and len(back) == 2
    return _row(
        "Fig. 12",
        "virtual slopes: 5° once; −2° then 10°; alternating ±5°: stable, back to the cycle when the slope ends",
        "all stable",
        "; ".join(parts) + extra,
        _verdict(
            REPRODUCED if ok else (PARTLY if walked else NOT),
            [
                f"{', '.join(walked)} walk 12 steps" if walked else "",
                f"{', '.join(back)} back to the cycle (last |Δθ̇| < 1/10 of the largest)" if back else "",
            ],
            [
                f"{', '.join(fell)} fell" if fell else "",
                f"{', '.join(not_back)} not back to the cycle within 12 steps" if not_back else "",
            ],
        ),
    )


def _claim_friction(summary: dict) -> dict | None:
    """Coulomb friction on the actuated joints (Fig. 13)."""
    r = _run(summary, "friction")
    if r is None:
        return None
    return _row(
        "Fig. 13",
        "Coulomb friction: stable, new orbit",
        "stable, new orbit",
        f"{_status(r)}"
        + (
            f"; settles {_fmt(r['final_poincare_deviation'])} rad/s from the nominal fixed point"
            if r["completed"]
            else ""
        ),
        _verdict(
            REPRODUCED if r["completed"] else NOT,
            [
                f"walks {r['steps']} steps on an orbit {_fmt(r['final_poincare_deviation'])} rad/s from the "
                "nominal fixed point"
                if r["completed"]
                else ""
            ],
            ["" if r["completed"] else _status(r)],
        ),
    )


def _claim_sample_time(summary: dict) -> dict | None:
    """The controller's sample time, 1 ms and 10 ms (Figs. 14–15)."""
    a, b = _run(summary, "sample_1ms"), _run(summary, "sample_10ms")
    if a is None or b is None:
        return None
    ma, mb = a["max_poincare_deviation"], b["max_poincare_deviation"]
    ok = a["completed"] and b["completed"] and (mb or 0) > (ma or 0)
    return _row(
        "Figs. 14–15",
        "sample time 1 ms: no visible deviation; 10 ms: degraded but bounded",
        "1 ms ≈ nominal; 10 ms bounded",
        f"1 ms: {_status(a)}, max |Δθ̇| {_fmt(ma)} rad/s; 10 ms: {_status(b)}, max |Δθ̇| {_fmt(mb)} rad/s",
        _verdict(
            REPRODUCED if ok else NOT,
            [f"both walk; 10 ms deviates more ({_fmt(mb)} vs {_fmt(ma)} rad/s)" if ok else ""],
            [
                "" if a["completed"] else f"1 ms: {_status(a)}",
                "" if b["completed"] else f"10 ms: {_status(b)}",
                "" if ok or not (a["completed"] and b["completed"]) else "10 ms does not deviate more than 1 ms",
            ],
        ),
    )


def _claim_persistent(summary: dict) -> dict | None:
    """Bounded orbit under the persistent disturbances (Figs. 16–17)."""
    h = _run(summary, "persistent_hinf")
    if h is None:
        return None
    return _row(
        "Figs. 16–17",
        "persistent disturbances: bounded orbit near the nominal, estimation error bounded",
        "bounded",
        _status(h),
        _verdict(
            REPRODUCED if h["completed"] else NOT,
            [f"walks {h['steps']} steps, max |Δθ̇| {_fmt(h['max_poincare_deviation'])} rad/s" if h["completed"] else ""],
            ["" if h["completed"] else _status(h)],
        ),
    )


def _claim_hinf_vs_pd(summary: dict) -> dict | None:
    """H∞ against PD under the persistent disturbances, and the 10-step times (Figs. 18–19)."""
    h, p = _run(summary, "persistent_hinf"), _run(summary, "persistent_pd")
    if h is None or p is None:
        return None
    hp, pp = _run(summary, "persistent_hinf_partial"), _run(summary, "persistent_pd_partial")
    txt = f"full disturbances: H∞ {_status(h)}; PD {_status(p)}"
    verdict, matches, differs = NOT, [], []
    if h["completed"] and p["completed"]:
        better = _hinf_better(h, p)
        verdict = REPRODUCED if better else NOT
        (matches if better else differs).append(
            "H∞ closer to the fixed point and lower E after 3 steps"
            if better
            else "H∞ not better than PD on both counts"
        )
    else:
        differs.append(
            "with the full disturbances "
            + ", ".join(f"{n} fell" for n, x in (("H∞", h), ("PD", p)) if not x["completed"])
        )
    if hp is not None and pp is not None:
        txt += (
            ". Variant with 5 N at the hip and the 5 % velocity-estimate error only: "
            f"H∞ {_status(hp)}, max |Δθ̇| {_fmt(hp['max_poincare_deviation'])}, "
            f"E after 3 steps {_fmt(_cte(hp, 3))} rad·s, 10 steps in {_fmt(hp['time_10_steps'])} s; "
            f"PD {_status(pp)}, max |Δθ̇| {_fmt(pp['max_poincare_deviation'])}, "
            f"E after 3 steps {_fmt(_cte(pp, 3))} rad·s, 10 steps in {_fmt(pp['time_10_steps'])} s"
        )
        if verdict == NOT and hp["completed"] and pp["completed"] and _hinf_better(hp, pp):
            verdict = PARTLY + " (on the variant only)"
            matches.append("on the variant, H∞ is closer to the fixed point and has the lower E after 3 steps")
    nominal = 10 * summary["gait"]["period"]
    for n, t, paper in (
        ("nominal", nominal, 5.6),
        ("H∞", h.get("time_10_steps"), 4.6),
        ("PD", p.get("time_10_steps"), 3.69),
    ):
        if t is None:
            differs.append(f"no 10-step time for {n} (paper {paper:g} s)")
        elif abs(t - paper) <= 0.05 * paper:
            matches.append(f"10 steps take {t:.3g} s {n} (paper {paper:g} s)")
        else:
            differs.append(f"10 steps take {t:.3g} s {n}, the paper {paper:g} s")
    return _row(
        "Figs. 18–19",
        "H∞ vs PD: H∞ closer to the fixed point; lower cumulative tracking "
        "error after 3 steps; 10 steps take 5.6 s nominal, 4.6 s H∞, 3.69 s PD",
        "H∞ better; 5.6 / 4.6 / 3.69 s",
        txt + f"; nominal 10 steps: {nominal:.3f} s",
        _verdict(verdict, matches, differs),
    )


def _verdict_cell(r: dict) -> str:
    """``**verdict**``, then what matches and what differs."""
    txt = f"**{_cell(r['verdict'])}**"
    if r.get("matches"):
        txt += f"; matches: {_cell(r['matches'])}"
    if r.get("differs"):
        txt += f"; differs: {_cell(r['differs'])}"
    return txt


def _cell(text) -> str:
    """Table-safe Markdown: a '|' inside a cell would start a new column."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _cte(rec, k):
    c = rec.get("cumulative_tracking_error") or []
    return c[k - 1] if len(c) >= k else None


def _hinf_better(h, p) -> bool:
    ch, cp = _cte(h, 3), _cte(p, 3)
    closer = (h["max_poincare_deviation"] or 0) < (p["max_poincare_deviation"] or np.inf)
    return bool(closer and ch is not None and cp is not None and ch < cp)


def _paper_view(summary: dict) -> dict:
    """The summary as seen through the paper's exact configuration (its runs, slopes and certificates)."""
    view = dict(summary)
    view["scenarios"] = summary.get("scenarios_paper", summary["scenarios"])
    view["certificates"] = summary.get("certificates_paper", summary.get("certificates", {}))
    return view


def _claims_lines(summary: dict, runs=None) -> list[str]:
    lines = ["| where | claim | paper | hinfwalk measured | verdict |", "|---|---|---|---|---|"]
    for r in claims_table(summary, runs):
        cells = [_cell(r[k]) for k in ("where", "claim", "paper", "measured")]
        lines.append(f"| {cells[0]} | {cells[1]} | {cells[2]} | {cells[3]} | {_verdict_cell(r)} |")
    return lines


def _short(rec) -> str:
    if rec is None:
        return "not run"
    if rec["completed"]:
        txt = f"walks {rec['steps']} steps"
    else:
        reason = (rec.get("fall_reason") or "").split(" at t =")[0]
        txt = f"FELL after {rec['steps']} steps ({reason})"
    v = rec.get("contact_violations")
    if v:
        txt += (
            f"; violations: {v['stance_pull']} pulling, {v['stance_slip']} slipping samples, "
            f"{v['impact_impulse']} impulses outside the cone"
        )
    return txt


def _contact_lines(summary: dict) -> list[str]:
    pinned = summary.get("contact_pinned")
    if not pinned:
        return []
    lines = [
        "| scenario | robust, unilateral | robust, pinned | paper, unilateral | paper, pinned |",
        "|---|---|---|---|---|",
    ]
    names = [n for n in summary["scenarios"] if n != "max_slope"]
    for n in names:
        cells = [
            _short(summary["scenarios"].get(n)),
            _short(pinned.get("robust", {}).get(n)),
            _short(summary.get("scenarios_paper", {}).get(n)),
            _short(pinned.get("paper", {}).get(n)),
        ]
        lines.append(f"| {n} | " + " | ".join(_cell(c) for c in cells) + " |")
    return lines


def _robust_lines(summary: dict) -> list[str]:
    """The section "Robust walking": the robust design, its acceptance checks and the robustness tables."""
    return [
        *_robust_design_lines(summary),
        *_acceptance_lines(summary),
        *_max_slope_lines(summary),
        *_measurement_sine_lines(summary),
        *_measurement_bias_lines(summary),
        *_speed_recovery_lines(summary),
        *_gain_profile_lines(summary),
        *_contact_torque_lines(summary),
        *_gamma_of_lines(summary),
    ]


def _robust_design_lines(summary: dict) -> list[str]:
    """The robust default's design, in one paragraph."""
    rd = summary.get("robust_design", {})
    if not rd:
        return []
    return [
        'The robust default (`variant = "robust"`, what a scenario runs unless it says `variant = "paper"`): '
        f"impact-aware reference blended over {rd.get('blend')} of the step, "
        "the jump of (16) for that "
        f'reference (`jump = "{rd.get("jump")}"`), '
        f"contact-aware torque (μ_c = {rd.get('mu_c')}, F_min = "
        f"{rd.get('f_min')} N, |τ| ≤ {rd.get('torque_limit')} N·m), ρ = {tuple(rd.get('rho', ()))}, "
        f"γ = {_fmt(rd.get('gamma'))} (γ_min of the pair: state feedback "
        f"{_fmt(rd.get('gamma_min_state_feedback'))}, output feedback "
        f"{_fmt(rd.get('gamma_min_output_feedback'))}); conditions C1–C4: "
        + ", ".join(f"{k} {'holds' if v['ok'] else 'FAILS'}" for k, v in rd.get("conditions", {}).items())
        + ".",
        "",
    ]


def _acceptance_lines(summary: dict) -> list[str]:
    """The acceptance checks of the robust default, one table."""
    acc = summary.get("acceptance", {})
    checks = [
        ("slope_alternating_5", "alternating −5°/+5° slopes, 12 steps, bounded near the cycle"),
        ("max_slope", "largest single-step slope: ≥ 6° down and ≥ 10° up, ahead of PD and HZD down"),
        (
            "persistent_hinf",
            "persistent disturbances (5 N, +5 % impact map, 0.05 sin(2t) rad, "
            "5 % velocity estimate): 10 steps, closer to nominal than PD",
        ),
    ]
    lines = ["| check | measured | met |", "|---|---|---|"]
    for key, text in checks:
        a = acc.get(key)
        if a is None:
            continue
        if key == "slope_alternating_5":
            m = f"{a['steps']} steps, max |Δθ̇| {_fmt(a['max_poincare_deviation'])} rad/s"
        elif key == "max_slope":
            m = (
                f"H∞ output feedback: down {_fmt(a['down_deg'])}°, up {_fmt(a['up_deg'])}°; "
                f"PD down {_fmt(a['pd_down_deg'])}°, HZD down {_fmt(a['hzd_down_deg'])}°"
            )
        else:
            m = (
                f"H∞: {_short(a['hinf'])}; PD: {_short(a['pd'])}; largest sine amplitude survived (rad): "
                + ", ".join(f"{c} {_fmt(v)}" for c, v in a["largest_sine_survived_rad"].items())
                + (
                    "; H∞ output feedback survives more than PD (same sensors)"
                    if a.get("hinf_survives_more_than_pd")
                    else "; H∞ output feedback survives as much as PD (same sensors; equal at the search's resolution)"
                    if a.get("hinf_survives_at_least_pd")
                    else "; H∞ output feedback does NOT survive as much as PD"
                )
            )
        lines.append(f"| {_cell(text)} | {_cell(m)} | **{'yes' if a['ok'] else 'NO'}** |")
    lines.append("")
    return lines


def _max_slope_lines(summary: dict) -> list[str]:
    """The largest single-step slope survived, per controller and configuration."""
    ms_r, ms_p = summary["scenarios"].get("max_slope", {}), summary.get("scenarios_paper", {}).get("max_slope", {})
    if not ms_r:
        return []
    lines = [
        "Largest single-step virtual slope survived (degrees, 8 steps): "
        "every slope of a 1° scan up to it walks, then bisection to 0.25°; "
        "the reason of the first failure in parentheses:",
        "",
        "| controller | robust up | robust down | paper up | paper down |",
        "|---|---|---|---|---|",
    ]
    for c in ms_r:
        # cell is called at once, for this controller only
        def cell(ms, lab):
            r = ms.get(c, {}).get(lab, {})  # noqa: B023
            return f"{_fmt(r.get('max_deg'))} ({(r.get('fall_reason') or '').split(' at t =')[0] or 'cap'})"

        lines.append(
            f"| {c} | "
            + " | ".join(_cell(x) for x in (cell(ms_r, "up"), cell(ms_r, "down"), cell(ms_p, "up"), cell(ms_p, "down")))
            + " |"
        )
    lines.append("")
    return lines


def _measurement_sine_lines(summary: dict) -> list[str]:
    """The largest measurement-sine amplitude survived, per controller and configuration."""
    sines = summary.get("measurement_sine")
    if not sines:
        return []
    lines = [
        "Largest amplitude a of the measurement disturbance a·sin(2t) rad (on every joint) survived for 10 steps, "
        "with the other persistent disturbances of §5.4.6 at their full size (every amplitude of a 0.01 rad scan "
        "up to it walks; bisection to 0.0025 rad):",
        "",
        "| controller | robust | paper | fall just beyond (robust) |",
        "|---|---|---|---|",
    ]

    def amp(r):
        if not r:
            return "n/a"
        return "falls even without the sine" if r.get("max") is None else _fmt(r.get("max"))

    for c in sines.get("robust", {}):
        r, p = sines["robust"][c], sines.get("paper", {}).get(c, {})
        lines.append(f"| {c} | {amp(r)} | {amp(p)} | {_cell((r.get('fall_reason') or '').split(' at t =')[0])} |")
    lines.append("")
    return lines


def _measurement_bias_lines(summary: dict) -> list[str]:
    """The average speed under a constant measurement bias, per controller and bias."""
    bias = summary.get("measurement_bias")
    if not bias:
        return []
    keys = sorted({k for v in bias.values() for k in v}, key=float)
    lines = [
        "Why the sine is so hard: with a constant bias w on every measured joint the controllers enforce their "
        "virtual constraints on the biased angles, i.e. a different gait (the torso leans by 3w more than "
        f"designed). Average speed of the last 5 of 20 steps (nominal {summary['gait']['speed']:.2f} m/s):",
        "",
        "| controller | " + " | ".join(f"w = {k} rad" for k in keys) + " |",
        "|---|" + "---|" * len(keys),
    ]
    for c, row in bias.items():
        cells = []
        for k in keys:
            r = row.get(k)
            if r is None:
                cells.append("n/a")
            elif r["completed"]:
                cells.append(f"{r['speed']:.2f} m/s" if r["speed"] is not None else "walks")
            else:
                cells.append(f"FELL (step {r['steps']})")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def _speed_recovery_lines(summary: dict) -> list[str]:
    """The steps until the speed recovers after a push or a slope, per controller."""
    rec = summary.get("speed_recovery")
    if not rec:
        return []
    lines = [
        "Speed recovery (steps until the speed of each step stays within 2 % of the "
        f"nominal {rec['nominal_speed']:.3f} m/s; robust default of each controller):",
        "",
        "| controller | after a 10 N·s push at mid-step 1 | after one 5° up-slope step |",
        "|---|---|---|",
    ]
    for c in rec.get("push", {}):
        # cell is called at once, for this controller only
        def cell(kind):
            r = rec.get(kind, {}).get(c)  # noqa: B023
            if r is None:
                return "n/a"
            if not r["completed"]:
                return f"FELL after {r['steps']} steps"
            return f"{r['recovery_steps']} steps" if r["recovery_steps"] is not None else "not within 2 % in 10 steps"

        lines.append(f"| {c} | {cell('push')} | {cell('slope')} |")
    lines.append("")
    return lines


def _gain_profile_lines(summary: dict) -> list[str]:
    """The η gains near the impact relative to mid-step, per design."""
    gp = summary.get("gain_profiles")
    if not gp:
        return []
    lines = [
        "Gains near the impact: the largest η gain of K = B2ᵀP relative to "
        "its mid-step value (at s = t/T = 0.9 and 0.98, and its maximum):",
        "",
        "| design | jump | s = 0.9 | s = 0.98 | max | I gain mid-step |",
        "|---|---|---|---|---|---|",
    ]
    for k, p in gp.items():
        lines.append(
            f"| {k} | {p['jump']} | {p['eta_ratio_0.9']:.2f} | {p['eta_ratio_0.98']:.2f} | "
            f"{p['eta_max_ratio']:.2f} | {p['I_mid']:.3g} |"
        )
    lines.append("")
    return lines


def _contact_torque_lines(summary: dict) -> list[str]:
    """How often and how much the contact-aware torque changed the command, per scenario."""
    acts = [
        (n, r["contact_torque"])
        for n, r in summary["scenarios"].items()
        if n != "max_slope" and r.get("contact_torque")
    ]
    if not acts:
        return []
    lines = [
        "How often and how much the contact-aware torque changed the command (robust default, unilateral contact):",
        "",
        "| scenario | samples changed | share | largest change (N·m) | mean change when acting (N·m) |",
        "|---|---|---|---|---|",
    ]
    for n, a in acts:
        lines.append(
            f"| {n} | {a['samples_acted']} of {a['samples']} | {100 * a['fraction_acted']:.2f} % "
            f"| {a['max_correction']:.3g} | {a['mean_correction_when_acting']:.3g} |"
        )
    lines.append("")
    return lines


def _gamma_of_lines(summary: dict) -> list[str]:
    """γ_min of the output-feedback pair per ρ3, beside the state feedback's."""
    g = summary.get("gamma_min_output_feedback")
    if not g:
        return []
    return [
        "γ_min of the output-feedback pair (16), (17) with the paper's unit measurement "
        f"weight σ_y = {g['sigma_y']} rad (paper: {g['paper']:.0f} at ρ3 = 100): "
        + ", ".join(f"ρ3 = {k}: {_fmt(v, 4)}" for k, v in g["by_rho3"].items())
        + f"; state feedback: {_fmt(summary['gamma_min'], 4)} (paper ≈ 8000).",
        "",
    ]


def _persistent_note(summary: dict) -> str:
    """The plain statement on the persistent disturbances, with the measured figures."""
    bias = summary.get("measurement_bias", {}).get("hinf_output_feedback", {})
    nominal = summary["gait"]["speed"]
    txt = (
        "- **Persistent disturbances (Figs. 16–19).** Not reproduced, in either configuration: from joint positions "
        "alone, disturbed by 0.05 sin(2t) rad (with the 5 N push, the +5 % impact map and the 5 % velocity-estimate "
        "error) no controller walks 10 steps. For a controller that enforces virtual constraints on the measured "
        "angles, a disturbance w on every joint is a slowly varying change of the gait (the torso leans by 3w more "
        "than designed)"
    )
    walked = {float(k): r for k, r in bias.items() if r.get("completed") and r.get("speed")}
    fell = sorted(float(k) for k, r in bias.items() if not r.get("completed"))
    if walked:
        hi = max(walked)
        txt += (
            f": a constant bias of {hi:+g} rad makes the robust H∞ output feedback walk at "
            f"{walked[hi]['speed']:.2f} m/s ({100 * (walked[hi]['speed'] / nominal - 1):+.0f} %)"
        )
        if fell:
            txt += f", and with a bias of {', '.join(f'{b:+g}' for b in fell)} rad it falls (table above)"
    sines = summary.get("measurement_sine", {}).get("robust", {})
    amp = lambda c: (sines.get(c) or {}).get("max")  # noqa: E731
    if sines:
        txt += (
            ". Largest amplitudes survived (rad; robust defaults): H∞ output feedback "
            f"{_fmt(amp('hinf_output_feedback'))}, PD + Luenberger {_fmt(amp('pd_luenberger'))} (both from positions "
            f"only); H∞ state feedback {_fmt(amp('hinf_state_feedback'))}, HZD {_fmt(amp('hzd'))} (both also measure "
            "velocities, which carry the disturbance's rate)"
        )
        if (amp("hinf_state_feedback") or 0) >= 0.05:
            txt += ": with velocities measured, the H∞ state feedback walks the paper's full disturbance set"
    parts = summary.get("persistent_parts") or {}
    if parts:
        walks = [k for k, r in parts.items() if r["completed"]]
        falls = [f"{k} (falls after {r['steps']})" for k, r in parts.items() if not r["completed"]]
        txt += (
            ". Taken apart (robust H∞ output feedback, 10 steps): it walks with "
            + (", ".join(walks) or "none of the variants")
            + (" and falls with " + ", ".join(falls) if falls else "")
        )
        split = {"sine on q1 only", "sine on the joints (q2...) only", "no measurement sine"}
        if split <= set(walks):
            txt += (
                ". So neither the sine on q1 alone nor on the joints alone, nor the forces alone, defeat it: the same "
                "0.05 sin(2t) rad on every measured angle does, with the force and the impact-map error on top. Read "
                "from positions it is a slow (3.1 s period, five steps) change of the whole measured posture (the "
                "measured torso angle q1 + q2 + q3 moves by 0.15 rad, the phase θ = q1 + q2/2 by 0.075 rad), inside "
                "the observer's bandwidth: a position-only estimator cannot tell it from motion"
            )
    return txt + "."


_CHANNEL_LABELS = {
    "hip_force_x": "hip force x",
    "hip_force_y": "hip force y",
    "torso_moment": "torso moment",
    "ankle_moment": "ankle moment",
    "impact_map": "impact map",
    "measurement:1": "q1 measurement",
}


def _estimation_lines(summary: dict) -> list[str]:
    """The estimation diagnosis: one table (steady estimation error, QP prediction vs reality, the run's end)."""
    rows = summary.get("estimation_diagnosis") or []
    if not rows:
        return []
    out = [
        "Every observer-based controller, from the orbit, 10 steps, under one disturbance at a time. Estimation error "
        "x^ − x: the mean of dq1^ − dq1 (the unactuated direction, which the speed loop regulates) and the mean "
        "|error| of every velocity, from the third step on (the steady part); the contact-aware torque's predicted "
        "stance friction ratio against the real one (largest values over the run, and the largest amount by which the "
        "real one exceeded the prediction).",
        "",
        "| disturbance | controller | configuration | end | mean dq1^ − dq1 (rad/s) | mean "
        "\\|dq^ − dq\\| (rad/s) | friction ratio predicted / real, max | real − predicted, max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        vel = [v for k, v in r["mean_abs_error_steady"].items() if k.startswith("d") and v is not None]
        fr = r.get("friction_ratio") or {}
        end = f"{r['steps']} steps" if r["status"] != "fall" else f"falls after {r['steps']}"
        out.append(
            f"| {r['label']} | {r['controller']} | {r['variant']} | {end} | "
            f"{_fmt(r['bias_steady'].get('dq1'))} | {_fmt(float(np.mean(vel)) if vel else None)} | "
            f"{_fmt(fr.get('max_predicted'))} / {_fmt(fr.get('max_real'))} | "
            f"{_fmt(fr.get('max_real_minus_predicted'))} |"
        )
    out += [
        "",
        "![fig_estimation_diagnosis](fig_estimation_diagnosis.png)"
        if "fig_estimation_diagnosis" in summary.get("figures", {})
        else "",
    ]
    return out


def _l2_lines(summary: dict) -> list[str]:
    """Measured finite-horizon L2 gains per physical channel (linearized closed loop), beside gamma."""
    l2 = summary.get("l2_gains") or {}
    if not any(l2.values()):
        return []
    out = [
        "The attenuation the closed loops achieve, measured: the finite-horizon L2 gain over 10 steps of the closed "
        "loop linearized along the orbit (the idealized continuous loop of the theory; the worst-case input found by "
        "Lanczos iterations on the exact adjoint), from each physical disturbance channel to the walking-speed error "
        "θ̇ − θ̇*(θ) (rad/s) and to the virtual-constraint error η (rad). A hip force in N, a torso or ankle moment "
        "in N·m, the impact map's error as a fraction of the post-impact velocities (one value per impact), a q1 "
        "measurement error in rad (position-only controllers). Smaller is better.",
        "",
    ]
    for var in ("robust", "paper"):
        res = l2.get(var) or {}
        items = [(c, r) for c, r in res.items() if r]
        if not items:
            continue
        allc = []
        for _, r in items:
            for c in r["gains"]["speed"]:
                if c not in allc:
                    allc.append(c)
        out += [
            f"**{var} configuration** (speed error per unit; η error in brackets)",
            "",
            "| controller | " + " | ".join(_CHANNEL_LABELS.get(c, c) for c in allc) + " |",
            "|---|" + "---|" * len(allc),
        ]
        for c, r in items:
            cells = []
            for ch in allc:
                g = r["gains"]["speed"].get(ch)
                e = r["gains"].get("eta", {}).get(ch)
                cells.append("–" if g is None else f"{g['gain']:.3g} ({e['gain']:.3g})" if e else f"{g['gain']:.3g}")
            out.append(f"| {c} | " + " | ".join(cells) + " |")
        out.append("")
        checks = [(c, r["nonlinear"]) for c, r in items if r.get("nonlinear")]
        if checks:
            out.append(
                "Check on the nonlinear closed loop (the worst-case hip force at the given peak, continuous loop, from "
                "the orbit): "
                + "; ".join(
                    f"{c}: ratio "
                    + ", ".join(f"{x:.3g} at {a:g} N" for a, x in zip(nl["amplitudes"], nl["ratios"]))
                    + f" (linear {nl['linear']:.3g})"
                    for c, nl in checks
                )
                + "."
            )
            out.append("")
        des = (res.get("hinf_output_feedback") or {}).get("design")
        if des:
            out.append(
                "The H-inf output feedback's own claim (Theorem 1 on the design's "
                "linear model, w = (w_y, w_c) in the design's units σ_y, σ_c, "
                f"to z = (u, ρ3 q_a error), 3 steps): measured L2 gain {des['gain']:.4g} against γ = {des['gamma']:.4g}"
                + (
                    " — the design keeps its claim."
                    if des["gain"] < des["gamma"]
                    else " — **the design exceeds its γ on its own linearization (a defect).**"
                )
            )
            out.append("")
    return out


def write_report(summary: dict, runs: dict | None = None) -> str:
    """The Markdown report.

    Parameters
    ----------
    summary : dict
        The content of ``summary.json``.
    runs : dict, optional
        Passed to :func:`claims_table` (not used there).

    Returns
    -------
    str
    """
    lines = [
        "# hinfwalk: reproduction of Montano et al. (2016), section 5.4",
        "",
        "Every number below was measured by `hinfwalk reproduce` on this machine; `summary.json` holds them all.",
        f"Total time: {summary.get('total_time', float('nan')):.0f} s.",
        "",
        "Two configurations of every controller are run: the **robust default** "
        "(what a scenario runs unless it "
        'sets `variant = "paper"`) and the **paper\'s exact configuration** (`variant = "paper"`). '
        "Both use "
        "realistic contact (a unilateral stance foot with μ = 0.6); the table on the contact model shows what changes "
        "with a pinned stance foot.",
        "",
        "## The paper's claims beside hinfwalk's measurements: robust default",
        "",
        *_claims_lines(summary, runs),
    ]
    if "scenarios_paper" in summary:
        lines += [
            "",
            "## The paper's claims beside hinfwalk's measurements: the paper's exact configuration",
            "",
            *_claims_lines(_paper_view(summary)),
        ]
    robust = _robust_lines(summary) if "acceptance" in summary else []
    if robust:
        lines += ["", "## Robust walking", "", *robust]
    contact = _contact_lines(summary)
    if contact:
        lines += [
            "",
            "## What depends on the contact model",
            "",
            "Unilateral: the stance foot only pushes and only inside the friction cone; a violation is a fall. "
            "Pinned: the stance foot never leaves the ground (forces computed and logged, violations counted, never a "
            "fall).",
            "",
            *contact,
        ]
    est = _estimation_lines(summary)
    if est:
        lines += ["", "## Estimation under persistent disturbances", "", *est]
    l2 = _l2_lines(summary)
    if l2:
        lines += ["", "## Attenuation achieved: L2 gains per physical channel", "", *l2]
    val = summary.get("validation")
    if val and val.get("section_markdown"):
        lines += [
            "",
            val["section_markdown"].strip().replace("\n## ", "\n### ")
            if val["section_markdown"].lstrip().startswith("## ")
            else val["section_markdown"].strip(),
        ]
        files = val.get("files") or {}
        for key in ("figure", "stiffness_figure"):
            if key in files:
                lines += ["", f"![{key}](../validation/{files[key]})"]
    c = summary["conditions"]
    lines += [
        "",
        "## Synthesis",
        "",
        f"- Paper configuration: γ = {summary['gamma']:.0f}, ε = {summary['eps']}, ρ = {tuple(summary['rho'])}, "
        f"ρ3 = {summary['rho3']}, σ_y = {summary['sigma_y']} rad (unit of the measurement disturbance).",
        "- Conditions of Theorem 1: "
        + ", ".join(f"{k} {'holds' if v['ok'] else 'FAILS'}" for k, v in c.items())
        + f" (C4 margins: V {c['C4']['V_margin']:.3g}, W {c['C4']['W_margin']:.3g}).",
        "- Closed-loop Poincaré maps at θ = π/2 (finite differences, idealized continuous loop), robust default: "
        + ", ".join(f"{k} spectral radius {v['spectral_radius']:.4f}" for k, v in summary["certificates"].items())
        + (
            "; paper configuration: "
            + ", ".join(f"{k} {v['spectral_radius']:.4f}" for k, v in summary["certificates_paper"].items())
            if "certificates_paper" in summary
            else ""
        )
        + ".",
        "- Largest single-step virtual slope survived (degrees, first step only): "
        + "; ".join(
            f"{k}: up {_fmt(v['up'].get('max_deg'))}, down {_fmt(v['down'].get('max_deg'))}"
            for k, v in summary["scenarios"].get("max_slope", {}).items()
        )
        + ".",
        "",
        "## Notes on what is not reproduced",
        "",
        "- **γ_min.** The periodic Riccati equation (16) with the jump (23) has a bounded, positive definite, "
        f"stabilizing solution down to γ = {summary['gamma_min']:.3g} (exact transverse linearization; "
        f"{summary['gamma_min_printed']:.3g} with (68)-(70) as printed, whose I-row drops the coupling to η, η̇). "
        "With w_c in N·m and z as in (73), the attenuation is bounded below by the gain from w_c to the control (η'' "
        "= v + J D⁻¹ w_c must be cancelled by v, whose weight in z is 1), which is of order ‖D_T⁻¹‖ ≈ 1, not 10⁴: "
        "nothing in the units of (69), (73) or in the jump condition produces 8000. γ = 10⁴ is used as in the paper; "
        "with γ ≫ γ_min the design is essentially the LQ one (γ⁻² B1 B1ᵀ ≈ 10⁻⁸).",
        _persistent_note(summary),
        "- **Falls.** A run ends as a fall when the stance foot's force leaves the "
        "friction cone (μ = 0.6) or pulls, when an impact impulse leaves the cone, "
        "when the new swing foot does not lift off, or when the hip drops; "
        "the paper says the forces were checked but gives no margins. The reasons are in the table.",
        "",
        "## Figures",
        "",
    ]
    for key, name in summary.get("figures", {}).items():
        if str(name).startswith("FAILED"):
            lines.append(f"- {key}: {name}")
        else:
            lines.append(f"![{key}]({name})")
            lines.append("")
    for key, name in summary.get("animations", {}).items():
        if str(name).startswith("FAILED"):
            lines.append(f"- {key} animation: {name}")
        else:
            lines.append(f"![{key} animation]({name})")
            lines.append("")
    return "\n".join(lines) + "\n"
