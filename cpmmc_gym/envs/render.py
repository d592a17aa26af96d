"""Matplotlib rendering of the CPMMC (imported only when a render mode is asked for)."""

from __future__ import annotations

import numpy as np
from gymnasium.error import DependencyNotInstalled


class CPMMCRenderer:
    """Draws the slewing centres, booms, cables, load and the reference path in 3-D."""

    def __init__(self, model, reference, mode: str):
        try:
            import matplotlib

            if mode == "rgb_array":
                matplotlib.use("Agg", force=False)
            import matplotlib.pyplot as plt
        except ImportError as exc:
            raise DependencyNotInstalled(
                'matplotlib is not installed, run `pip install "cpmmc-gym[plots]"`'
            ) from exc
        self.plt = plt
        self.model = model
        self.reference = reference
        self.mode = mode
        self.fig = plt.figure(figsize=(6, 6), dpi=80)
        self.ax = self.fig.add_subplot(projection="3d")
        if mode == "human":
            plt.ion()
            self.fig.show()

    def draw(self, q, P, t):
        ax = self.ax
        ax.cla()
        m = self.model
        O = m.params.slewing_centres
        tips = m.boom_tips(q)
        ang = m.params.home_headings + q[:3]
        u = np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], axis=1)
        feet = O - m.params.boom_foot_offset * u
        ref = self.reference.P
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "--", color="0.6", lw=1, label="reference")
        for i in range(3):
            ax.plot(*zip(O[i], O[i] + [0, 0, 0.01]), "ks", ms=6)
            ax.plot(*zip(feet[i], tips[i]), color="tab:orange", lw=3)
            ax.plot(*zip(tips[i], P), color="k", lw=1)
        ax.scatter(*P, color="tab:blue", s=60, label="load")
        ax.set_xlim(-2, 22)
        ax.set_ylim(-4, 20)
        ax.set_zlim(0, 22)
        ax.set_xlabel("X [m]")
        ax.set_ylabel("Y [m]")
        ax.set_zlabel("Z [m]")
        ax.set_title(f"CPMMC  t = {t:.2f} s")
        ax.legend(loc="upper left")
        self.fig.canvas.draw()
        if self.mode == "rgb_array":
            buf = np.asarray(self.fig.canvas.buffer_rgba())
            return np.array(buf[..., :3])
        self.plt.pause(0.001)
        return None

    def close(self):
        self.plt.close(self.fig)
