"""The report's elastic-plant section: the rigid model's controllers on ropes that stretch, go slack and snap.

Every configuration on the elastic plant with a ``rigid_twin`` (:class:`~.configs.Configuration`) is set
beside that twin: the ILC's learning curve on both plants, the slack, and the snap loads.  Every number
and every yes/no of the text comes from ``metrics.json``'s dict.
"""

from __future__ import annotations

from .claims import CLAIM_SHORT, flat_checks
from .configs import ELASTIC, tonnes
from .runs import SUMMARY_SLACK
from .studies import diverges
from .text_format import fmt, join, kn, kw_list, payload_label, table, yes

#: Columns of the section's table after config, payload and run.
COLUMNS = ("max load error rigid [m]", "max load error elastic [m]", "slack steps rigid / elastic",
           "slack duration [s] (longest rope)", "snap events (all ropes)", "peak dynamic tension [kN]",
           "quasi-static tension [kN]", "DAF (largest rope)")


def elastic_pairs(metrics: dict) -> list[tuple[str, str]]:
    """(elastic configuration, its rigid twin) for every elastic configuration whose twin was run."""
    cfgs = metrics["configurations"]
    return [(x, cfg["settings"]["rigid_twin"]) for x, cfg in cfgs.items()
            if cfg["settings"].get("cable") == ELASTIC and cfg["settings"].get("rigid_twin") in cfgs]


def _trial(side: dict, run: str, name: str):
    """``side[name]`` of one run: ``run`` is "pd" or the ILC trial index."""
    return side["pd"][name] if run == "pd" else side["ilc"][name][run]


def _row(x: str, key: str, rigid: dict, elastic: dict, run) -> list[str]:
    e = lambda name: _trial(elastic, run, name)  # noqa: E731
    r = lambda name: _trial(rigid, run, name)  # noqa: E731
    slack = (rigid[SUMMARY_SLACK]["pd"], elastic[SUMMARY_SLACK]["pd"]) if run == "pd" else \
        (rigid[SUMMARY_SLACK]["ilc"][run], elastic[SUMMARY_SLACK]["ilc"][run])
    return [f"`{x}`", payload_label(key), "PD" if run == "pd" else f"ILC {run}",
            fmt(r("max_load_error")), fmt(e("max_load_error")), f"{slack[0]} / {slack[1]}",
            fmt(max(e("slack_duration"))), str(e("total_snap_events")), kn(e("max_peak_dynamic_tension")),
            kn(max(e("quasi_static_tension"))), fmt(e("max_dynamic_amplification"))]


def elastic_rows(metrics: dict) -> list[list[str]]:
    """One row per (elastic configuration, payload, run): PD, then every ILC trial."""
    rows = []
    for x, twin in elastic_pairs(metrics):
        el, rg = metrics["configurations"][x]["payloads"], metrics["configurations"][twin]["payloads"]
        for key, elastic in el.items():
            runs = ["pd"] + list(range(len(elastic["ilc"]["max_load_error"])))
            rows += [_row(x, key, rg[key], elastic, run) for run in runs]
    return rows


def _learning_text(key: str, elastic: dict, rigid: dict, c: int) -> str:
    """Whether the ILC learns at one payload: its curve on both plants, where it is smallest, divergence."""
    e, er = elastic["ilc"]["max_load_error"], rigid["ilc"]["max_load_error"]
    pd, pdr = elastic["pd"]["max_load_error"], rigid["pd"]["max_load_error"]
    best = min(range(len(e)), key=e.__getitem__)
    falls = all(b < a for a, b in zip(e, e[1:]))
    if diverges(e):
        verdict = f"**diverges** (last trial {fmt(e[-1])} m against its best {fmt(e[best])} m at trial {best})"
    elif e[c] < pd:
        verdict = f"learns: trial {c} is {fmt(e[c] / pd)} of PD's error (rigid: {fmt(er[c] / pdr)})"
    else:
        verdict = f"**does not learn**: trial {c} is {fmt(e[c] / pd)} of PD's error (rigid: {fmt(er[c] / pdr)})"
    tail = ("falling in every trial" if falls else
            f"**not falling in every trial**: smallest at trial {best} ({fmt(e[best])} m), "
            f"{fmt(e[-1])} m at the last trial ({100 * (e[-1] / e[best] - 1):.0f} % above its best)")
    return (f"{payload_label(key)}: PD {fmt(pd)} m (rigid {fmt(pdr)} m); ILC per trial {join(e)} m "
            f"(rigid {join(er)} m); it {verdict}; {tail}; elastic / rigid error {fmt(e[c] / er[c])} at trial {c}, "
            f"{fmt(e[-1] / er[-1])} at the last trial")


def _slack_text(key: str, elastic: dict, rigid: dict) -> str:
    s = elastic[SUMMARY_SLACK]
    dur = [max(d) for d in elastic["ilc"]["slack_duration"]]
    return (f"{payload_label(key)}: slack steps per ILC trial {join(s['ilc'], str)} (rigid "
            f"{join(rigid[SUMMARY_SLACK]['ilc'], str)}), PD {s['pd']} (rigid {rigid[SUMMARY_SLACK]['pd']}); longest rope "
            f"slack per ILC trial {join(dur)} s, PD {fmt(max(elastic['pd']['slack_duration']))} s")


def _snap_text(key: str, elastic: dict, rigid: dict) -> str:
    il = elastic["ilc"]
    peaks, dafs, snaps = il["max_peak_dynamic_tension"], il["max_dynamic_amplification"], il["total_snap_events"]
    j = max(range(len(peaks)), key=peaks.__getitem__)
    rigid_max = max(rigid["ilc"]["max_cable_tension"][j])
    return (f"{payload_label(key)}: snap events per ILC trial {join(snaps, str)} (PD "
            f"{elastic['pd']['total_snap_events']}); the largest peak tension is {kn(peaks[j])} kN at trial {j}, "
            f"DAF {fmt(dafs[j])} against a quasi-static {kn(max(il['quasi_static_tension'][j]))} kN (the rigid plant's "
            f"largest tension in that trial: {kn(rigid_max)} kN); DAF per trial {join(dafs)}, PD "
            f"{fmt(elastic['pd']['max_dynamic_amplification'])}")


def _winch_power_text(elastic_cfg: dict, c: int) -> str:
    """Peak winch powers, ILC trial ``c`` vs PD, at every payload where the elastic ILC's is not below PD's."""
    out = []
    for key, ok in elastic_cfg["checks"]["ilc_peak_winch_power_below_pd"].items():
        if not ok:
            run = elastic_cfg["payloads"][key]
            out.append(f"{payload_label(key)} ILC {kw_list(run['ilc']['max_power'][c][3:6])} kW vs PD "
                       f"{kw_list(run['pd']['max_power'][3:6])} kW")
    return ("; peak winch powers (winches 1-3) where the elastic ILC's is not below PD's, trial "
            f"{c}: " + "; ".join(out)) if out else ""


def _claims_text(elastic_cfg: dict, rigid_cfg: dict) -> str:
    failed = lambda cfg: [k for k, ok in flat_checks(cfg["checks"]).items() if not ok]  # noqa: E731

    def names(keys):
        return ", ".join(f"{CLAIM_SHORT[k.split('@')[0]]}"
                         + (f" ({tonnes(k.split('@')[1])} t)" if "@" in k else "") for k in keys) or "none"

    fe, fr = failed(elastic_cfg), failed(rigid_cfg)
    return (f"claims that fail (What it must show): elastic {names(fe)}; rigid {names(fr)}; "
            f"every claim that holds on the rigid plant holds on the elastic one: {yes(set(fe) <= set(fr))}")


def findings(metrics: dict) -> list[str]:
    """The bullets: learning, slack, snap loads and claims, per elastic configuration."""
    c, out = metrics["compare_trial"], []
    for x, twin in elastic_pairs(metrics):
        el_cfg, rg_cfg = metrics["configurations"][x], metrics["configurations"][twin]
        el, rg = el_cfg["payloads"], rg_cfg["payloads"]
        out += [f"* **Does the ILC still learn (`{x}` vs `{twin}`)?** "
                + "; ".join(_learning_text(k, el[k], rg[k], c) for k in el) + ".\n",
                "* **How much slack.** " + "; ".join(_slack_text(k, el[k], rg[k]) for k in el)
                + ". On the rigid plant a slack step is a cable that pushes; on the elastic plant a rope "
                "that is slack at the step's end or snapped taut during it.\n",
                "* **How large the snap loads are.** " + "; ".join(_snap_text(k, el[k], rg[k]) for k in el)
                + ". DAF = a rope's peak tension over the trial's sub-steps / the largest tension the rigid plant "
                "needs in that rope along the reference over the trial (docs/model.md s. 10.10), the largest over "
                "the ropes; it exceeds 1 from a snap, but also when a rope carries more of the load than the "
                "reference plans for it (a tracking error shares the load differently), with no snap at all.\n",
                f"* **Claims.** {_claims_text(el_cfg, rg_cfg)}{_winch_power_text(el_cfg, c)}.\n"]
    return out


def _rope_text(metrics: dict, x: str) -> str:
    rope = next(iter(metrics["configurations"][x]["payloads"].values()))["rope"]
    return (f"`{x}`: EA = {fmt(rope['rope_stiffness'])} N, rope damping ratio {fmt(rope['rope_damping'])}, winch "
            f"mass {fmt(rope['winch_mass'])} kg, {rope['n_substeps']} RK4 sub-steps per control step")


def elastic_section(metrics: dict) -> list[str]:
    """The whole section (empty without an elastic configuration and its rigid twin)."""
    pairs = elastic_pairs(metrics)
    if not pairs:
        return []
    return ["## The elastic-cable plant: the rigid model's controllers on ropes that go slack and snap\n",
            "The same PD and robust ILC, with the same gains, on the rigid plant and on the elastic plant "
            "(docs/model.md s. 10; " + "; ".join(_rope_text(metrics, x) for x, _ in pairs) + "). "
            "Tensions in kN; peak dynamic tension and DAF are the largest over the three ropes and the "
            "sub-step grid; slack duration counts end-of-step samples.\n",
            table(["config", "payload", "run"] + list(COLUMNS), elastic_rows(metrics)) + "\n"] + findings(metrics)
