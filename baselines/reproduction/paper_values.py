"""The figures the paper reports (docs/model.md s. 8), in our joint order: slewing 1-3, then cables 1-3."""

from __future__ import annotations

from .configs import HEAVY, LIGHT

#: The paper's reported figures, joint order phi_1..3, l_1..3.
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
#: The keys of PAPER's per-payload entries, by the payload [kg] they are reported at (heavy duty first,
#: as in the paper's figures).
PAPER_CABLE_FORCE = {HEAVY: "cable_force_10t", LIGHT: "cable_force_3t"}
PAPER_SLEWING_TORQUE = {HEAVY: "slewing_torque_10t", LIGHT: "slewing_torque_3t"}
