"""report.md of the reproduction: every figure the paper reports (MODEL.md s. 8) beside ours.

:data:`PAPER` holds the paper's numbers in our joint order (slewing 1-3, then
cables 1-3); :func:`comparison_rows` pairs each with ours for both
configurations; :func:`render` writes the whole report from ``metrics.json``'s
dict.
"""

from __future__ import annotations

import math

#: The paper's reported figures (MODEL.md s. 8), joint order phi_1..3, l_1..3.
PAPER = {
    # ILC after 5 iterations, max joint errors (Figs. 12-13) [rad, m]
    "joint_error": [0.0046, 0.0038, 0.0015, 0.027, 0.025, 0.024],
    # max velocity errors, first and fifth iteration (Figs. 20-21) [rad/s, m/s]
    "velocity_error_first": [0.0926, 0.1039, 0.0883, 0.9534, 0.8023, 0.7885],
    "velocity_error_last": [0.0092, 0.0131, 0.0122, 0.08912, 0.1233, 0.08507],
    # lateral forces, 3 t, 5th iteration (Figs. 24-25) [N]
    "lateral_pd": [250.39, 348.76, 307.84],
    "lateral_ilc": [78.08, 47.56, 43.27],
    # max cable forces and slewing torques, 5th iteration (Figs. 26-31) [N, N m]
    "cable_force_10t": [7.301e4, 7.451e4, 7.058e4],
    "cable_force_3t": [3.744e4, 3.171e4, 3.056e4],
    "slewing_torque_10t": [3536.0, 2991.0, 3272.0],
    "slewing_torque_3t": [2411.0, 2909.0, 3220.0],
    # max driving power, Table 2 [kW]: slewing motors 1-3 then winches 1-3 (our order)
    "power_ilc": [4.71, 6.10, 6.39, 28.88, 26.74, 30.76],
    "power_pd": [7.99, 6.65, 12.81, 45.85, 56.39, 38.71],
    # max load position error vs payload 3, 7, 10 t (Fig. 34) [m]
    "load_error_vs_payload": [0.0550, 0.1336, 0.2024],
}


def _all_checks_hold(checks: dict) -> bool:
    """Every claim holds: a check is a bool or a {payload: bool} dict."""
    return all(all(v.values()) if isinstance(v, dict) else v for v in checks.values())


def _p(payloads: dict, mass: int) -> dict:
    return payloads[str(mass)]


def _rows_spec():
    """(group, label, unit, paper value, extractor(payloads, compare) -> float)."""
    rows = []
    for i, name in ((3, "l_1"), (4, "l_2"), (5, "l_3"), (0, "phi_1"), (1, "phi_2"), (2, "phi_3")):
        unit = "m" if i >= 3 else "rad"
        rows.append(("Max joint error, ILC 5th iteration, 3 t (Figs. 12-13)", name, unit, PAPER["joint_error"][i],
                     lambda P, c, i=i: _p(P, 3000)["ilc"]["max_joint_error"][c][i]))
    for key, which, trial in (("velocity_error_first", "first iteration", "first"),
                              ("velocity_error_last", "5th iteration", "compare")):
        for i, name in ((3, "l_1"), (4, "l_2"), (5, "l_3"), (0, "phi_1"), (1, "phi_2"), (2, "phi_3")):
            unit = "m/s" if i >= 3 else "rad/s"
            rows.append((f"Max velocity error, ILC {which}, 3 t (Figs. 20-21)", name, unit, PAPER[key][i],
                         lambda P, c, i=i, trial=trial: _p(P, 3000)["ilc"]["max_joint_velocity_error"][0 if trial == "first" else c][i]))
    for i in range(3):
        rows.append(("Max lateral force, PD, 3 t (Fig. 24)", f"crane {i + 1}", "N", PAPER["lateral_pd"][i],
                     lambda P, c, i=i: _p(P, 3000)["pd"]["max_lateral_force"][i]))
    for i in range(3):
        rows.append(("Max lateral force, ILC 5th iteration, 3 t (Fig. 25)", f"crane {i + 1}", "N", PAPER["lateral_ilc"][i],
                     lambda P, c, i=i: _p(P, 3000)["ilc"]["max_lateral_force"][c][i]))
    for mass, key in ((10000, "cable_force_10t"), (3000, "cable_force_3t")):
        for i in range(3):
            rows.append((f"Max cable force, ILC 5th iteration, {mass // 1000} t (Figs. 26-28)", f"cable {i + 1}", "N",
                         PAPER[key][i], lambda P, c, i=i, m=mass: _p(P, m)["ilc"]["max_cable_tension"][c][i]))
    for mass, key in ((10000, "slewing_torque_10t"), (3000, "slewing_torque_3t")):
        for i in range(3):
            rows.append((f"Max slewing torque, ILC 5th iteration, {mass // 1000} t (Figs. 29-31)", f"motor {i + 1}", "N m",
                         PAPER[key][i], lambda P, c, i=i, m=mass: _p(P, m)["ilc"]["max_abs_torque"][c][i]))
    for ctrl, key, label in (("ilc", "power_ilc", "robust ILC 5th iteration"), ("pd", "power_pd", "PD")):
        for i, name in ((3, "winch 1"), (4, "winch 2"), (5, "winch 3"), (0, "slewing 1"), (1, "slewing 2"), (2, "slewing 3")):
            if ctrl == "ilc":
                f = lambda P, c, i=i: _p(P, 3000)["ilc"]["max_power"][c][i] / 1e3  # noqa: E731
            else:
                f = lambda P, c, i=i: _p(P, 3000)["pd"]["max_power"][i] / 1e3  # noqa: E731
            rows.append((f"Max driving power, {label}, 3 t (Table 2, Figs. 32-33)", name, "kW", PAPER[key][i], f))
    for n, mass in enumerate((3000, 7000, 10000)):
        rows.append(("Max load position error, ILC 5th iteration (Fig. 34)", f"{mass // 1000} t", "m",
                     PAPER["load_error_vs_payload"][n], lambda P, c, m=mass: _p(P, m)["ilc"]["max_load_error"][c]))
    return rows


def _fmt(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    a = abs(x)
    if a != 0 and (a >= 1e5 or a < 1e-3):
        return f"{x:.3e}"
    return f"{x:.4g}"


def comparison_rows(metrics: dict) -> list[list[str]]:
    """One row per number the paper reports: quantity, item, unit, paper, then ours and ours/paper per configuration."""
    c = metrics["compare_trial"]
    out = []
    for group, label, unit, paper, f in _rows_spec():
        row = [group, label, unit, _fmt(paper)]
        for cfg in metrics["configurations"].values():
            ours = float(f(cfg["payloads"], c))
            row += [_fmt(ours), _fmt(ours / paper) if paper else "n/a"]
        out.append(row)
    return out


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(x) for x in r) + " |" for r in rows]
    return "\n".join(lines)


def _yes(b: bool) -> str:
    return "yes" if b else "**no**"


def _list(xs, fmt=None) -> str:
    return ", ".join((fmt or _fmt)(x) for x in xs)


def _kn(x: float) -> str:
    return f"{x / 1e3:.1f}"


#: Human-readable names of the claims (keys of ``reproduce_paper.checks``).
def claim_labels(c: int) -> dict:
    return {
        "ilc_error_falls_every_trial": "ILC max load error falls from trial to trial",
        "ilc_error_at_compare_trial_at_most_pd_over_5": f"ILC max load error at trial {c} <= PD's / 5",
        "ilc_lateral_force_below_pd": f"ILC max lateral force below PD's on every crane, trial {c}",
        "ilc_peak_winch_power_below_pd": f"ILC peak winch power below PD's on every winch, trial {c}",
        "ilc_max_load_error_grows_with_payload": f"ILC max load error at trial {c} grows with payload (3, 7, 10 t)",
    }


_SHORT = {
    "ilc_error_falls_every_trial": "error falls",
    "ilc_error_at_compare_trial_at_most_pd_over_5": "error <= PD/5",
    "ilc_lateral_force_below_pd": "lateral force < PD",
    "ilc_peak_winch_power_below_pd": "winch power < PD",
    "ilc_max_load_error_grows_with_payload": "error grows with payload",
}


def _failed(names: list[str]) -> str:
    """'winch power < PD (3, 10 t); error falls (3 t)' from ['ilc_peak_winch_power_below_pd@3000', ...]."""
    if not names:
        return "none"
    groups: dict[str, list[str]] = {}
    for n in names:
        k, _, m = n.partition("@")
        groups.setdefault(k, [])
        if m:
            groups[k].append(f"{int(m) / 1000:g}")
    return "; ".join(_SHORT.get(k, k) + (f" ({', '.join(v)} t)" if v else "") for k, v in groups.items())


def _angle(cfg: dict) -> float:
    return next(iter(cfg["payloads"].values()))["luffing_angle_deg"]


def render(metrics: dict, figures: list[str]) -> str:
    """The whole report.md."""
    cfgs = metrics["configurations"]
    names = list(cfgs)
    c = metrics["compare_trial"]
    n = metrics["trials"]
    L = []
    L.append("# Reproduction: robust ILC vs PD on the CPMMC (Qian, Zi & Ding, Nonlinear Dyn. 2015)\n")
    cpu = metrics.get("cpu_count")
    L.append(f"Generated by `{metrics['command']}` (seed {metrics['seed']}; the disturbance is repetitive and "
             "there is no noise, so the seed only seeds each experiment's first reset and the runs are "
             f"deterministic). {n} ILC trial(s) per run, trial length {metrics['duration_s']} s, payloads "
             f"{', '.join(f'{m / 1000:g} t' for m in metrics['payloads_kg'])}. Wall time {metrics['wall_time_s']} s "
             f"({metrics['simulation_time_s']} s of simulation, the rest figures and report)"
             + (f", {cpu}-core machine" if cpu else "")
             + ", warm numba cache (a cold cache adds the one-off compilation of the kernels)."
             + (" **Quick smoke run: the numbers below mean nothing.**" if metrics.get("quick") else "") + "\n")
    L.append(f"Trial numbering: trial 0 is the ILC's first run (no memory: T_{{-1}} and beta(0) = 1, identical to "
             f"PD); the paper's \"5th iteration\" is our trial {c}, after five learning updates (Fig. 25's caption "
             "calls it the sixth). PD is run once per payload: its trials would all be the same. Every run "
             f"completes: env kwargs `{metrics['env_kwargs']}`; slack steps are counted, not fatal.\n")

    # ------------------------------------------------------------ settings
    L.append("## Configurations\n")
    keys = ["gains", "omega", "zeta", "gain_payload_mass", "luffing_angle_deg", "feedforward", "beta_slope",
            "robust_gain", "lam"]
    rows = []
    for k in keys:
        vals = []
        for name in names:
            v = cfgs[name]["settings"].get(k)
            if k == "luffing_angle_deg":
                used = _angle(cfgs[name])
                v = f"{used:g} (env default)" if v is None else f"{used:g}"
            if k == "robust_gain":
                E = cfgs[name]["payloads"]["3000"]["gains"]["robust_gain"]
                v = f"{_fmt(E[0])} N m slewing, {_fmt(E[3])} N winch" + (" (default)" if v is None else "")
            if k in ("omega", "zeta", "gain_payload_mass") and cfgs[name]["settings"]["gains"] == "paper":
                v = "(unused: eq. 99)"
            vals.append(str(v))
        rows.append([k] + vals)
    g = {x: cfgs[x]["payloads"]["3000"]["gains"] for x in names}
    inertia = {x: cfgs[x]["payloads"]["3000"]["inverse_dynamics_reference"]["inertia_diag"] for x in names}
    rows.append(["K_p0 (slewing, cable) [N m/rad, N/m]"] + [f"{_fmt(g[x]['kp'][0])}, {_fmt(g[x]['kp'][3])}" for x in names])
    rows.append(["K_d0 (slewing, cable) [N m s/rad, N s/m]"] + [f"{_fmt(g[x]['kd'][0])}, {_fmt(g[x]['kd'][3])}" for x in names])
    rows.append(["I = diag M(q_d(0)), 3 t (slewing, cable) [kg m^2, kg]"]
                + [f"{_fmt(inertia[x][0])}, {_fmt(inertia[x][3])}" for x in names])
    rows.append(["sqrt(K_p0 / I), 3 t (slewing, cable) [rad/s]"]
                + [f"{_fmt(math.sqrt(g[x]['kp'][0] / inertia[x][0]))}, {_fmt(math.sqrt(g[x]['kp'][3] / inertia[x][3]))}"
                   for x in names])
    L.append(_table(["setting"] + [f"`{x}`" for x in names], rows) + "\n")
    L.append("beta(j) = 1 + beta_slope j; T_{-1} = the feedforward along q_d; PD = T_{-1} + K_p0 e + K_d0 e_dot "
             "with the same gains and feedforward.\n")
    for name in names:
        L.append(f"* `{name}`: {cfgs[name]['settings']['title']}. {cfgs[name]['settings']['why']}\n")

    # ------------------------------------------------------------ headline
    L.append("## Max load position error per trial [m]\n")
    head = ["config", "payload", "PD"] + [f"ILC {j}" for j in range(n)] + [f"ILC {c} / PD"]
    rows = []
    for name in names:
        for key, s in cfgs[name]["payloads"].items():
            e = s["ilc"]["max_load_error"]
            rows.append([name, f"{int(key) / 1000:g} t", _fmt(s["pd"]["max_load_error"])] + [_fmt(x) for x in e]
                        + [_fmt(e[c] / s["pd"]["max_load_error"])])
    L.append(_table(head, rows) + "\n")
    L.append("Slack steps (control steps with a cable tension < 0 at some RK4 stage) per trial:\n")
    head = ["config", "payload", "PD"] + [f"ILC {j}" for j in range(n)] + ["ideal (inverse dynamics along q_d)"]
    rows = []
    for name in names:
        for key, s in cfgs[name]["payloads"].items():
            ideal = s["inverse_dynamics_reference"]
            rows.append([name, f"{int(key) / 1000:g} t", str(s["slack_events"]["pd"])]
                        + [str(x) for x in s["slack_events"]["ilc"]]
                        + [f"min tension {_fmt(min(ideal['min_cable_tension']))} N, "
                           f"{max(ideal['negative_tension_steps'])} steps < 0"])
    L.append(_table(head, rows) + "\n")
    L.append("Trial 0 of the ILC against the PD run (largest |tau difference| over the trial, all payloads): "
             + ", ".join(f"`{x}` {_fmt(max(s['ilc_trial0_minus_pd_max_abs_tau'] for s in cfgs[x]['payloads'].values()))}"
                         for x in names) + " [N m, N].\n")

    # --------------------------------------------------------------- checks
    L.append("## What it must show\n")
    L.append("The paper makes the first four claims for 3 t; we check every payload (3 t / 7 t / 10 t).\n")
    rows = []
    for k, label in claim_labels(c).items():
        cells = []
        for x in names:
            v = cfgs[x]["checks"][k]
            cells.append(" / ".join(_yes(b) for b in v.values()) if isinstance(v, dict) else _yes(v))
        rows.append([label] + cells)
    L.append(_table(["claim"] + [f"`{x}`" for x in names], rows) + "\n")

    # ----------------------------------------------------------- comparison
    L.append("## Every figure the paper reports, beside ours\n")
    L.append(f"Ours: the maximum over the trial of |.|; ILC at trial {c}, PD its single run. Cable force = "
             "tension = minus the winch's total generalized force (control plus disturbance); slewing torque = the "
             "applied control torque; power = |tau_j q_dot_j| of the applied control.\n")
    head = ["quantity", "item", "unit", "paper"]
    for x in names:
        head += [f"ours `{x}`", f"ours/paper `{x}`"]
    L.append(_table(head, comparison_rows(metrics)) + "\n")

    # ---------------------------------------------------------- sensitivity
    if metrics.get("sensitivity"):
        L.append("## Sensitivity of the plant configuration to its free choices\n")
        L.append(f"Luffing angle theta, gain frequency omega (gains tuned for 3 t) and robust gain E (as a multiple "
                 f"of the default), ILC trial {c} vs PD; everything else as `plant`.\n")
        head = ["theta [deg]", "omega [rad/s]", "E / default", "payload", "ideal min tension [N]",
                "max load error PD / ILC [m]", "max lateral force PD / ILC [N]",
                "peak winch power PD [kW]", "peak winch power ILC [kW]", "ILC winch power below PD", "slack steps PD / ILC"]
        rows = []
        for r in metrics["sensitivity"]:
            rows.append([f"{r['luffing_angle_deg']:g}", f"{r['omega']:g}", f"{r['robust_gain_scale']:g}",
                         f"{r['payload_mass'] / 1000:g} t", _fmt(r["ideal_min_cable_tension"]),
                         f"{_fmt(r['pd_max_load_error'])} / {_fmt(r['ilc_max_load_error'])}",
                         f"{_fmt(r['pd_max_lateral_force'])} / {_fmt(r['ilc_max_lateral_force'])}",
                         ", ".join(f"{p / 1e3:.1f}" for p in r["pd_max_winch_power"]),
                         ", ".join(f"{p / 1e3:.1f}" for p in r["ilc_max_winch_power"]),
                         _yes(_power_below(r)), f"{r['pd_slack_events']} / {r['ilc_slack_events']}"])
        L.append(_table(head, rows) + "\n")

    # ----------------------------------------------------------- slack study
    if metrics.get("slack_study"):
        L.append("## Slack investigation: can the law keep every cable taut?\n")
        L += slack_section(metrics)
    if metrics.get("long_run"):
        L.append("## Long run: more trials than the paper shows (3 t)\n")
        L += long_run_section(metrics)

    # ---------------------------------------------------------- discrepancies
    L.append("## Where and why our numbers differ\n")
    L += discrepancies(metrics)

    # --------------------------------------------------------------- figures
    L.append("## Figures\n")
    for f in figures:
        L.append(f"![{f}]({f})\n")
    return "\n".join(L)


def _flat_ok(metrics: dict) -> bool:
    """True if the long run's practically-constant-beta row does not diverge (or is absent)."""
    for r in metrics.get("long_run", []):
        if r["key"] == "beta_flat":
            e = r["max_load_error"]
            return not e[-1] > 2.0 * min(e)
    return True


def _power_below(r: dict) -> bool:
    return all(a < b for a, b in zip(r["ilc_max_winch_power"], r["pd_max_winch_power"]))


def _ratio_range(values, ref) -> str:
    """'a-b': the range of v / r over the items."""
    r = [v / p for v, p in zip(values, ref)]
    return f"{min(r):.2f}-{max(r):.2f}"


def _pct_above(values, ref) -> str:
    """'a to b %': the range of 100 (v / r - 1) over the items."""
    d = [100.0 * (v / r - 1.0) for v, r in zip(values, ref)]
    return f"{min(d):+.0f} to {max(d):+.0f} %"


def _pct_above_fine(values, ref) -> str:
    d = [100.0 * (v / r - 1.0) for v, r in zip(values, ref)]
    return f"{min(d):+.2f} to {max(d):+.2f} %"


# ------------------------------------------------------------------ slack study
def slack_verdict(rows: list[dict]) -> dict:
    """Which rows of the slack study are taut, meet every claim, or both (law rows and diagnostics apart)."""
    law = [r for r in rows if r["kind"] == "law"]
    return {
        "law": [r["key"] for r in law],
        "taut_law": [r["key"] for r in law if r["all_taut"]],
        "all_checks_law": [r["key"] for r in law if r["all_checks"]],
        "candidates": [r["key"] for r in law if r["all_taut"] and r["all_checks"]],
        "taut_diagnostic": [r["key"] for r in rows if r["kind"] != "law" and r["all_taut"]],
    }


def slack_section(metrics: dict) -> list[str]:
    rows = metrics["slack_study"]
    c = metrics["compare_trial"]
    by = {r["key"]: r for r in rows}
    out = [
        "The `plant` ILC's cables go slack near the start of its learning trials. Each row changes one choice "
        "of `plant`, runs PD and the ILC at 3, 7 and 10 t, and evaluates the claims of \"What it must show\" "
        f"({rows[0]['n_checks']} checks: four per payload and the payload trend). *law*: a choice eqs. 82-84 leave open "
        "(beta, E, Lambda, T_{-1}, gains), a candidate for `plant`; *diagnostic*: outside those choices, run only "
        "to locate the cause, never adopted. Slack steps are summed over the ILC trials 0-"
        f"{metrics['trials'] - 1}; min tension is over every ILC trial.\n"]
    head = ["variant", "kind", "ILC slack steps 3 / 7 / 10 t", "PD slack 3 / 7 / 10 t", "ILC min tension 3 t [kN]",
            "ideal min tension 3 t [kN]", f"max load error 3 t PD / ILC {c} [m]", "claims met", "claims failed"]
    tab = []
    for r in rows:
        P = r["payloads"]
        n_ok = r["n_checks"] - len(r["failed_checks"])
        tab.append([r["label"] if r["key"] == "plant" else f"`{r['key']}`: {r['label']}", r["kind"],
                    " / ".join(str(sum(P[m]["ilc_slack"])) for m in P),
                    " / ".join(str(P[m]["pd_slack"]) for m in P),
                    _kn(P["3000"]["ilc_min_tension"]), _kn(P["3000"]["ideal_min_tension"]),
                    f"{_fmt(P['3000']['pd_max_load_error'])} / {_fmt(P['3000']['ilc_max_load_error'])}",
                    f"{n_ok}/{r['n_checks']}", _failed(r["failed_checks"])])
    out.append(_table(head, tab) + "\n")
    out += slack_findings(metrics)
    return out


def slack_findings(metrics: dict) -> list[str]:
    """The conclusions of the slack study, every number and yes/no from its rows."""
    rows = metrics["slack_study"]
    c = metrics["compare_trial"]
    by = {r["key"]: r for r in rows}
    v = slack_verdict(rows)
    out = []
    if v["candidates"]:
        out.append(f"* **Yes**: {', '.join(f'`{k}`' for k in v['candidates'])} keep every cable taut in every "
                   "trial at every payload and meet every claim.\n")
    else:
        taut = ", ".join(f"`{k}` (fails: {_failed(by[k]['failed_checks'])})" for k in v["taut_law"])
        meet = ", ".join(f"`{k}` ({sum(by[k]['payloads']['3000']['ilc_slack'])} slack steps at 3 t)"
                         for k in v["all_checks_law"])
        out.append(f"* **No.** None of the {len(v['law'])} configurations within the law's open choices (`plant` "
                   "included) keeps every cable taut in every trial at every payload while meeting every claim, so "
                   "`plant` is kept as it is. "
                   + (f"Taut: {taut}. " if taut else "None of them is taut. ")
                   + (f"Meeting every claim, but slack: {meet}." if meet else "") + "\n")
    idr = by.get("id")
    if idr is not None:
        P = idr["payloads"]["3000"]
        out.append(
            f"* **Exact inverse dynamics as T_{{-1}}** (`id`) removes the slack "
            f"({'taut in every trial' if idr['all_taut'] else 'not entirely'}), but then PD alone is already at "
            f"{_fmt(P['pd_max_load_error'])} m (3 t) and both controllers command nearly the ideal torques: the ILC's "
            f"trial-{c} peak winch powers differ from PD's by {_pct_above_fine(P['ilc_winch_power'], P['pd_winch_power'])} "
            f"({_list([p / 1e3 for p in P['ilc_winch_power']], lambda x: f'{x:.2f}')} vs "
            f"{_list([p / 1e3 for p in P['pd_winch_power']], lambda x: f'{x:.2f}')} kW), a coin flip rather than an "
            "effect, and the comparison has nothing left to show but the learning of the disturbance.\n")
    pl, ex = by.get("plant"), by.get("exact_start")
    if pl is not None and ex is not None:
        a = pl["payloads"]["3000"]["ilc_slack"]
        b = ex["payloads"]["3000"]["ilc_slack"]
        verdict = ("so the unlearnable step 0 is not what slackens the cables" if sum(b) > 0.5 * sum(a)
                   else "so the unlearnable step 0 is the main cause")
        out.append(
            f"* **Cause.** T_j(0) = T_{{-1}}(0) in every trial (e_j(0) = e_dot_j(0) = y_j(0) = 0), so step 0 is "
            f"never learnt. Giving step 0 the exact inverse dynamics (`exact_start`) changes the ILC's slack "
            f"steps at 3 t from {a} to {b} per trial, {verdict}.")
        gap = metrics["configurations"]["plant"]["payloads"]["3000"]["inverse_dynamics_reference"]
        t3 = pl["payloads"]["3000"]
        out[-1] += (
            f" The slack is the learning transient of the start-up: gravity feedforward misses the inertial "
            f"force of a reference that starts in motion (winch forces {_list(gap['start_inertial_torque'][3:6])} N "
            f"at t = 0, 3 t), which PD leaves as a lag and which the ILC learns over the first trials; the learnt "
            f"correction overshoots on the cable whose ideal tension at the start is lowest "
            f"({_kn(t3['ideal_min_tension'])} kN at 3 t), and the ILC's tension goes down to {_kn(t3['ilc_min_tension'])} kN"
            + (f" (trial {c}: between t = {t3['slack_interval_s'][0]:.2f} and {t3['slack_interval_s'][1]:.2f} s)"
               if t3["slack_interval_s"] else "") + ".\n")
    th = by.get("theta85")
    if th is not None and pl is not None:
        P = th["payloads"]["3000"]
        out.append(
            f"* **Geometry** (diagnostic `theta85`, not adopted: the package default is "
            f"{pl['payloads']['3000']['luffing_angle_deg']:g} deg): at {P['luffing_angle_deg']:g} deg the ideal "
            f"minimum tension is {_kn(P['ideal_min_tension'])} kN (3 t) instead of {_kn(pl['payloads']['3000']['ideal_min_tension'])} kN, and the same law "
            f"{'stays taut in every trial at every payload' if th['all_taut'] else 'still slackens'} "
            f"(claims met {th['n_checks'] - len(th['failed_checks'])}/{th['n_checks']}; failed: {_failed(th['failed_checks'])}): "
            + ("the slack is the learning transient meeting the small tension margin at the start of the helix.\n"
               if th["all_taut"] else "a larger margin alone does not remove it.\n"))
    return out


def long_run_section(metrics: dict) -> list[str]:
    rows = metrics["long_run"]
    out = [f"{len(rows[0]['max_load_error'])} ILC trials at 3 t: max load error [m] / slack steps per trial.\n"]
    head = ["trial", "beta(j) of `plant`"] + [r["label"] for r in rows]
    tab = []
    for j in range(len(rows[0]["max_load_error"])):
        tab.append([str(j), f"{rows[0]['beta'][j]:.1f}"]
                   + [f"{_fmt(r['max_load_error'][j])} / {r['slack_events'][j]}" for r in rows])
    out.append(_table(head, tab) + "\n")
    for r in rows:
        e = r["max_load_error"]
        k = min(range(len(e)), key=e.__getitem__)
        if e[-1] > 2.0 * e[k]:
            out.append(f"* {r['label']}: the error is smallest at trial {k} ({_fmt(e[k])} m, beta = {r['beta'][k]:.2f}) "
                       f"and then grows to {_fmt(e[-1])} m at trial {len(e) - 1} ({r['slack_events'][-1]} slack steps): "
                       "**the learning diverges** as beta(j) keeps growing.\n")
        else:
            out.append(f"* {r['label']}: no divergence within {len(e)} trials (smallest error {_fmt(e[k])} m at trial "
                       f"{k}, {_fmt(e[-1])} m at the last; slack steps at the last trial {r['slack_events'][-1]}).\n")
    return out


# ---------------------------------------------------------------- discrepancies
def discrepancies(metrics: dict) -> list[str]:
    """The explanations, with the numbers of this run filled in (every number and yes/no from ``metrics``)."""
    cfgs = metrics["configurations"]
    c = metrics["compare_trial"]
    out = []
    if metrics.get("quick"):
        out.append("Quick smoke run: no conclusions.\n")
        return out
    pa, pl = cfgs.get("paper"), cfgs.get("plant")
    if pa is not None:
        s = pa["payloads"]["3000"]
        e = s["ilc"]["max_load_error"]
        gains = s["gains"]
        ideal = s["inverse_dynamics_reference"]
        inertia = ideal["inertia_diag"]
        w_s, w_c = math.sqrt(gains["kp"][0] / inertia[0]), math.sqrt(gains["kp"][3] / inertia[3])
        ch = pa["checks"]
        falls = ch["ilc_error_falls_every_trial"]["3000"]
        lat_il, lat_pd = s["ilc"]["max_lateral_force"][c], s["pd"]["max_lateral_force"]
        lat_up = max(lat_il) > max(lat_pd)
        slack = s["slack_events"]["ilc"]
        good = _all_checks_hold(ch)
        out.append(
            f"* **The `paper` configuration {'reproduces the trends' if good else 'does not reproduce the paper'}.** "
            f"With the literal eq. 99 gains (K_p0 = {_fmt(gains['kp'][0])} N m/rad on a slewing joint of inertia "
            f"{_fmt(inertia[0])} kg m^2, {_fmt(gains['kp'][3])} N/m on a cable that moves {_fmt(inertia[3])} kg, "
            f"theta = {s['luffing_angle_deg']:g} deg) the loop's natural frequency is {w_s:.2f} rad/s (slewing) and "
            f"{w_c:.2f} rad/s (cables) against a helix of {ideal['helix_angular_rate']:.2f} rad/s: PD (= ILC trial 0) "
            f"misses the 3 t load by {_fmt(s['pd']['max_load_error'])} m, and the ILC's error goes {_list(e)} m over "
            f"trials 0-{len(e) - 1} ({'falling in every trial' if falls else 'not monotonically'}; trial {c} is "
            f"{e[c] / e[0]:.2f} of trial 0). Its max lateral force at trial {c} is {_list(lat_il)} N against PD's "
            f"{_list(lat_pd)} N ({'larger' if lat_up else 'smaller'}), and its slack steps per trial are {slack}. "
            "The learning update, beta(j) (K_p0 e + K_d0 e_dot), is weak against this plant's inertia, so a few "
            "trials cannot converge. The paper does not give its plant's inertias, its theta, or whether its gains "
            "act on a normalised model, so eq. 99's numbers cannot be carried over. We report the run as it is.\n")
    if pl is None:
        return out
    s3, s10 = pl["payloads"]["3000"], pl["payloads"]["10000"]
    ch = pl["checks"]
    e = s3["ilc"]["max_load_error"]
    ideal3 = s3["inverse_dynamics_reference"]
    sweep = [pl["payloads"][k]["ilc"]["max_load_error"][c] for k in ("3000", "7000", "10000")]
    paper_sweep = PAPER["load_error_vs_payload"]
    e10 = s10["ilc"]["max_load_error"]
    good = _all_checks_hold(ch)
    out.append(
        f"* **`plant` {'shows every one of the trends the paper claims' if good else 'does not show all the trends the paper claims (see What it must show)'}.** "
        f"3 t: PD {_fmt(s3['pd']['max_load_error'])} m, ILC {_fmt(e[c])} m at trial {c} "
        f"({_fmt(e[c] / s3['pd']['max_load_error'])} of PD), "
        f"{'falling in every trial' if ch['ilc_error_falls_every_trial']['3000'] else 'not falling in every trial'}; "
        f"max lateral force {_fmt(max(s3['pd']['max_lateral_force']))} N (PD) vs "
        f"{_fmt(max(s3['ilc']['max_lateral_force'][c]))} N (ILC); ILC error vs payload {_list(sweep)} m for 3, 7, "
        f"10 t (paper {_list(paper_sweep)} m): {sweep[0] / paper_sweep[0]:.2f} of the paper's at 3 t and "
        f"{sweep[2] / paper_sweep[2]:.2f} at 10 t; ours grows {sweep[2] / sweep[0]:.1f}-fold from 3 to 10 t, the "
        f"paper's {paper_sweep[2] / paper_sweep[0]:.1f}-fold. The gains are tuned for 3 t, and a heavier load makes "
        "the same loop slower on the cables, so the learning needs more trials at 10 t (its error at trials "
        f"0-{len(e10) - 1}: {_list(e10)} m, "
        + ("still falling at the last trial" if e10[-1] < e10[-2] else "no longer falling at the last trial") + ").\n")
    pd_w, il_w, id_w = s3["pd"]["max_power"][3:6], s3["ilc"]["max_power"][c][3:6], ideal3["max_power"][3:6]
    lift = LIGHT_KG * ideal3["gravity"] * ideal3["max_load_climb_rate"]
    paper_red = [1.0 - a / b for a, b in zip(PAPER["power_ilc"][3:6], PAPER["power_pd"][3:6])]
    sens = metrics.get("sensitivity", [])
    fails = [r for r in sens if not _power_below(r)]
    sens_txt = (f"in the sensitivity table it fails in {len(fails)} of {len(sens)} rows ("
                + "; ".join(f"theta {r['luffing_angle_deg']:g} deg, omega {r['omega']:g}"
                            + (f", E x {r['robust_gain_scale']:g}" if r["robust_gain_scale"] != 1.0 else "")
                            + f", {r['payload_mass'] / 1000:g} t" for r in fails) + ")") if fails else \
        (f"it holds in all {len(sens)} rows of the sensitivity table" if sens else "")
    all_w = list(pd_w) + list(il_w)
    out.append(
        "* **Winch power is set by the task more than by the controller.** Lifting the load at "
        f"{ideal3['max_load_climb_rate']:g} m/s takes m g v_z = {lift / 1e3:.0f} kW (3 t) shared by three winches; the "
        f"ideal (inverse-dynamics) peaks along our helix are {_list([p / 1e3 for p in id_w], lambda x: f'{x:.1f}')} kW "
        f"per winch. PD's peaks are {_pct_above(pd_w, id_w)} above them, the ILC's (trial {c}) {_pct_above(il_w, id_w)}: "
        "a converged ILC approaches the ideal, and PD, which lags, cannot be far from it either. ILC below PD on "
        f"every winch at 3 t: {_yes(ch['ilc_peak_winch_power_below_pd']['3000'])}, by {_pct_above(il_w, pd_w)}"
        + (f"; {sens_txt}" if sens_txt else "") + ". The paper's ILC winch power is "
        f"{100 * min(paper_red):.0f}-{100 * max(paper_red):.0f} % below its PD's (Table 2); ours is "
        f"{-100 * max(a / b - 1 for a, b in zip(il_w, pd_w)):.0f}-{-100 * min(a / b - 1 for a, b in zip(il_w, pd_w)):.0f} % below, "
        "a much smaller effect. Its absolute winch powers "
        f"({min(PAPER['power_ilc'][3:6] + PAPER['power_pd'][3:6]):.0f}-{max(PAPER['power_ilc'][3:6] + PAPER['power_pd'][3:6]):.0f} kW) "
        f"and ours ({min(all_w) / 1e3:.0f}-{max(all_w) / 1e3:.0f} kW) are of the same order.\n")
    sl_pd, sl_il = s3["pd"]["max_power"][0:3], s3["ilc"]["max_power"][c][0:3]
    speed = max(ideal3["max_abs_qdot"][0:3])
    implied = min(1e3 * p / t for p, t in zip(PAPER["power_ilc"][0:3], PAPER["slewing_torque_3t"]))
    ratio = [a / (1e3 * b) for a, b in zip(sl_il, PAPER["power_ilc"][0:3])]
    out.append(
        f"* **Slewing power: ours is {min(ratio):.2f}-{max(ratio):.2f} times the paper's** (ILC). Ours peaks at "
        f"{_list([p / 1e3 for p in sl_il], lambda x: f'{x:.2f}')} kW (ILC) and "
        f"{_list([p / 1e3 for p in sl_pd], lambda x: f'{x:.2f}')} kW (PD): the helix turns each boom at <= "
        f"{speed:.3f} rad/s. The paper's ILC slewing powers ({_list(PAPER['power_ilc'][0:3])} kW) divided by its own "
        f"3 t slewing torques ({_list(PAPER['slewing_torque_3t'])} N m) imply >= {implied:.2f} rad/s, "
        f"{implied / speed:.0f} times what our helix needs; we cannot explain them.\n")
    t3 = s3["ilc"]["max_abs_torque"][c][0:3]
    t10 = s10["ilc"]["max_abs_torque"][c][0:3]
    id10 = s10["inverse_dynamics_reference"]["max_abs_torque"][0:3]
    out.append(
        "* **Slewing torques hardly depend on the payload.** With the IK constraint (a) each cable lies in its "
        "boom's vertical plane, so on the reference the load exerts no moment about the slewing axis, and the "
        f"motors only accelerate boom and turret: the ideal peak is {_fmt(max(ideal3['max_abs_torque'][0:3]))} N m at "
        f"3 t and {_fmt(max(id10))} N m at 10 t (slewing inertia {_fmt(ideal3['inertia_diag'][0])} kg m^2). Ours at "
        f"trial {c}: {_list(t3)} N m (3 t) and {_list(t10)} N m (10 t, larger tracking errors, hence off-plane "
        f"cable moments). The paper's are also close to each other ({_list(PAPER['slewing_torque_3t'])} vs "
        f"{_list(PAPER['slewing_torque_10t'])} N m); ours are {_ratio_range(t3, PAPER['slewing_torque_3t'])} times "
        f"them at 3 t and {_ratio_range(t10, PAPER['slewing_torque_10t'])} at 10 t, which may point to a different "
        "slewing inertia in its model (theta and the boom model are not given).\n")
    ct3, ct10 = s3["ilc"]["max_cable_tension"][c], s10["ilc"]["max_cable_tension"][c]
    paper_ratio = [a / b for a, b in zip(PAPER["cable_force_3t"], PAPER["cable_force_10t"])]
    out.append(
        "* **Cable forces** scale with the payload: ours at trial "
        f"{c} are {_list(ct3)} N (3 t) and {_list(ct10)} N (10 t), a ratio of "
        f"{min(a / b for a, b in zip(ct3, ct10)):.2f}-{max(a / b for a, b in zip(ct3, ct10)):.2f} against the mass ratio "
        f"{s3['payload_mass'] / s10['payload_mass']:.2f} (ideal 3 t peaks {_list(ideal3['max_cable_tension'])} N). Ours are "
        f"{_ratio_range(ct10, PAPER['cable_force_10t'])} times the paper's at 10 t and "
        f"{_ratio_range(ct3, PAPER['cable_force_3t'])} times at 3 t: the paper's 3 t forces are "
        f"{min(paper_ratio):.2f}-{max(paper_ratio):.2f} of its 10 t ones, so its light-duty cable forces carry a "
        "load-independent part that our model has not (the cables are massless in both).\n")
    iv = s3["slack_events"]["ilc"][c]
    interval = s3["ilc"]["slack_interval_s"][c]
    worst = [pl["payloads"][k]["ilc"]["slack_interval_s"][c] for k in pl["payloads"]]
    last = max((w[1] for w in worst if w), default=None)
    pd_slack = [pl["payloads"][k]["slack_events"]["pd"] for k in pl["payloads"]]
    r70 = [r for r in sens if r["luffing_angle_deg"] == 70.0 and r["payload_mass"] == LIGHT_KG]
    geo = ""
    if r70 and r70[0]["ideal_min_cable_tension"] < 0:
        geo = (f"At theta = 70 deg (the package default before, sensitivity table) the helix itself would need a "
               f"pushing cable for its first {r70[0]['ideal_negative_tension_steps']} control steps (until t = "
               f"{r70[0]['ideal_negative_tension_until_s']:.2f} s; ideal minimum tension "
               f"{_fmt(r70[0]['ideal_min_cable_tension'])} N for 3 t), so a converging controller would have to go slack; ")
    out.append(
        f"* **Slack.** {geo}at the default theta = {s3['luffing_angle_deg']:g} deg the ideal minimum tension is "
        f"{_fmt(min(ideal3['min_cable_tension']))} N for 3 t. The `plant` ILC still has {iv} slack steps at trial "
        f"{c} (3 t)" + (f", between t = {interval[0]:.2f} and {interval[1]:.2f} s" if interval else "")
        + (f" (the latest slack step of any payload at trial {c}: t = {last:.2f} s)" if last is not None else "")
        + f"; PD has {_list(pd_slack, str)} slack steps at 3 / 7 / 10 t. Cause and remedies: the slack investigation "
        "above. The paper does not report tensions below zero (nor say whether it checked).\n")
    v0, v5 = s3["ilc"]["max_joint_velocity_error"][0], s3["ilc"]["max_joint_velocity_error"][c]
    r0 = [a / b for a, b in zip(v0[3:6], PAPER["velocity_error_first"][3:6])]
    r5 = [a / b for a, b in zip(v5[3:6], PAPER["velocity_error_last"][3:6])]
    out.append(
        "* **Joint and velocity errors** fall like the load error. Our first-trial (PD) cable velocity errors "
        f"({_list(v0[3:6])} m/s) are {min(r0):.2f}-{max(r0):.2f} times the paper's first iteration, our trial-{c} ones "
        f"({_list(v5[3:6])} m/s) {min(r5):.2f}-{max(r5):.2f} times its fifth iteration"
        + (": our plant-scaled loop is stiffer than the paper's, and our learning converges further in five trials.\n"
           if max(r0) < 1 and max(r5) < 1 else ".\n"))
    e_rows = {r["robust_gain_scale"]: r["ilc_max_load_error"] for r in sens
              if r["luffing_angle_deg"] == s3["luffing_angle_deg"] and r["omega"] == pl["settings"]["omega"]
              and r["payload_mass"] == LIGHT_KG}
    if e_rows:
        spread = (max(e_rows.values()) - min(e_rows.values())) / e_rows.get(1.0, max(e_rows.values()))
        out.append(
            f"* **Robust term E** changes the ILC's trial-{c} error by {100 * spread:.0f} % between E x "
            f"{min(e_rows):g} and E x {max(e_rows):g} (3 t: "
            + ", ".join(f"E x {k:g}: {_fmt(v)} m" for k, v in sorted(e_rows.items())) + "): the disturbance repeats "
            "exactly, so the learnt feedforward cancels it, and E is a bounded correction per trial beside the "
            "feedback terms. It is kept for fidelity to eqs. 82-84 (its role in the paper is robustness to a "
            "non-repetitive part).\n")
    if metrics.get("long_run"):
        lr = metrics["long_run"][0]
        e_l = lr["max_load_error"]
        k = min(range(len(e_l)), key=e_l.__getitem__)
        if e_l[-1] > 2.0 * e_l[k]:
            out.append(
                f"* **Beyond the paper's five iterations the `plant` ILC diverges** (long run above): its 3 t error "
                f"is smallest at trial {k} ({_fmt(e_l[k])} m) and {_fmt(e_l[-1])} m at trial {len(e_l) - 1}. The "
                "paper's condition beta(j+1) > beta(j) lets the learning gain grow without bound, and with a "
                "practically constant beta the same law does not diverge within the long run"
                + ("" if _flat_ok(metrics) else " (**not confirmed here**: it diverges too)")
                + ". The paper shows five iterations only.\n")
    return out


#: light-duty payload [kg] (the 3 t of the paper's figures)
LIGHT_KG = 3000.0
