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


def render(metrics: dict, figures: list[str]) -> str:
    """The whole report.md."""
    cfgs = metrics["configurations"]
    names = list(cfgs)
    c = metrics["compare_trial"]
    n = metrics["trials"]
    L = []
    L.append("# Reproduction: robust ILC vs PD on the CPMMC (Qian, Zi & Ding, Nonlinear Dyn. 2015)\n")
    L.append(f"Generated by `{metrics['command']}` (seed {metrics['seed']}; the disturbance is repetitive and "
             "there is no noise, so the seed only seeds each experiment's first reset and the runs are "
             f"deterministic). {n} ILC trial(s) per run, trial length {metrics['duration_s']} s, payloads "
             f"{', '.join(f'{m / 1000:g} t' for m in metrics['payloads_kg'])}. Wall time {metrics['wall_time_s']} s "
             f"({metrics['simulation_time_s']} s of simulation, the rest figures), 2-core machine, warm numba cache (a cold cache adds the kernels' compilation, ~35 s when measured once)."
             + (" **Quick smoke run: the numbers below mean nothing.**" if metrics.get("quick") else "") + "\n")
    L.append(f"Trial numbering: trial 0 is the ILC's first run (no memory: T_{{-1}} and beta(0) = 1, identical to "
             f"PD); the paper's \"5th iteration\" is our trial {c}, after five learning updates (Fig. 25's caption "
             "calls it the sixth). PD is run once per payload: its trials would all be the same. Every run "
             f"completes: env kwargs `{metrics['env_kwargs']}`; slack steps are counted, not fatal.\n")

    # ------------------------------------------------------------ settings
    L.append("## Configurations\n")
    keys = ["gains", "omega", "gain_payload_mass", "luffing_angle_deg", "feedforward", "beta_slope", "robust_gain", "lam"]
    rows = []
    for k in keys:
        vals = []
        for name in names:
            v = cfgs[name]["settings"][k]
            if k == "luffing_angle_deg" and v is None:
                v = "70 (env default)"
            if k == "robust_gain" and v is None:
                v = "default: 20 N m slewing, 10 N winch"
            if k in ("omega", "gain_payload_mass") and cfgs[name]["settings"]["gains"] == "paper":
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
    L.append("Slack steps (control steps with a cable tension < 0) per trial:\n")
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
    labels = {
        "ilc_error_falls_every_trial": "ILC max load error falls from trial to trial",
        "ilc_error_at_compare_trial_at_most_pd_over_5": f"ILC max load error at trial {c} <= PD's / 5",
        "ilc_lateral_force_below_pd": f"ILC max lateral force below PD's on every crane, trial {c}",
        "ilc_peak_winch_power_below_pd": f"ILC peak winch power below PD's on every winch, trial {c}",
        "ilc_max_load_error_grows_with_payload": f"ILC max load error at trial {c} grows with payload (3, 7, 10 t)",
    }
    L.append("The paper makes the first four claims for 3 t; we check every payload (3 t / 7 t / 10 t).\n")
    rows = []
    for k, label in labels.items():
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
        head = ["theta [deg]", "omega [rad/s]", "E / default", "payload", "max load error PD / ILC [m]", "max lateral force PD / ILC [N]",
                "peak winch power PD [kW]", "peak winch power ILC [kW]", "ILC winch power below PD", "slack steps PD / ILC"]
        rows = []
        for r in metrics["sensitivity"]:
            below = all(a < b for a, b in zip(r["ilc_max_winch_power"], r["pd_max_winch_power"]))
            rows.append([f"{r['luffing_angle_deg']:g}", f"{r['omega']:g}", f"{r['robust_gain_scale']:g}",
                         f"{r['payload_mass'] / 1000:g} t",
                         f"{_fmt(r['pd_max_load_error'])} / {_fmt(r['ilc_max_load_error'])}",
                         f"{_fmt(r['pd_max_lateral_force'])} / {_fmt(r['ilc_max_lateral_force'])}",
                         ", ".join(f"{p / 1e3:.1f}" for p in r["pd_max_winch_power"]),
                         ", ".join(f"{p / 1e3:.1f}" for p in r["ilc_max_winch_power"]),
                         _yes(below), f"{r['pd_slack_events']} / {r['ilc_slack_events']}"])
        L.append(_table(head, rows) + "\n")

    # ---------------------------------------------------------- discrepancies
    L.append("## Where and why our numbers differ\n")
    L += discrepancies(metrics)

    # --------------------------------------------------------------- figures
    L.append("## Figures\n")
    for f in figures:
        L.append(f"![{f}]({f})\n")
    return "\n".join(L)


def _ratio_range(values, ref) -> str:
    """'a-b': the range of v / r over the items."""
    r = [v / p for v, p in zip(values, ref)]
    return f"{min(r):.2f}-{max(r):.2f}"


def _pct_above(values, ref) -> str:
    """'a-b %': the range of 100 (v / r - 1) over the items."""
    d = [100.0 * (v / r - 1.0) for v, r in zip(values, ref)]
    return f"{min(d):+.0f} to {max(d):+.0f} %"


def discrepancies(metrics: dict) -> list[str]:
    """The explanations, with the numbers of this run filled in."""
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
        inertia = s["inverse_dynamics_reference"]["inertia_diag"]
        w_s, w_c = math.sqrt(gains["kp"][0] / inertia[0]), math.sqrt(gains["kp"][3] / inertia[3])
        out.append(
            f"* **The `paper` configuration does not reproduce the paper.** With the literal eq. 99 gains "
            f"(K_p0 = {_fmt(gains['kp'][0])} N m/rad on a slewing joint of inertia {_fmt(inertia[0])} kg m^2, "
            f"{_fmt(gains['kp'][3])} N/m on a cable that moves {_fmt(inertia[3])} kg) the loop's natural frequency "
            f"is {w_s:.2f} rad/s (slewing) and {w_c:.2f} rad/s (cables) against a helix of 1.57 rad/s: PD "
            f"(= ILC trial 0) misses the 3 t load by {_fmt(s['pd']['max_load_error'])} m, and the ILC's error goes "
            f"{', '.join(_fmt(x) for x in e)} m over trials 0-{len(e) - 1}: it barely improves and not "
            "monotonically, while its lateral forces (ILC trial "
            f"{c}: {', '.join(_fmt(x) for x in s['ilc']['max_lateral_force'][c])} N against PD's "
            f"{', '.join(_fmt(x) for x in s['pd']['max_lateral_force'])} N), winch powers and cable slack grow "
            f"(slack steps per trial {s['slack_events']['ilc']}). The learning update, K_p0 e + K_d0 e_dot of the "
            "last trial, is far too weak against this plant's inertia to converge in a few trials, and at 70 deg "
            "the reference itself needs a pushing cable (below). The paper's 0.055 m after five iterations needs a "
            "much stiffer loop than eq. 99 gives our plant; the paper does not give its plant's inertias, its theta, "
            "or whether its gains act on a normalised model, so eq. 99's numbers cannot be carried over. We report "
            "the run as it is.\n")
    if pl is not None:
        s3, s10 = pl["payloads"]["3000"], pl["payloads"]["10000"]
        ch = pl["checks"]
        e = s3["ilc"]["max_load_error"]
        ideal3 = s3["inverse_dynamics_reference"]
        out.append(
            f"* **`plant` shows the paper's trends.** 3 t: PD {_fmt(s3['pd']['max_load_error'])} m, ILC "
            f"{_fmt(e[c])} m at trial {c} ({_fmt(e[c] / s3['pd']['max_load_error'])} of PD), "
            f"{'falling in every trial' if ch['ilc_error_falls_every_trial']['3000'] else 'not falling in every trial'}; "
            f"max lateral force {_fmt(max(s3['pd']['max_lateral_force']))} N (PD) vs "
            f"{_fmt(max(s3['ilc']['max_lateral_force'][c]))} N (ILC); ILC error vs payload "
            + ", ".join(_fmt(pl['payloads'][k]['ilc']['max_load_error'][c]) for k in ('3000', '7000', '10000'))
            + " m for 3, 7, 10 t (paper 0.055, 0.1336, 0.2024 m). Our 3 t ILC is more accurate than the paper's "
            "and our 10 t one less so, relative to 3 t: the gains are tuned for 3 t, and a 10 t load makes the "
            "same loop about sqrt(10/3) slower on the cables, so the learning needs more trials (the error "
            f"is still falling at trial {len(e) - 1}: "
            + ", ".join(_fmt(x) for x in s10["ilc"]["max_load_error"]) + " m).\n")
        pd_w, il_w, id_w = s3["pd"]["max_power"][3:6], s3["ilc"]["max_power"][c][3:6], ideal3["max_power"][3:6]
        out.append(
            "* **Winch power is set by the task more than by the controller.** Lifting the load at 2 m/s takes "
            "m g v_z = 59 kW (3 t) shared by three winches; the ideal (inverse-dynamics) peaks along our helix are "
            f"{', '.join(f'{p / 1e3:.1f}' for p in id_w)} kW per winch. PD's peaks are {_pct_above(pd_w, id_w)} "
            f"above them, the ILC's (trial {c}) {_pct_above(il_w, id_w)}: a converged ILC approaches the ideal, and "
            "PD, which lags, cannot be far from it either. ILC below PD on every winch at 3 t: "
            f"{_yes(ch['ilc_peak_winch_power_below_pd']['3000'])}, by {_pct_above(il_w, pd_w)}; the sensitivity table "
            "shows that this depends on theta and omega (at theta = 70 deg, omega = 2 it fails on winch 2, "
            "because of the start-up transient below). The paper's 30-50 % lower ILC power (Table 2) is not "
            "reproduced as a robust effect; its absolute winch powers (27-56 kW) are of the order of ours.\n")
        sl_pd, sl_il = s3["pd"]["max_power"][0:3], s3["ilc"]["max_power"][c][0:3]
        out.append(
            "* **Slewing power: ours is ten times below the paper's.** Ours peaks at "
            f"{', '.join(f'{p / 1e3:.2f}' for p in sl_il)} kW (ILC) and {', '.join(f'{p / 1e3:.2f}' for p in sl_pd)} kW "
            "(PD): the helix turns each boom at <= 0.15 rad/s. The paper's slewing powers (4.7-12.8 kW) divided by "
            "its own slewing torques (2.4-3.5 kN m) imply >= 1.5 rad/s, ten times what its helix needs; we cannot "
            "explain them.\n")
        t3 = [s3["ilc"]["max_abs_torque"][c][i] for i in range(3)]
        t10 = [s10["ilc"]["max_abs_torque"][c][i] for i in range(3)]
        out.append(
            "* **Slewing torques hardly depend on the payload.** With the IK constraint (a) each cable lies in its "
            "boom's vertical plane, so on the reference the load exerts no moment about the slewing axis, and the "
            "motors only accelerate boom and turret: the ideal peak is "
            f"{_fmt(max(ideal3['max_abs_torque'][0:3]))} N m for every load (slewing inertia "
            f"{_fmt(ideal3['inertia_diag'][0])} kg m^2). Ours at trial {c}: {', '.join(_fmt(x) for x in t3)} N m (3 t) "
            f"and {', '.join(_fmt(x) for x in t10)} N m (10 t, larger tracking errors, hence off-plane cable "
            "moments); the paper's are also close to each other (2.4-3.2 vs 3.0-3.5 kN m) but about half ours, "
            "which points to a smaller slewing inertia in its model (theta and the boom model are not given).\n")
        ct3, ct10 = s3["ilc"]["max_cable_tension"][c], s10["ilc"]["max_cable_tension"][c]
        out.append(
            "* **Cable forces** scale with the payload: ours at trial "
            f"{c} are {', '.join(_fmt(x) for x in ct3)} N (3 t) and {', '.join(_fmt(x) for x in ct10)} N (10 t), "
            f"a ratio of {min(a / b for a, b in zip(ct3, ct10)):.2f}-{max(a / b for a, b in zip(ct3, ct10)):.2f} "
            "close to the mass ratio 0.3 (ideal 3 t peaks "
            f"{', '.join(_fmt(x) for x in ideal3['max_cable_tension'])} N). Ours are "
            f"{_ratio_range(ct10, PAPER['cable_force_10t'])} times the paper's at 10 t, but "
            f"{_ratio_range(ct3, PAPER['cable_force_3t'])} times at 3 t: the paper's 3 t forces are about half its 10 t ones, not 0.3 of them, so its light-duty cable "
            "forces carry a load-independent part that our model has not (the cables are massless in both).\n")
        ideal70 = pa["payloads"]["3000"]["inverse_dynamics_reference"] if pa is not None else None
        iv = s3["slack_events"]["ilc"][c]
        interval = s3["ilc"]["slack_interval_s"][c]
        gap = ideal3["start_inertial_torque"][3:6]
        worst = [pl["payloads"][k]["ilc"]["slack_interval_s"][c] for k in pl["payloads"]]
        last = max((w[1] for w in worst if w), default=0.0)
        slack_70 = (f"for its first {_fmt(ideal70['negative_tension_until_s'])} s (ideal minimum tension "
                    f"{_fmt(min(ideal70['min_cable_tension']))} N for 3 t)") if ideal70 else ""
        out.append(
            f"* **Slack.** At the env's default theta = 70 deg the helix itself needs a pushing cable 3 {slack_70}: "
            "a tracking controller that converges must then go slack, which is why `plant` uses 75 deg (ideal "
            f"minimum tension {_fmt(min(ideal3['min_cable_tension']))} N for 3 t). At 75 deg the ILC still has {iv} "
            f"slack steps at trial {c} (3 t)"
            + (f", between t = {interval[0]:.2f} and {interval[1]:.2f} s" if interval else "")
            + f" (the latest slack step of any payload at trial {c}: t = {last:.2f} s). The cause is in the law: "
            "T_j(0) = T_{-1}(0) in every trial, because e_j(0) = e_dot_j(0) = y_j(0) = 0 (same initial state), so "
            "the inertial force that gravity feedforward misses at t = 0 (winch forces "
            f"{', '.join(_fmt(x) for x in gap)} N for 3 t) can never be learnt at t = 0; the learnt torque catches up "
            "in the first steps, and that transient pulls cable 3 briefly below zero. PD, which lags, stays taut. "
            "The paper does not report tensions below zero (nor say whether it checked).\n")
        v0, v5 = s3["ilc"]["max_joint_velocity_error"][0], s3["ilc"]["max_joint_velocity_error"][c]
        out.append(
            "* **Joint and velocity errors** fall like the load error. Our first-trial (PD) cable velocity errors "
            f"({', '.join(_fmt(x) for x in v0[3:6])} m/s) are {_ratio_range(v0[3:6], PAPER['velocity_error_first'][3:6])} "
            f"times the paper's first iteration, our trial-{c} ones ({', '.join(_fmt(x) for x in v5[3:6])} m/s) "
            f"{_ratio_range(v5[3:6], PAPER['velocity_error_last'][3:6])} times its fifth iteration: our "
            "plant-scaled loop is stiffer than the paper's, and our learning converges further in five trials.\n")
        e_rows = {r["robust_gain_scale"]: r["ilc_max_load_error"] for r in metrics.get("sensitivity", [])
                  if r["luffing_angle_deg"] == pl["settings"]["luffing_angle_deg"] and r["omega"] == pl["settings"]["omega"]
                  and r["payload_mass"] == 3000.0}
        e_txt = (" (3 t, trial " + str(c) + ": " + ", ".join(f"E x {k:g}: {_fmt(v)} m" for k, v in sorted(e_rows.items()))
                 + ")") if e_rows else ""
        out.append(
            f"* **Robust term E** changes little here{e_txt}: the disturbance repeats exactly, so the learnt "
            "feedforward cancels it, and 20 N m / 10 N per trial is small beside the feedback terms. It is kept for "
            "fidelity to eqs. 82-84 (its role in the paper is robustness to a non-repetitive part).\n")
    return out
