"""The report's sections on the studies of ``plant``: the slack study and the long run (tables and findings).

Every number and every yes/no in the text comes from ``metrics.json``'s dict; each finding is one
function returning its paragraph.
"""

from __future__ import annotations

from .claims import CLAIM_SHORT
from .configs import LIGHT_KEY, tonnes
from .runs import SUMMARY_SLACK
from .studies import diverges, slack_verdict
from .text_format import fmt, join, kn, kw_list, pct_above, table

def failed_claims(names: list[str]) -> str:
    """'winch power < PD (3, 10 t); error falls (3 t)' from ``["ilc_peak_winch_power_below_pd@3000", ...]``."""
    if not names:
        return "none"
    groups: dict[str, list[str]] = {}
    for n in names:
        k, _, m = n.partition("@")
        groups.setdefault(k, [])
        if m:
            groups[k].append(tonnes(m))
    return "; ".join(CLAIM_SHORT.get(k, k) + (f" ({', '.join(v)} t)" if v else "") for k, v in groups.items())


# ------------------------------------------------------------------ slack study
def _slack_table_row(r: dict) -> list[str]:
    P, light = r["payloads"], r["payloads"][LIGHT_KEY]
    return [r["label"] if r["key"] == "plant" else f"`{r['key']}`: {r['label']}", r["kind"],
            " / ".join(str(sum(P[m]["ilc_slack"])) for m in P),
            " / ".join(str(P[m]["pd_slack"]) for m in P),
            kn(light["ilc_min_tension"]), kn(light["ideal_min_tension"]),
            f"{fmt(light['pd_max_load_error'])} / {fmt(light['ilc_max_load_error'])}",
            f"{r['n_checks'] - len(r['failed_checks'])}/{r['n_checks']}", failed_claims(r["failed_checks"])]


def slack_section(metrics: dict) -> list[str]:
    """The slack study: what each row changes, its table, and :func:`slack_findings`."""
    rows = metrics["slack_study"]
    head = ["variant", "kind", "ILC slack steps 3 / 7 / 10 t", "PD slack 3 / 7 / 10 t", "ILC min tension 3 t [kN]",
            "ideal min tension 3 t [kN]", f"max load error 3 t PD / ILC {metrics['compare_trial']} [m]",
            "claims met", "claims failed"]
    intro = (
        "The `plant` ILC's cables go slack near the start of its learning trials. Each row changes one choice "
        "of `plant`, runs PD and the ILC at 3, 7 and 10 t, and evaluates the claims of \"What it must show\" "
        f"({rows[0]['n_checks']} checks: four per payload and the payload trend). *law*: a choice eqs. 82-84 leave open "
        "(beta, E, Lambda, T_{-1}, gains), a candidate for `plant`; *diagnostic*: outside those choices, run only "
        "to locate the cause, never adopted. Slack steps are summed over the ILC trials 0-"
        f"{metrics['trials'] - 1}; min tension is over every ILC trial.\n")
    return [intro, table(head, [_slack_table_row(r) for r in rows]) + "\n"] + slack_findings(metrics)


def _slack_answer(by: dict, v: dict) -> str:
    if v["candidates"]:
        return (f"* **Yes**: {', '.join(f'`{k}`' for k in v['candidates'])} keep every cable taut in every "
                "trial at every payload and meet every claim.\n")
    taut = ", ".join(f"`{k}` (fails: {failed_claims(by[k]['failed_checks'])})" for k in v["taut_law"])
    meet = ", ".join(f"`{k}` ({sum(by[k]['payloads'][LIGHT_KEY]['ilc_slack'])} slack steps at 3 t)"
                     for k in v["all_checks_law"])
    return (f"* **No.** None of the {len(v['law'])} configurations within the law's open choices (`plant` "
            "included) keeps every cable taut in every trial at every payload while meeting every claim, so "
            "`plant` is kept as it is. "
            + (f"Taut: {taut}. " if taut else "None of them is taut. ")
            + (f"Meeting every claim, but slack: {meet}." if meet else "") + "\n")


def _inverse_dynamics_finding(idr: dict, c: int) -> str:
    P = idr["payloads"][LIGHT_KEY]
    return (
        f"* **Exact inverse dynamics as T_{{-1}}** (`id`) removes the slack "
        f"({'taut in every trial' if idr['all_taut'] else 'not entirely'}), but then PD alone is already at "
        f"{fmt(P['pd_max_load_error'])} m (3 t) and both controllers command nearly the ideal torques: the ILC's "
        f"trial-{c} peak winch powers differ from PD's by {pct_above(P['ilc_winch_power'], P['pd_winch_power'], 2)} "
        f"({kw_list(P['ilc_winch_power'], 2)} vs {kw_list(P['pd_winch_power'], 2)} kW), a coin flip rather than an "
        "effect, and the comparison has nothing left to show but the learning of the disturbance.\n")


def _cause_finding(pl: dict, ex: dict, metrics: dict) -> str:
    a, b = pl["payloads"][LIGHT_KEY]["ilc_slack"], ex["payloads"][LIGHT_KEY]["ilc_slack"]
    verdict = ("so the unlearnable step 0 is not what slackens the cables" if sum(b) > 0.5 * sum(a)
               else "so the unlearnable step 0 is the main cause")
    gap = metrics["configurations"]["plant"]["payloads"][LIGHT_KEY]["inverse_dynamics_reference"]
    t3, c = pl["payloads"][LIGHT_KEY], metrics["compare_trial"]
    interval = t3["slack_interval_s"]
    return (
        f"* **Cause.** T_j(0) = T_{{-1}}(0) in every trial (e_j(0) = e_dot_j(0) = y_j(0) = 0), so step 0 is "
        f"never learnt. Giving step 0 the exact inverse dynamics (`exact_start`) changes the ILC's slack "
        f"steps at 3 t from {a} to {b} per trial, {verdict}."
        f" The slack is the learning transient of the start-up: gravity feedforward misses the inertial "
        f"force of a reference that starts in motion (winch forces {join(gap['start_inertial_torque'][3:6])} N "
        f"at t = 0, 3 t), which PD leaves as a lag and which the ILC learns over the first trials; the learnt "
        f"correction overshoots on the cable whose ideal tension at the start is lowest "
        f"({kn(t3['ideal_min_tension'])} kN at 3 t), and the ILC's tension goes down to {kn(t3['ilc_min_tension'])} kN"
        + (f" (trial {c}: between t = {interval[0]:.2f} and {interval[1]:.2f} s)" if interval else "") + ".\n")


def _geometry_finding(th: dict, pl: dict) -> str:
    P, base = th["payloads"][LIGHT_KEY], pl["payloads"][LIGHT_KEY]
    return (
        f"* **Geometry** (diagnostic `theta85`, not adopted: the package default is "
        f"{base['luffing_angle_deg']:g} deg): at {P['luffing_angle_deg']:g} deg the ideal "
        f"minimum tension is {kn(P['ideal_min_tension'])} kN (3 t) instead of {kn(base['ideal_min_tension'])} kN, "
        f"and the same law {'stays taut in every trial at every payload' if th['all_taut'] else 'still slackens'} "
        f"(claims met {th['n_checks'] - len(th['failed_checks'])}/{th['n_checks']}; failed: "
        f"{failed_claims(th['failed_checks'])}): "
        + ("the slack is the learning transient meeting the small tension margin at the start of the helix.\n"
           if th["all_taut"] else "a larger margin alone does not remove it.\n"))


def slack_findings(metrics: dict) -> list[str]:
    """The conclusions of the slack study, every number and yes/no from its rows."""
    by = {r["key"]: r for r in metrics["slack_study"]}
    out = [_slack_answer(by, slack_verdict(metrics["slack_study"]))]
    pl = by.get("plant")
    if "id" in by:
        out.append(_inverse_dynamics_finding(by["id"], metrics["compare_trial"]))
    if pl is not None and "exact_start" in by:
        out.append(_cause_finding(pl, by["exact_start"], metrics))
    if pl is not None and "theta85" in by:
        out.append(_geometry_finding(by["theta85"], pl))
    return out


# ------------------------------------------------------------------ long run
def _long_run_finding(r: dict) -> str:
    e = r["max_load_error"]
    k = min(range(len(e)), key=e.__getitem__)
    if diverges(e):
        return (f"* {r['label']}: the error is smallest at trial {k} ({fmt(e[k])} m, beta = {r['beta'][k]:.2f}) "
                f"and then grows to {fmt(e[-1])} m at trial {len(e) - 1} ({r[SUMMARY_SLACK][-1]} slack steps): "
                "**the learning diverges** as beta(j) keeps growing.\n")
    return (f"* {r['label']}: no divergence within {len(e)} trials (smallest error {fmt(e[k])} m at trial "
            f"{k}, {fmt(e[-1])} m at the last; slack steps at the last trial {r[SUMMARY_SLACK][-1]}).\n")


def long_run_section(metrics: dict) -> list[str]:
    """The long run's table (error / slack steps per trial) and whether each learning curve diverges."""
    rows = metrics["long_run"]
    n = len(rows[0]["max_load_error"])
    tab = [[str(j), f"{rows[0]['beta'][j]:.1f}"]
           + [f"{fmt(r['max_load_error'][j])} / {r[SUMMARY_SLACK][j]}" for r in rows] for j in range(n)]
    return ([f"{n} ILC trials at 3 t: max load error [m] / slack steps per trial.\n",
             table(["trial", "beta(j) of `plant`"] + [r["label"] for r in rows], tab) + "\n"]
            + [_long_run_finding(r) for r in rows])
