"""Figures of the reproduction, one per figure group of the paper (Figs. 6-34), for each configuration.

Call :func:`make_all` with the trial logs and summaries of :func:`~.runs.run_configuration`;
matplotlib must already be on the Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .configs import CONFIGURATIONS, HEAVY_KEY, LIGHT_KEY, tonnes
from .paper_values import PAPER

JOINTS = ("phi_1", "phi_2", "phi_3", "l_1", "l_2", "l_3")
UNITS = ("rad",) * 3 + ("m",) * 3
DPI = 80


def _trial_colors(n):
    import matplotlib.pyplot as plt

    return plt.cm.viridis(np.linspace(0.0, 0.9, max(n, 1)))


def _no_minor_labels(ax) -> None:
    """Log axes: plain labels (0.02, not 2x10^-2, which crowds the axis label), minor ticks at 2 and 5 only."""
    import math

    from matplotlib.ticker import FuncFormatter

    def plain(v, _pos):
        return f"{v:g}" if v > 0 else ""

    def minor(v, _pos):
        if v <= 0:
            return ""
        m = v / 10 ** math.floor(math.log10(v) + 1e-9)
        return f"{v:g}" if abs(m - 2) < 1e-6 or abs(m - 5) < 1e-6 else ""

    ax.yaxis.set_major_formatter(FuncFormatter(plain))
    ax.yaxis.set_minor_formatter(FuncFormatter(minor))


def _save(fig, path: Path, **adjust) -> str:
    # fixed margins: tight_layout costs ~0.2 s a figure
    margins = dict(left=0.08, right=0.98, bottom=0.13, top=0.88, wspace=0.28, hspace=0.3)
    margins.update(adjust)
    fig.subplots_adjust(**margins)
    fig.savefig(path, dpi=DPI)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path.name


def joint_tracking(logs, title, path):
    """Figs. 6-11: each joint, desired and actual in every ILC trial (3 t)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
    trials = logs["ilc"]
    colors = _trial_colors(len(trials))
    for i, ax in enumerate(axes.T.ravel()):
        j = [0, 3, 1, 4, 2, 5][i]
        ref = trials[0]
        for n, (lg, c) in enumerate(zip(trials, colors)):
            ax.plot(lg["t"], lg["q"][:, j], color=c, lw=1, label=f"trial {n}")
        ax.plot(ref["t"], ref["q_desired"][:, j], "k--", lw=1.2, label="desired")
        ax.set_title(f"{JOINTS[j]} [{UNITS[j]}]", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=6, ncol=2)
    fig.suptitle(f"Joint tracking per ILC trial, 3 t (cf. Figs. 6-11) - {title}", fontsize=10)
    return _save(fig, path)


def max_errors_per_trial(summary, key, title, ylabel, path, paper=None):
    """Figs. 12-13 (positions) and 20-21 (velocities): max error of each joint per trial; PD dashed."""
    import matplotlib.pyplot as plt

    il = np.asarray(summary["ilc"][key])
    pd = np.asarray(summary["pd"][key])
    trials = np.arange(il.shape[0])
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, sl, name, unit in ((axes[0], slice(3, 6), "cables", ylabel[0]), (axes[1], slice(0, 3), "slewing", ylabel[1])):
        for j, c in zip(range(sl.start, sl.stop), ("C0", "C1", "C2")):
            ax.semilogy(trials, il[:, j], "o-", color=c, label=f"ILC {JOINTS[j]}")
            ax.axhline(pd[j], color=c, ls="--", lw=0.8, label=f"PD {JOINTS[j]}")
        if paper is not None:
            ax.semilogy([5] * 3, paper[name], "k*", ms=9, label="paper, 5th iteration")
        ax.set_xlabel("trial j")
        ax.set_ylabel(unit)
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=6, ncol=2)
        _no_minor_labels(ax)
    fig.suptitle(f"{title}", fontsize=10)
    return _save(fig, path, top=0.85)


def load_path(logs, compare, title, path):
    """Figs. 22-23: load path in 3-D, ILC per trial and ILC vs PD."""
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(10, 4.8))
    trials = logs["ilc"]
    ref = trials[0]["load_reference"]
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot(*ref.T, "k--", lw=1.5, label="desired")
    for n, (lg, c) in enumerate(zip(trials, _trial_colors(len(trials)))):
        ax.plot(*lg["load_position"].T, color=c, lw=1, label=f"trial {n}")
    ax.set_title("robust ILC per trial", fontsize=9)
    ax.legend(fontsize=6)
    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    ax2.plot(*ref.T, "k--", lw=1.5, label="desired")
    ax2.plot(*logs["pd"]["load_position"].T, "C3", lw=1.2, label="PD")
    ax2.plot(*trials[compare]["load_position"].T, "C0", lw=1.2, label=f"ILC trial {compare}")
    ax2.set_title("ILC vs PD", fontsize=9)
    ax2.legend(fontsize=7)
    for a in (ax, ax2):
        a.set_xlabel("X [m]")
        a.set_ylabel("Y [m]")
        a.set_zlabel("Z [m]")
    fig.suptitle(f"Load path, 3 t (cf. Figs. 22-23) - {title}", fontsize=10)
    return _save(fig, path, left=0.0, right=0.93, bottom=0.05, top=0.9, wspace=0.15)


def lateral_forces(logs, compare, title, path):
    """Figs. 24-25: lateral force on each crane, PD and ILC (3 t)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, lg, name in ((axes[0], logs["pd"], "PD"), (axes[1], logs["ilc"][compare], f"robust ILC, trial {compare}")):
        t = lg["t"][: len(lg["lateral_forces"])]
        for i in range(3):
            ax.plot(t, lg["lateral_forces"][:, i], lw=1, label=f"crane {i + 1}")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("lateral force [N]")
    fig.suptitle(f"Lateral forces on the cranes, 3 t (cf. Figs. 24-25) - {title}", fontsize=10)
    return _save(fig, path, top=0.85)


def light_vs_heavy(logs_light, logs_heavy, compare, column, ylabel, what, title, path, zero_line=False, figs=""):
    """Figs. 26-31: cable forces (tensions) or slewing torques, 3 t vs 10 t, ILC trial ``compare``."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    for i, ax in enumerate(axes):
        for lg, name, c in ((logs_light, "3 t", "C0"), (logs_heavy, "10 t", "C3")):
            trial = lg["ilc"][compare]
            y = column(trial)[:, i]
            ax.plot(trial["t"][: len(y)], y, color=c, lw=1, label=name)
        if zero_line:
            ax.axhline(0.0, color="0.4", ls=":", lw=0.8, label="slack below")
        ax.set_title(f"{what} {i + 1}", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
    axes[0].set_ylabel(ylabel)
    fig.suptitle(f"{what}s, robust ILC trial {compare}, 3 t vs 10 t ({figs}) - {title}", fontsize=10)
    return _save(fig, path, top=0.85)


def driving_power(logs, compare, title, path):
    """Figs. 32-33: driving power of the winches and slewing motors, ILC and PD (3 t)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, lg, name in ((axes[0], logs["ilc"][compare], f"robust ILC, trial {compare}"), (axes[1], logs["pd"], "PD")):
        p = lg["actuator_powers"] / 1e3
        t = lg["t"][: len(p)]
        for j in (3, 4, 5, 0, 1, 2):
            ax.plot(t, p[:, j], lw=1, ls="-" if j >= 3 else ":",
                    label=("winch " if j >= 3 else "slewing ") + str(j % 3 + 1))
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=6, ncol=2)
    axes[0].set_ylabel("power tau q_dot [kW]")
    fig.suptitle(f"Driving power, 3 t (cf. Figs. 32-33, Table 2) - {title}", fontsize=10)
    return _save(fig, path, top=0.85)


def load_error_per_trial(summary_cfg, title, path):
    """Max load position error per trial for each payload, PD dashed (the learning curve)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.8))
    for (key, s), c in zip(summary_cfg.items(), ("C0", "C1", "C3")):
        e = s["ilc"]["max_load_error"]
        ax.semilogy(range(len(e)), e, "o-", color=c, label=f"ILC {tonnes(key)} t")
        ax.axhline(s["pd"]["max_load_error"], color=c, ls="--", lw=0.8, label=f"PD {tonnes(key)} t")
    ax.set_xlabel("trial j")
    ax.set_ylabel("max |P - P_d| [m]")
    ax.legend(fontsize=7, ncol=2)
    _no_minor_labels(ax)
    ax.set_title(f"Max load error per trial - {title}", fontsize=9)
    return _save(fig, path, left=0.13)


def load_error_vs_payload(summary_cfg, compare, paper_values, title, path):
    """Fig. 34: max load error vs payload, ILC trial ``compare``, PD and the paper's values."""
    import matplotlib.pyplot as plt

    masses = [s["payload_mass"] / 1000 for s in summary_cfg.values()]
    il = [s["ilc"]["max_load_error"][compare] for s in summary_cfg.values()]
    pd = [s["pd"]["max_load_error"] for s in summary_cfg.values()]
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.semilogy(masses, il, "o-", label=f"robust ILC, trial {compare}")
    ax.semilogy(masses, pd, "s--", label="PD")
    ax.semilogy(masses, paper_values, "k*", ms=9, label="paper (Fig. 34)")
    ax.set_xlabel("payload [t]")
    ax.set_ylabel("max |P - P_d| [m]")
    ax.legend(fontsize=8)
    _no_minor_labels(ax)
    ax.set_title(f"Max load error vs payload (cf. Fig. 34) - {title}", fontsize=9)
    return _save(fig, path, left=0.13)


def elastic_vs_rigid(elastic, rigid, names, path):
    """The elastic plant beside the rigid one, per trial (trial -1 = PD): max load error, peak tension, slack.

    ``elastic`` and ``rigid`` are two configurations' summaries ({payload key: run summary}) with the same
    controllers; ``names`` = (elastic name, rigid name).
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.9))
    for (key, el), c in zip(elastic.items(), ("C0", "C1", "C3")):
        rg, label = rigid[key], f"{tonnes(key)} t"
        trials = np.arange(-1, len(el["ilc"]["max_load_error"]))
        per = lambda s, name: [s["pd"][name]] + list(s["ilc"][name])  # noqa: E731
        axes[0].semilogy(trials, per(el, "max_load_error"), "o-", color=c, label=f"elastic {label}")
        axes[0].semilogy(trials, per(rg, "max_load_error"), "s--", color=c, lw=0.8, ms=3, label=f"rigid {label}")
        axes[1].plot(trials, np.asarray(per(el, "max_peak_dynamic_tension")) / 1e3, "o-", color=c,
                     label=f"peak, elastic {label}")
        axes[1].plot(trials, [max(q) / 1e3 for q in per(el, "quasi_static_tension")], ":", color=c,
                     label=f"quasi-static {label}")
        axes[1].plot(trials, [max(t) / 1e3 for t in per(rg, "max_cable_tension")], "s--", color=c, lw=0.8, ms=3,
                     label=f"max, rigid {label}")
        axes[2].plot(trials, [max(d) for d in per(el, "slack_duration")], "o-", color=c, label=f"elastic {label}")
    axes[0].set_ylabel("max |P - P_d| [m]")
    _no_minor_labels(axes[0])
    axes[1].set_ylabel("cable tension [kN] (largest rope)")
    axes[2].set_ylabel("slack duration [s] (longest rope)")
    from matplotlib.ticker import MaxNLocator

    for ax, title in zip(axes, ("max load error per trial", "peak tension per trial", "slack per trial")):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("trial j (-1 = PD)")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=6, ncol=1 if ax is axes[2] else 2)
    fig.suptitle(f"Elastic vs rigid plant, same controllers and gains - {names[0]} vs {names[1]}", fontsize=10)
    return _save(fig, path, left=0.06, wspace=0.3, top=0.86)


def _configuration_figures(logs: dict, summary: dict, compare: int, label: str, path) -> list[str]:
    """Every figure of one configuration; ``path(stem)`` is the file of each."""
    light, heavy = logs[LIGHT_KEY], logs[HEAVY_KEY]
    s = summary[LIGHT_KEY]
    return [
        joint_tracking(light, label, path("joint_tracking")),
        max_errors_per_trial(s, "max_joint_error",
                             f"Max joint position errors per trial, 3 t (cf. Figs. 12-13) - {label}",
                             ("max |e| [m]", "max |e| [rad]"), path("max_joint_errors"),
                             {"cables": PAPER["joint_error"][3:], "slewing": PAPER["joint_error"][:3]}),
        max_errors_per_trial(s, "max_joint_velocity_error",
                             f"Max joint velocity errors per trial, 3 t (cf. Figs. 20-21) - {label}",
                             ("max |e_dot| [m/s]", "max |e_dot| [rad/s]"), path("max_velocity_errors"),
                             {"cables": PAPER["velocity_error_last"][3:], "slewing": PAPER["velocity_error_last"][:3]}),
        load_path(light, compare, label, path("load_path")),
        lateral_forces(light, compare, label, path("lateral_forces")),
        light_vs_heavy(light, heavy, compare, lambda lg: lg["cable_tensions"], "tension [N]", "Cable force",
                       label, path("cable_forces"), zero_line=True, figs="cf. Figs. 26-28"),
        light_vs_heavy(light, heavy, compare, lambda lg: lg["tau"][:, 0:3], "torque [N m]", "Slewing torque",
                       label, path("slewing_torques"), figs="cf. Figs. 29-31"),
        driving_power(light, compare, label, path("driving_power")),
        load_error_per_trial(summary, label, path("max_load_error_per_trial")),
        load_error_vs_payload(summary, compare, PAPER["load_error_vs_payload"], label, path("max_load_error_vs_payload")),
    ]


def make_all(all_logs: dict, summaries: dict, compare: int, out: Path) -> list[str]:
    """Every figure for every configuration (``<configuration>_<figure>.png`` in ``out``); returns the file names."""
    out = Path(out)
    names = []
    for cfg, logs in all_logs.items():
        angle = summaries[cfg][LIGHT_KEY].get("luffing_angle_deg")
        label = f"{cfg} (theta = {angle:g} deg)" if angle is not None else cfg
        names += _configuration_figures(logs, summaries[cfg], compare, label,
                                        lambda stem, cfg=cfg: out / f"{cfg}_{stem}.png")
    for cfg, logs in all_logs.items():
        twin = CONFIGURATIONS[cfg].rigid_twin if cfg in CONFIGURATIONS else None
        if twin in summaries:
            names.append(elastic_vs_rigid(summaries[cfg], summaries[twin], (cfg, twin),
                                          out / f"{cfg}_vs_{twin}.png"))
    return names
