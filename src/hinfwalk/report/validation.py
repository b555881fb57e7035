"""``validation.md``: the MuJoCo validation (:func:`hinfwalk.experiments.validate.validate`) side by side with the
rigid simulator, the contact-stiffness and soft-impact studies, and the section of report.md that sums it up.

:func:`validation_markdown` reads the validation's summary (the records of
``validation.json``) and nothing else.
"""

from __future__ import annotations

__all__ = ["validation_markdown"]


def _num(v, fmt="{:.4f}", none="–"):
    return none if v is None else fmt.format(v)


def _runs_by_key(s: dict) -> dict:
    """The runs of ``validation.json`` by (controller, start, scenario, engine)."""
    by = {}
    for r in s["runs"]:
        by[(r["controller"], r.get("start"), r.get("scenario"), r["engine"])] = r
    return by


def validation_markdown(s: dict, *, averaged_steps: int, mujoco_version: str) -> tuple[str, str]:
    """``validation.md``'s tables (side by side, contact stiffness, soft impacts) and the section for report.md.

    Parameters
    ----------
    s : dict
        The validation summary (the content of ``validation.json`` without its ``section_markdown``):
        ``runs``, ``comparisons``, ``disagreements``, ``stiffness``, ``stiffness_controller``, ``soft_impacts``,
        ``real_time_factor``, ``acceptance``, ``contact``, ``steps``.
    averaged_steps : int
        The last steps whose mean period and step length the records hold (the section says so).
    mujoco_version : str
        The MuJoCo version the runs were made with (the section names it).

    Returns
    -------
    table : str
        The tables of ``validation.md`` (its first part).
    section : str
        The section "Independent validation on MuJoCo" of report.md (the rest of ``validation.md``).
    """
    by = _runs_by_key(s)
    table = (
        "# Validation on MuJoCo\n\n## Rigid simulator against MuJoCo, side by side\n\n"
        + "\n".join(_comparison_rows(s, by))
        + "\n\n## Contact stiffness\n\n"
        + "\n".join(_stiffness_rows(s))
        + "\n"
    )
    soft_table, soft_text = _soft_markdown(s)
    table += soft_table
    return table, _section_markdown(s, by, soft_text, averaged_steps, mujoco_version)


def _comparison_rows(s: dict, by: dict) -> list[str]:
    """The side-by-side table: one row per controller run and scenario, rigid against MuJoCo."""
    rows = [
        "| controller | start / scenario | rigid | MuJoCo | period rigid (s) | period "
        "MuJoCo (s) | Δ period | step rigid (m) | step MuJoCo (m) | Δ step | θ̇ last "
        "rigid / MuJoCo (rad/s) | peak τ rigid / MuJoCo (N m) | slip (mm) | airborne (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in s["comparisons"]:
        lab = c.get("start") or c.get("scenario")
        r = by[(c["controller"], c.get("start"), c.get("scenario"), "rigid")]
        m = by[(c["controller"], c.get("start"), c.get("scenario"), "mujoco")]
        rows.append(
            f"| {c['controller']} | {lab} | {r['status']} {r['steps']} | "
            f"{m['status']} {m['steps']} | {_num(r['period'])} | {_num(m['period'])} | "
            f"{_num(c['period_diff_pct'], '{:+.2f} %')} | {_num(r['step_length'])} | "
            f"{_num(m['step_length'])} | {_num(c['step_length_diff_pct'], '{:+.2f} %')} | "
            f"{_num(r['poincare_last'], '{:.3f}')} / {_num(m['poincare_last'], '{:.3f}')} | "
            f"{_num(r['peak_torque'], '{:.0f}')} / {_num(m['peak_torque'], '{:.0f}')} | "
            f"{_num(m['stance_slip_mm'], '{:.2f}')} | {_num(m['airborne_ms'], '{:.1f}')} |"
        )
    return rows


def _stiffness_rows(s: dict) -> list[str]:
    """The contact-stiffness table: one row per MuJoCo contact time constant."""
    st = [
        "| timeconst (ms) | timestep (ms) | status | Δ period | Δ step | slip (mm) "
        "| penetration (mm) | peak normal force (N) | airborne (ms) | peak τ (N m) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in s["stiffness"]:
        st.append(
            f"| {1e3 * r['timeconst']:.2f} | {1e3 * r['timestep']:.2f} | "
            f"{r['status']} {r['steps']} | {_num(r['period_diff_pct'], '{:+.3f} %')} | "
            f"{_num(r['step_length_diff_pct'], '{:+.3f} %')} | "
            f"{_num(r['stance_slip_mm'], '{:.3f}')} | {_num(r['max_penetration_mm'], '{:.3f}')} | "
            f"{_num(r['peak_normal_force'], '{:.0f}')} | "
            f"{_num(r['airborne_ms'], '{:.1f}')} | {_num(r['peak_torque'], '{:.0f}')} |"
        )
    return st


def _disagreement_text(s: dict) -> str:
    """The runs on which one engine falls and the other walks, with the reason (or "none")."""
    dis = s["disagreements"]
    return (
        "\n".join(f"  - **{d['controller']} / {d.get('start') or d.get('scenario')}**: {d['why']}" for d in dis)
        if dis
        else "  - none: on every run the two engines agree on the outcome."
    )


def _both_fall_text(s: dict, by: dict) -> str:
    """The runs on which both engines fall, with each engine's end (empty if none)."""
    both_fall = [x for x in s["comparisons"] if x["rigid_status"] == "fall" and x["mujoco_status"] == "fall"]
    if not both_fall:
        return ""
    items = []
    for cmp in both_fall:
        lab = cmp.get("start") or cmp.get("scenario")
        r = by[(cmp["controller"], cmp.get("start"), cmp.get("scenario"), "rigid")]
        m = by[(cmp["controller"], cmp.get("start"), cmp.get("scenario"), "mujoco")]
        items.append(
            f"  - **{cmp['controller']} / {lab}**: rigid after {r['steps']} "
            f"steps ({r['fall_reason']}); MuJoCo after {m['steps']} steps "
            f"({m['fall_reason']}; slip {m['stance_slip_mm']:.1f} mm, airborne {m['airborne_ms']:.0f} ms)."
            + (
                " The rigid simulator stops at the first friction-cone "
                "violation (or pulling stance foot); on MuJoCo the stance "
                "foot slides or leaves the ground instead (the time airborne), "
                "and the walk ends later, when the slip or the "
                "posture is lost."
                if "slipped" in (r["fall_reason"] or "") or "friction" in (r["fall_reason"] or "")
                else ""
            )
        )
    return "- **Both engines fall** (same outcome, different end):\n" + "\n".join(items)


def _torque_text(s: dict, by: dict) -> str:
    """The largest ratio of MuJoCo's peak torque to the rigid simulator's (empty if none)."""
    ratios = []
    for cmp in s["comparisons"]:
        if "start" not in cmp:
            continue
        r = by[(cmp["controller"], cmp["start"], None, "rigid")]
        m = by[(cmp["controller"], cmp["start"], None, "mujoco")]
        if r["peak_torque"] and m["peak_torque"]:
            ratios.append(
                (
                    m["peak_torque"] / r["peak_torque"],
                    cmp["controller"],
                    cmp["start"],
                    r["peak_torque"],
                    m["peak_torque"],
                )
            )
    tq = max(ratios) if ratios else None
    return (
        f"- **Peak torques**: at most {tq[0]:.2f} times the rigid simulator's "
        f"({tq[1]} from the {tq[2]}: {tq[4]:.0f} N m on MuJoCo against {tq[3]:.0f}); "
        "the velocity-feedback controllers (HZD, state feedback) "
        "see velocities in the middle of the soft impact at the first "
        "sample after a touchdown."
        if tq
        else ""
    )


def _airborne_text(s: dict) -> str:
    """The longest time airborne of a controller run on MuJoCo (empty if none)."""
    air = [r for r in s["runs"] if r["engine"] == "mujoco" and "start" in r]
    air_max = max((r["airborne_ms"] or 0.0 for r in air), default=0.0)
    return (
        f"- **Time airborne**: at most {air_max:.1f} ms per {s['steps']}-step "
        "run (micro-bounces of a foot at impacts, both feet off "
        "the ground for a MuJoCo step or a few); no flight phase."
        if air
        else ""
    )


def _gap_note(closes: bool | None) -> str:
    """Whether the gap to the rigid simulator closes with stiffer contact (empty if not measured)."""
    return (
        (
            "The gap closes with stiffer contact."
            if closes
            else "The gap does not close monotonically with stiffer contact."
        )
        if closes is not None
        else ""
    )


def _section_markdown(s: dict, by: dict, soft_text: str, averaged_steps: int, mujoco_version: str) -> str:
    """The section "Independent validation on MuJoCo" of report.md."""
    c = s["contact"]
    a = s["acceptance"]
    rtf = s["real_time_factor"]
    dis_text = _disagreement_text(s)
    both_text = _both_fall_text(s, by)
    torque_text = _torque_text(s, by)
    gaps = ", ".join(
        f"{1e3 * r['timeconst']:g} ms: {_num(r['period_diff_pct'], '{:+.2f} %')} / "
        f"{_num(r['step_length_diff_pct'], '{:+.2f} %')}"
        for r in s["stiffness"]
    )
    air_text = _airborne_text(s)
    gap_note = _gap_note(a["gap_closes_with_stiffer_contact"])
    section = f"""## Independent validation on MuJoCo (soft contact)

The same controllers (compiled updates, one call per 1 ms sample, torques held), sensors, disturbances and terrain
were run on MuJoCo {mujoco_version} with an MJCF generated from RABBIT's parameters (planar root at the hip,
capsule links, rotor inertia as joint armature; mass matrix and potential energy equal to the project's model to
round-off, checked by a test). Contact: time constant {1e3 * c["timeconst"]:g} ms, damping ratio {c["dampratio"]:g},
friction {c["friction"]:g}, {c["cone"]} cone, MuJoCo step {1e3 * c["timestep"]:g} ms, \
feet spheres of {1e3 * c["foot_radius"]:g} mm.
A touchdown is the first MuJoCo step at which the swing foot's normal force exceeds 1 N; the controller learns of it
(contact flag, impact reset of its observer) at the next sample, as on the rigid simulator.

- **Walking**: {a["walked"]}. Period within {_num(a["max_period_diff_pct"], "{:.2f}")} % and step length within
  {_num(a["max_step_length_diff_pct"], "{:.2f}")} % of the rigid simulator (mean of the last {averaged_steps} steps).
- **Why they differ**: MuJoCo's impact lasts a few contact time constants instead of an instant. During it the
  stance foot sinks and slides (it arrives moving forward at about 2 m/s), the controllers already act with the
  new stance labels on a foot not yet at rest, and the impact is slightly elastic. All of these vanish as the
  contact stiffens: period / step-length differences ({s["stiffness_controller"]}, from the orbit) {gaps}.
  {gap_note}
{torque_text}
{air_text}
- **Outcome disagreements** (one engine falls, the other walks):
{dis_text}
{both_text}
{soft_text}
- **Speed**: median real-time factor {_num(rtf["mujoco"], "{:.1f}")}x on MuJoCo against \
{_num(rtf["rigid"], "{:.1f}")}x for the rigid
  simulator on the same walks (the rigid simulator compiles whole chunks of samples to C; MuJoCo steps
  {1e3 * c["timestep"]:g} ms at a time under a Python loop that calls the compiled controller once per sample).
"""
    return section


def _soft_markdown(s: dict) -> tuple[str, str]:
    """The soft-impact table (one row per controller, configuration and start;
    one column per contact) and its summary line.
    """
    rows = s.get("soft_impacts") or []
    if not rows:
        return "", ""
    contacts = sorted({(r["timeconst"], r["dampratio"]) for r in rows})
    head = (
        "| controller | configuration | start | "
        + " | ".join(f"{1e3 * tc:g} ms, ζ {dr:g}" for tc, dr in contacts)
        + " |"
    )
    lines = [head, "|" + "---|" * (3 + len(contacts))]
    keys = []
    for r in rows:
        k = (r["controller"], r["variant"], r["start"])
        if k not in keys:
            keys.append(k)
    by = {(r["controller"], r["variant"], r["start"], r["timeconst"], r["dampratio"]): r for r in rows}
    steps = s.get("steps")
    for k in keys:
        cells = []
        for tc, dr in contacts:
            r = by.get((*k, tc, dr))
            if r is None:
                cells.append("–")
            elif r["status"] == "completed" and r["steps"] == steps:
                cells.append(f"{r['steps']}/{steps}")
            else:
                why = (r["fall_reason"] or r["status"]).split(" at t =")[0]
                cells.append(f"**falls after {r['steps']}**: {why}")
        lines.append(f"| {k[0]} | {k[1]} | {k[2]} | " + " | ".join(cells) + " |")
    bad = [r for r in rows if not (r["status"] == "completed" and r["steps"] == steps)]
    table = (
        "\n## Soft impacts\n\nSteps walked on MuJoCo at each contact "
        "(time constant, damping ratio ζ: 1 is critical, a landing foot "
        "rebounds; 3 is overdamped). The robust full-state controllers "
        "restart their impact-aware reference from the impact map's "
        "prediction (the last measurement before the touchdown through "
        "the rigid impact map), not from the velocities read in the "
        "middle of the soft impact; the observer-based ones reset their estimate through the impact map.\n\n"
        + "\n".join(lines)
        + "\n"
    )
    if bad:
        worst = ", ".join(sorted({f"{r['controller']} ({r['variant']})" for r in bad}))
        text = (
            f"- **Soft impacts**: {len(rows) - len(bad)} of {len(rows)} runs walk {steps} of "
            f"{steps} steps; those that fall: {worst} (validation.md gives each reason)."
        )
    else:
        text = (
            f"- **Soft impacts**: all {len(rows)} runs (every controller, both configurations, both starts, "
            f"contact time constants {', '.join(f'{1e3 * tc:g}' for tc in sorted({c[0] for c in contacts}))} ms, "
            f"damping ratios {', '.join(f'{dr:g}' for dr in sorted({c[1] for c in contacts}))}) "
            f"walk {steps} of {steps} steps."
        )
    return table, text
