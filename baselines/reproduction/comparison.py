"""Every number the paper reports (docs/model.md s. 8) paired with ours, one :class:`ComparisonRow` each."""

from __future__ import annotations

from dataclasses import dataclass

from .configs import LIGHT, PAYLOADS, payload_key, tonnes
from .paper_values import PAPER, PAPER_CABLE_FORCE, PAPER_SLEWING_TORQUE
from .text_format import fmt

#: (joint index, name) in the order the paper lists joints: cables first, then slewing.
PAPER_JOINT_ORDER = ((3, "l_1"), (4, "l_2"), (5, "l_3"), (0, "phi_1"), (1, "phi_2"), (2, "phi_3"))
#: (actuator index, name) in Table 2's order: winches first, then slewing motors.
PAPER_ACTUATOR_ORDER = ((3, "winch 1"), (4, "winch 2"), (5, "winch 3"),
                        (0, "slewing 1"), (1, "slewing 2"), (2, "slewing 3"))


@dataclass(frozen=True)
class ComparisonRow:
    """One number of the paper and where ours is in a configuration's summary.

    Ours is ``summary[payload key][controller][metric][trial][index] / unit_divisor`` for the ILC (``trial``
    "first" = trial 0, "compare" = the compare trial) and ``summary[...]["pd"][metric][index] / unit_divisor``
    for PD (one trial); ``index`` None for scalar metrics.
    """

    group: str
    item: str
    unit: str
    paper: float
    payload_mass: float
    controller: str
    metric: str
    index: int | None
    trial: str = "compare"
    unit_divisor: float = 1.0

    def ours(self, payloads: dict, compare: int) -> float:
        """Our value in one configuration's ``payloads`` summary, ILC at trial ``compare``."""
        value = payloads[payload_key(self.payload_mass)][self.controller][self.metric]
        if self.controller == "ilc":
            value = value[0 if self.trial == "first" else compare]
        if self.index is not None:
            value = value[self.index]
        return float(value) / self.unit_divisor


def _joint_rows(group: str, paper: list, metric: str, unit: tuple[str, str], trial: str) -> list[ComparisonRow]:
    # unit = (cable unit, slewing unit)
    return [ComparisonRow(group, name, unit[0] if i >= 3 else unit[1], paper[i], LIGHT, "ilc", metric, i, trial)
            for i, name in PAPER_JOINT_ORDER]


def _per_crane_rows(group: str, item: str, unit: str, paper: list, mass: float, controller: str,
                    metric: str) -> list[ComparisonRow]:
    return [ComparisonRow(group, f"{item} {i + 1}", unit, paper[i], mass, controller, metric, i) for i in range(3)]


def _force_rows() -> list[ComparisonRow]:
    light = f"{tonnes(LIGHT)} t"
    rows = _per_crane_rows(f"Max lateral force, PD, {light} (Fig. 24)", "crane", "N", PAPER["lateral_pd"],
                           LIGHT, "pd", "max_lateral_force")
    rows += _per_crane_rows(f"Max lateral force, ILC 5th iteration, {light} (Fig. 25)", "crane", "N",
                            PAPER["lateral_ilc"], LIGHT, "ilc", "max_lateral_force")
    for mass, key in PAPER_CABLE_FORCE.items():
        rows += _per_crane_rows(f"Max cable force, ILC 5th iteration, {tonnes(mass)} t (Figs. 26-28)", "cable",
                                "N", PAPER[key], mass, "ilc", "max_cable_tension")
    for mass, key in PAPER_SLEWING_TORQUE.items():
        rows += _per_crane_rows(f"Max slewing torque, ILC 5th iteration, {tonnes(mass)} t (Figs. 29-31)", "motor",
                                "N m", PAPER[key], mass, "ilc", "max_abs_torque")
    return rows


def _power_rows() -> list[ComparisonRow]:
    rows = []
    for controller, key, label in (("ilc", "power_ilc", "robust ILC 5th iteration"), ("pd", "power_pd", "PD")):
        group = f"Max driving power, {label}, {tonnes(LIGHT)} t (Table 2, Figs. 32-33)"
        rows += [ComparisonRow(group, name, "kW", PAPER[key][i], LIGHT, controller, "max_power", i, unit_divisor=1e3)
                 for i, name in PAPER_ACTUATOR_ORDER]
    return rows


def comparison_spec() -> list[ComparisonRow]:
    """Every number of docs/model.md s. 8, in the report's order."""
    light = f"{tonnes(LIGHT)} t"
    rows = _joint_rows(f"Max joint error, ILC 5th iteration, {light} (Figs. 12-13)", PAPER["joint_error"],
                       "max_joint_error", ("m", "rad"), "compare")
    for key, which, trial in (("velocity_error_first", "first iteration", "first"),
                              ("velocity_error_last", "5th iteration", "compare")):
        rows += _joint_rows(f"Max velocity error, ILC {which}, {light} (Figs. 20-21)", PAPER[key],
                            "max_joint_velocity_error", ("m/s", "rad/s"), trial)
    rows += _force_rows() + _power_rows()
    rows += [ComparisonRow("Max load position error, ILC 5th iteration (Fig. 34)", f"{tonnes(m)} t", "m", paper,
                           m, "ilc", "max_load_error", None)
             for m, paper in zip(PAYLOADS, PAPER["load_error_vs_payload"])]
    return rows


def comparison_rows(metrics: dict) -> list[list[str]]:
    """One row per number the paper reports: quantity, item, unit, paper, then ours and ours/paper per configuration."""
    c = metrics["compare_trial"]
    out = []
    for spec in comparison_spec():
        row = [spec.group, spec.item, spec.unit, fmt(spec.paper)]
        for cfg in metrics["configurations"].values():
            ours = spec.ours(cfg["payloads"], c)
            row += [fmt(ours), fmt(ours / spec.paper) if spec.paper else "n/a"]
        out.append(row)
    return out
