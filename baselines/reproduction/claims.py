"""The claims the reproduction must show (docs/model.md s. 8), checked on one configuration's summary.

The paper makes the per-payload claims for 3 t (light duty); we check every payload.  A claim's
result is a bool, or a ``{payload key: bool}`` dict for the per-payload ones.
"""

from __future__ import annotations

from .configs import PAYLOADS, payload_key


def _falls_every_trial(run: dict, compare: int) -> bool:
    errs = run["ilc"]["max_load_error"]
    return all(b < a for a, b in zip(errs, errs[1:]))


def _at_most_pd_over_5(run: dict, compare: int) -> bool:
    return run["ilc"]["max_load_error"][compare] <= run["pd"]["max_load_error"] / 5.0


def _lateral_force_below_pd(run: dict, compare: int) -> bool:
    ilc = run["ilc"]["max_lateral_force"][compare]
    return all(a < b for a, b in zip(ilc, run["pd"]["max_lateral_force"]))


def winch_power_below_pd(ilc_winch_power, pd_winch_power) -> bool:
    """The ILC's peak power is below PD's on every winch (peak powers per winch [W])."""
    return all(a < b for a, b in zip(ilc_winch_power, pd_winch_power))


def _winch_power_below_pd(run: dict, compare: int) -> bool:
    # winches are actuators 3-5 (slewing motors 0-2)
    return winch_power_below_pd(run["ilc"]["max_power"][compare][3:6], run["pd"]["max_power"][3:6])


#: Per-payload claims: name -> predicate(run summary of one payload, compare trial).
PER_PAYLOAD_CLAIMS = {
    "ilc_error_falls_every_trial": _falls_every_trial,
    "ilc_error_at_compare_trial_at_most_pd_over_5": _at_most_pd_over_5,
    "ilc_lateral_force_below_pd": _lateral_force_below_pd,
    "ilc_peak_winch_power_below_pd": _winch_power_below_pd,
}
#: The one claim over the payload sweep (Fig. 34).
SWEEP_CLAIM = "ilc_max_load_error_grows_with_payload"


def claim_labels(compare: int) -> dict:
    """Human-readable names of the claims (keys of :func:`checks`), for comparisons at trial ``compare``."""
    c = compare
    return {
        "ilc_error_falls_every_trial": "ILC max load error falls from trial to trial",
        "ilc_error_at_compare_trial_at_most_pd_over_5": f"ILC max load error at trial {c} <= PD's / 5",
        "ilc_lateral_force_below_pd": f"ILC max lateral force below PD's on every crane, trial {c}",
        "ilc_peak_winch_power_below_pd": f"ILC peak winch power below PD's on every winch, trial {c}",
        SWEEP_CLAIM: f"ILC max load error at trial {c} grows with payload (3, 7, 10 t)",
    }


#: Short names of the claims, for lists of failed claims.
CLAIM_SHORT = {
    "ilc_error_falls_every_trial": "error falls",
    "ilc_error_at_compare_trial_at_most_pd_over_5": "error <= PD/5",
    "ilc_lateral_force_below_pd": "lateral force < PD",
    "ilc_peak_winch_power_below_pd": "winch power < PD",
    SWEEP_CLAIM: "error grows with payload",
}


def checks(cfg_summary: dict, compare: int) -> dict:
    """Every claim on one configuration's summary ({payload key: run summary}), at trial ``compare``.

    Per-payload claims map the payload key to a bool; the sweep claim is one bool over the payloads
    of :data:`~.configs.PAYLOADS` present in the summary.
    """
    out = {name: {key: bool(claim(run, compare)) for key, run in cfg_summary.items()}
           for name, claim in PER_PAYLOAD_CLAIMS.items()}
    keys = [payload_key(m) for m in PAYLOADS if payload_key(m) in cfg_summary]
    sweep = [cfg_summary[k]["ilc"]["max_load_error"][compare] for k in keys]
    out[SWEEP_CLAIM] = bool(all(b > a for a, b in zip(sweep, sweep[1:])))
    return out


def flat_checks(checks_: dict) -> dict:
    """:func:`checks` as one ``{name: bool}``; per-payload claims become ``"name@payload key"``."""
    flat = {}
    for name, value in checks_.items():
        if isinstance(value, dict):
            flat.update({f"{name}@{key}": b for key, b in value.items()})
        else:
            flat[name] = value
    return flat


def all_checks_hold(checks_: dict) -> bool:
    """Every claim of :func:`checks` holds, at every payload."""
    return all(flat_checks(checks_).values())
