"""The report's last section: where and why our numbers differ from the paper's, one finding per function.

Every number and every yes/no in the text comes from ``metrics.json``'s dict.
"""

from __future__ import annotations

import math

from .claims import all_checks_hold, winch_power_below_pd
from .configs import HEAVY_KEY, LIGHT, LIGHT_KEY, PAYLOADS, payload_key, tonnes
from .paper_values import PAPER
from .runs import SUMMARY_SLACK
from .studies import diverges
from .text_format import fmt, join, kw_list, pct_above, ratio_range, yes

#: The package's former default luffing angle [deg], a row of the sensitivity table the text explains.
FORMER_DEFAULT_LUFFING_DEG = 70.0

def _paper_configuration_finding(pa: dict, c: int) -> str:
    s = pa["payloads"][LIGHT_KEY]
    e, gains, ideal = s["ilc"]["max_load_error"], s["gains"], s["inverse_dynamics_reference"]
    inertia = ideal["inertia_diag"]
    w_s, w_c = math.sqrt(gains["kp"][0] / inertia[0]), math.sqrt(gains["kp"][3] / inertia[3])
    falls = pa["checks"]["ilc_error_falls_every_trial"][LIGHT_KEY]
    lat_il, lat_pd = s["ilc"]["max_lateral_force"][c], s["pd"]["max_lateral_force"]
    good = all_checks_hold(pa["checks"])
    return (
        f"* **The `paper` configuration {'reproduces the trends' if good else 'does not reproduce the paper'}.** "
        f"With the literal eq. 99 gains (K_p0 = {fmt(gains['kp'][0])} N m/rad on a slewing joint of inertia "
        f"{fmt(inertia[0])} kg m^2, {fmt(gains['kp'][3])} N/m on a cable that moves {fmt(inertia[3])} kg, "
        f"theta = {s['luffing_angle_deg']:g} deg) the loop's natural frequency is {w_s:.2f} rad/s (slewing) and "
        f"{w_c:.2f} rad/s (cables) against a helix of {ideal['helix_angular_rate']:.2f} rad/s: PD (= ILC trial 0) "
        f"misses the 3 t load by {fmt(s['pd']['max_load_error'])} m, and the ILC's error goes {join(e)} m over "
        f"trials 0-{len(e) - 1} ({'falling in every trial' if falls else 'not monotonically'}; trial {c} is "
        f"{e[c] / e[0]:.2f} of trial 0). Its max lateral force at trial {c} is {join(lat_il)} N against PD's "
        f"{join(lat_pd)} N ({'larger' if max(lat_il) > max(lat_pd) else 'smaller'}), and its slack steps per trial "
        f"are {s[SUMMARY_SLACK]['ilc']}. "
        "The learning update, beta(j) (K_p0 e + K_d0 e_dot), is weak against this plant's inertia, so a few "
        "trials cannot converge. The paper does not give its plant's inertias, its theta, or whether its gains "
        "act on a normalised model, so eq. 99's numbers cannot be carried over. We report the run as it is.\n")


def _plant_trends_finding(pl: dict, c: int) -> str:
    s3, ch = pl["payloads"][LIGHT_KEY], pl["checks"]
    e, e10 = s3["ilc"]["max_load_error"], pl["payloads"][HEAVY_KEY]["ilc"]["max_load_error"]
    sweep = [pl["payloads"][payload_key(m)]["ilc"]["max_load_error"][c] for m in PAYLOADS]
    paper_sweep = PAPER["load_error_vs_payload"]
    verdict = ("shows every one of the trends the paper claims" if all_checks_hold(ch)
               else "does not show all the trends the paper claims (see What it must show)")
    return (
        f"* **`plant` {verdict}.** "
        f"3 t: PD {fmt(s3['pd']['max_load_error'])} m, ILC {fmt(e[c])} m at trial {c} "
        f"({fmt(e[c] / s3['pd']['max_load_error'])} of PD), "
        f"{'falling in every trial' if ch['ilc_error_falls_every_trial'][LIGHT_KEY] else 'not falling in every trial'}; "
        f"max lateral force {fmt(max(s3['pd']['max_lateral_force']))} N (PD) vs "
        f"{fmt(max(s3['ilc']['max_lateral_force'][c]))} N (ILC); ILC error vs payload {join(sweep)} m for 3, 7, "
        f"10 t (paper {join(paper_sweep)} m): {sweep[0] / paper_sweep[0]:.2f} of the paper's at 3 t and "
        f"{sweep[2] / paper_sweep[2]:.2f} at 10 t; ours grows {sweep[2] / sweep[0]:.1f}-fold from 3 to 10 t, the "
        f"paper's {paper_sweep[2] / paper_sweep[0]:.1f}-fold. The gains are tuned for 3 t, and a heavier load makes "
        "the same loop slower on the cables, so the learning needs more trials at 10 t (its error at trials "
        f"0-{len(e10) - 1}: {join(e10)} m, "
        + ("still falling at the last trial" if e10[-1] < e10[-2] else "no longer falling at the last trial") + ").\n")


def _sensitivity_power_text(sens: list[dict]) -> str:
    """Where in the sensitivity table the ILC's winch power is not below PD's ("" without the table)."""
    fails = [r for r in sens if not winch_power_below_pd(r["ilc_max_winch_power"], r["pd_max_winch_power"])]
    if fails:
        return (f"in the sensitivity table it fails in {len(fails)} of {len(sens)} rows ("
                + "; ".join(f"theta {r['luffing_angle_deg']:g} deg, omega {r['omega']:g}"
                            + (f", E x {r['robust_gain_scale']:g}" if r["robust_gain_scale"] != 1.0 else "")
                            + f", {tonnes(r['payload_mass'])} t" for r in fails) + ")")
    return f"it holds in all {len(sens)} rows of the sensitivity table" if sens else ""


def _winch_power_finding(pl: dict, metrics: dict) -> str:
    c, s3 = metrics["compare_trial"], pl["payloads"][LIGHT_KEY]
    ideal3 = s3["inverse_dynamics_reference"]
    pd_w, il_w, id_w = s3["pd"]["max_power"][3:6], s3["ilc"]["max_power"][c][3:6], ideal3["max_power"][3:6]
    lift = LIGHT * ideal3["gravity"] * ideal3["max_load_climb_rate"]
    paper_red = [1.0 - a / b for a, b in zip(PAPER["power_ilc"][3:6], PAPER["power_pd"][3:6])]
    sens_txt = _sensitivity_power_text(metrics.get("sensitivity", []))
    paper_w = PAPER["power_ilc"][3:6] + PAPER["power_pd"][3:6]
    all_w = list(pd_w) + list(il_w)
    return (
        "* **Winch power is set by the task more than by the controller.** Lifting the load at "
        f"{ideal3['max_load_climb_rate']:g} m/s takes m g v_z = {lift / 1e3:.0f} kW (3 t) shared by three winches; the "
        f"ideal (inverse-dynamics) peaks along our helix are {kw_list(id_w)} kW "
        f"per winch. PD's peaks are {pct_above(pd_w, id_w)} above them, the ILC's (trial {c}) {pct_above(il_w, id_w)}: "
        "a converged ILC approaches the ideal, and PD, which lags, cannot be far from it either. ILC below PD on "
        f"every winch at 3 t: {yes(pl['checks']['ilc_peak_winch_power_below_pd'][LIGHT_KEY])}, by {pct_above(il_w, pd_w)}"
        + (f"; {sens_txt}" if sens_txt else "") + ". The paper's ILC winch power is "
        f"{100 * min(paper_red):.0f}-{100 * max(paper_red):.0f} % below its PD's (Table 2); ours is "
        f"{-100 * max(a / b - 1 for a, b in zip(il_w, pd_w)):.0f}-{-100 * min(a / b - 1 for a, b in zip(il_w, pd_w)):.0f} % below, "
        f"a much smaller effect. Its absolute winch powers ({min(paper_w):.0f}-{max(paper_w):.0f} kW) "
        f"and ours ({min(all_w) / 1e3:.0f}-{max(all_w) / 1e3:.0f} kW) are of the same order.\n")


def _slewing_power_finding(pl: dict, c: int) -> str:
    s3 = pl["payloads"][LIGHT_KEY]
    sl_pd, sl_il = s3["pd"]["max_power"][0:3], s3["ilc"]["max_power"][c][0:3]
    speed = max(s3["inverse_dynamics_reference"]["max_abs_qdot"][0:3])
    implied = min(1e3 * p / t for p, t in zip(PAPER["power_ilc"][0:3], PAPER["slewing_torque_3t"]))
    ratio = [a / (1e3 * b) for a, b in zip(sl_il, PAPER["power_ilc"][0:3])]
    return (
        f"* **Slewing power: ours is {min(ratio):.2f}-{max(ratio):.2f} times the paper's** (ILC). Ours peaks at "
        f"{kw_list(sl_il, 2)} kW (ILC) and {kw_list(sl_pd, 2)} kW (PD): the helix turns each boom at <= "
        f"{speed:.3f} rad/s. The paper's ILC slewing powers ({join(PAPER['power_ilc'][0:3])} kW) divided by its own "
        f"3 t slewing torques ({join(PAPER['slewing_torque_3t'])} N m) imply >= {implied:.2f} rad/s, "
        f"{implied / speed:.0f} times what our helix needs; we cannot explain them.\n")


def _slewing_torque_finding(pl: dict, c: int) -> str:
    s3, s10 = pl["payloads"][LIGHT_KEY], pl["payloads"][HEAVY_KEY]
    ideal3 = s3["inverse_dynamics_reference"]
    t3, t10 = s3["ilc"]["max_abs_torque"][c][0:3], s10["ilc"]["max_abs_torque"][c][0:3]
    id10 = s10["inverse_dynamics_reference"]["max_abs_torque"][0:3]
    return (
        "* **Slewing torques hardly depend on the payload.** With the IK constraint (a) each cable lies in its "
        "boom's vertical plane, so on the reference the load exerts no moment about the slewing axis, and the "
        f"motors only accelerate boom and turret: the ideal peak is {fmt(max(ideal3['max_abs_torque'][0:3]))} N m at "
        f"3 t and {fmt(max(id10))} N m at 10 t (slewing inertia {fmt(ideal3['inertia_diag'][0])} kg m^2). Ours at "
        f"trial {c}: {join(t3)} N m (3 t) and {join(t10)} N m (10 t, larger tracking errors, hence off-plane "
        f"cable moments). The paper's are also close to each other ({join(PAPER['slewing_torque_3t'])} vs "
        f"{join(PAPER['slewing_torque_10t'])} N m); ours are {ratio_range(t3, PAPER['slewing_torque_3t'])} times "
        f"them at 3 t and {ratio_range(t10, PAPER['slewing_torque_10t'])} at 10 t, which may point to a different "
        "slewing inertia in its model (theta and the boom model are not given).\n")


def _cable_force_finding(pl: dict, c: int) -> str:
    s3, s10 = pl["payloads"][LIGHT_KEY], pl["payloads"][HEAVY_KEY]
    ct3, ct10 = s3["ilc"]["max_cable_tension"][c], s10["ilc"]["max_cable_tension"][c]
    paper_ratio = [a / b for a, b in zip(PAPER["cable_force_3t"], PAPER["cable_force_10t"])]
    return (
        "* **Cable forces** scale with the payload: ours at trial "
        f"{c} are {join(ct3)} N (3 t) and {join(ct10)} N (10 t), a ratio of "
        f"{min(a / b for a, b in zip(ct3, ct10)):.2f}-{max(a / b for a, b in zip(ct3, ct10)):.2f} against the mass ratio "
        f"{s3['payload_mass'] / s10['payload_mass']:.2f} (ideal 3 t peaks "
        f"{join(s3['inverse_dynamics_reference']['max_cable_tension'])} N). Ours are "
        f"{ratio_range(ct10, PAPER['cable_force_10t'])} times the paper's at 10 t and "
        f"{ratio_range(ct3, PAPER['cable_force_3t'])} times at 3 t: the paper's 3 t forces are "
        f"{min(paper_ratio):.2f}-{max(paper_ratio):.2f} of its 10 t ones, so its light-duty cable forces carry a "
        "load-independent part that our model has not (the cables are massless in both).\n")


def _geometry_slack_text(sens: list[dict]) -> str:
    """The sentence on the former default theta from the sensitivity table, if its helix needs a pushing cable."""
    r70 = [r for r in sens if r["luffing_angle_deg"] == FORMER_DEFAULT_LUFFING_DEG and r["payload_mass"] == LIGHT]
    if not (r70 and r70[0]["ideal_min_cable_tension"] < 0):
        return ""
    r = r70[0]
    return (f"At theta = 70 deg (the package default before, sensitivity table) the helix itself would need a "
            f"pushing cable for its first {r['ideal_negative_tension_steps']} control steps (until t = "
            f"{r['ideal_negative_tension_until_s']:.2f} s; ideal minimum tension "
            f"{fmt(r['ideal_min_cable_tension'])} N for 3 t), so a converging controller would have to go slack; ")


def _slack_finding(pl: dict, metrics: dict) -> str:
    c, s3 = metrics["compare_trial"], pl["payloads"][LIGHT_KEY]
    interval = s3["ilc"]["slack_interval_s"][c]
    last = max((w[1] for w in (r["ilc"]["slack_interval_s"][c] for r in pl["payloads"].values()) if w), default=None)
    pd_slack = [r[SUMMARY_SLACK]["pd"] for r in pl["payloads"].values()]
    return (
        f"* **Slack.** {_geometry_slack_text(metrics.get('sensitivity', []))}at the default theta = "
        f"{s3['luffing_angle_deg']:g} deg the ideal minimum tension is "
        f"{fmt(min(s3['inverse_dynamics_reference']['min_cable_tension']))} N for 3 t. The `plant` ILC still has "
        f"{s3[SUMMARY_SLACK]['ilc'][c]} slack steps at trial {c} (3 t)"
        + (f", between t = {interval[0]:.2f} and {interval[1]:.2f} s" if interval else "")
        + (f" (the latest slack step of any payload at trial {c}: t = {last:.2f} s)" if last is not None else "")
        + f"; PD has {join(pd_slack, str)} slack steps at 3 / 7 / 10 t. Cause and remedies: the slack investigation "
        "above. The paper does not report tensions below zero (nor say whether it checked).\n")


def _velocity_error_finding(pl: dict, c: int) -> str:
    s3 = pl["payloads"][LIGHT_KEY]
    v0, v5 = s3["ilc"]["max_joint_velocity_error"][0], s3["ilc"]["max_joint_velocity_error"][c]
    r0 = [a / b for a, b in zip(v0[3:6], PAPER["velocity_error_first"][3:6])]
    r5 = [a / b for a, b in zip(v5[3:6], PAPER["velocity_error_last"][3:6])]
    return (
        "* **Joint and velocity errors** fall like the load error. Our first-trial (PD) cable velocity errors "
        f"({join(v0[3:6])} m/s) are {min(r0):.2f}-{max(r0):.2f} times the paper's first iteration, our trial-{c} ones "
        f"({join(v5[3:6])} m/s) {min(r5):.2f}-{max(r5):.2f} times its fifth iteration"
        + (": our plant-scaled loop is stiffer than the paper's, and our learning converges further in five trials.\n"
           if max(r0) < 1 and max(r5) < 1 else ".\n"))


def _robust_gain_finding(pl: dict, metrics: dict) -> str:
    """How much E changes the ILC's error at 3 t in the sensitivity table ("" without those rows)."""
    s3, c = pl["payloads"][LIGHT_KEY], metrics["compare_trial"]
    e_rows = {r["robust_gain_scale"]: r["ilc_max_load_error"] for r in metrics.get("sensitivity", [])
              if r["luffing_angle_deg"] == s3["luffing_angle_deg"] and r["omega"] == pl["settings"]["omega"]
              and r["payload_mass"] == LIGHT}
    if not e_rows:
        return ""
    spread = (max(e_rows.values()) - min(e_rows.values())) / e_rows.get(1.0, max(e_rows.values()))
    return (
        f"* **Robust term E** changes the ILC's trial-{c} error by {100 * spread:.0f} % between E x "
        f"{min(e_rows):g} and E x {max(e_rows):g} (3 t: "
        + ", ".join(f"E x {k:g}: {fmt(v)} m" for k, v in sorted(e_rows.items())) + "): the disturbance repeats "
        "exactly, so the learnt feedforward cancels it, and E is a bounded correction per trial beside the "
        "feedback terms. It is kept for fidelity to eqs. 82-84 (its role in the paper is robustness to a "
        "non-repetitive part).\n")


def _long_run_divergence_finding(metrics: dict) -> str:
    """Whether the ``plant`` ILC diverges beyond five trials ("" without a long run or if it does not)."""
    if not metrics.get("long_run"):
        return ""
    e = metrics["long_run"][0]["max_load_error"]
    k = min(range(len(e)), key=e.__getitem__)
    if not diverges(e):
        return ""
    return (
        f"* **Beyond the paper's five iterations the `plant` ILC diverges** (long run above): its 3 t error "
        f"is smallest at trial {k} ({fmt(e[k])} m) and {fmt(e[-1])} m at trial {len(e) - 1}. The "
        "paper's condition beta(j+1) > beta(j) lets the learning gain grow without bound, and with a "
        "practically constant beta the same law does not diverge within the long run"
        + ("" if _flat_beta_holds(metrics) else " (**not confirmed here**: it diverges too)")
        + ". The paper shows five iterations only.\n")


def discrepancies(metrics: dict) -> list[str]:
    """The explanations, with the numbers of this run filled in (every number and yes/no from ``metrics``)."""
    if metrics.get("quick"):
        return ["Quick smoke run: no conclusions.\n"]
    cfgs, c = metrics["configurations"], metrics["compare_trial"]
    out = [_paper_configuration_finding(cfgs["paper"], c)] if "paper" in cfgs else []
    pl = cfgs.get("plant")
    if pl is None:
        return out
    out += [_plant_trends_finding(pl, c), _winch_power_finding(pl, metrics), _slewing_power_finding(pl, c),
            _slewing_torque_finding(pl, c), _cable_force_finding(pl, c), _slack_finding(pl, metrics),
            _velocity_error_finding(pl, c), _robust_gain_finding(pl, metrics), _long_run_divergence_finding(metrics)]
    return [x for x in out if x]


def _flat_beta_holds(metrics: dict) -> bool:
    """True if the long run's practically-constant-beta row does not diverge (or is absent)."""
    for r in metrics.get("long_run", []):
        if r["key"] == "beta_flat":
            return not diverges(r["max_load_error"])
    return True
