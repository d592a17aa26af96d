"""What the reproduction runs: payloads, env settings and the controller configurations (docs/model.md s. 7-8).

The payloads are defined once, in :data:`PAYLOADS`; every payload key of the
summaries, ``metrics.json`` and the report comes from :func:`payload_key`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

#: Payloads of the sweep (Fig. 34) [kg]; 3 t is light duty, 10 t heavy duty.
PAYLOADS = (3000.0, 7000.0, 10000.0)
#: Light- and heavy-duty payloads [kg] (Figs. 26-31); the paper's single-payload figures are at LIGHT.
LIGHT, HEAVY = PAYLOADS[0], PAYLOADS[-1]
#: The paper's "fifth iteration": our trial j = 5, i.e. after five learning
#: updates (trial 0 has no memory and equals PD).  The paper counts the run
#: without learning as its first iteration in Fig. 25's caption ("sixth").
COMPARE_TRIAL = 5
#: Env settings shared by every run: trials always complete (docs/model.md s. 7).  The rigid cables
#: may then push; the slack steps are counted, not fatal.
ENV_KWARGS = {"terminate_on_slack": False, "max_load_error": 1000.0}
#: The paper's plant (rigid cables) and the elastic-cable plant (docs/model.md s. 10), values of the env keyword ``cable``.
RIGID, ELASTIC = "rigid", "elastic"
#: Diagnostic feedforward of the slack study (not a reading of the paper): see :class:`ExactStartFeedforward`.
EXACT_START = "gravity_exact_start"


def payload_key(payload_mass: float) -> str:
    """The key of a payload in summaries and ``metrics.json``: its mass in kg as an integer, e.g. ``"3000"``."""
    return f"{int(payload_mass)}"


#: Keys of the light- and heavy-duty payloads.
LIGHT_KEY, HEAVY_KEY = payload_key(LIGHT), payload_key(HEAVY)


def tonnes(payload: float | str) -> str:
    """A payload (mass [kg] or :func:`payload_key`) in tonnes for text, e.g. ``"3"`` or ``"0.5"``."""
    return f"{float(payload) / 1000:g}"


@dataclass(frozen=True)
class Configuration:
    """One controller set-up, used by both PD and ILC (they differ only by learning).

    Parameters
    ----------
    name, title, why
        Key, one-line title and the reasons for the choices (the report prints them).
    gains
        ``"paper"`` (eq. 99) or ``"plant"`` (``plant_scaled_gains`` at ``omega`` [rad/s] and damping
        ratio ``zeta`` for the payload ``gain_payload_mass`` [kg], then kept fixed for every load).
    luffing_angle_deg
        Luffing angle theta [deg]; None = the env's default (``CPMMCParams``).  The paper gives none.
    feedforward
        T_{-1} and PD's bias: a kind of ``cpmmc_gym.controllers.feedforward``, or :data:`EXACT_START`.
    beta_slope, robust_gain, lam
        The ILC's open choices (eqs. 82-84): beta(j) = 1 + beta_slope j; E (None =
        ``default_robust_gain``); Lambda.
    cable
        The plant: :data:`RIGID` (the paper's) or :data:`ELASTIC` (ropes that stretch, go slack and snap
        taut, with the env's default rope and winch, docs/model.md s. 10.6).
    rigid_twin
        For a configuration on the elastic plant: the name of the configuration it repeats on the rigid
        plant (same controllers and gains), which the report sets beside it.  None otherwise.
    """

    name: str
    title: str
    gains: str
    omega: float = 2.0
    zeta: float = 1.0
    gain_payload_mass: float | None = LIGHT
    luffing_angle_deg: float | None = None
    feedforward: str = "gravity"
    beta_slope: float = 0.2
    robust_gain: tuple | None = None
    lam: float = 1.0
    cable: str = RIGID
    rigid_twin: str | None = None
    why: str = ""

    def env_kwargs(self, payload_mass: float, duration: float) -> dict:
        """Keyword arguments of ``gym.make("CPMMC-v0", ...)`` for one payload [kg] and trial length [s].

        This is the one place where a configuration chooses its plant: the geometry, and the cable
        model (``cable``; the rigid plant's kwargs carry no ``cable`` keyword, the env's default).
        """
        kw = dict(ENV_KWARGS, payload_mass=float(payload_mass), duration=duration)
        if self.cable != RIGID:
            kw["cable"] = self.cable
        if self.luffing_angle_deg is not None:
            from cpmmc_gym import CPMMCParams

            kw["params"] = CPMMCParams(luffing_angle=math.radians(self.luffing_angle_deg))
        return kw

    def pd(self, env):
        """The PD baseline on ``env`` (T_{-1} + K_p0 e + K_d0 e_dot, the ILC's trial 0)."""
        from cpmmc_gym.controllers import PDController

        ctrl = PDController.from_env(env, feedforward=self._feedforward_kind(), **self._gain_kwargs())
        return self._with_feedforward(ctrl, env)

    def ilc(self, env):
        """The robust ILC (eqs. 82-84) on ``env``."""
        from cpmmc_gym.controllers import RobustILC

        ctrl = RobustILC.from_env(env, feedforward=self._feedforward_kind(), beta=self.beta_slope,
                                  robust_gain=self.robust_gain, lam=self.lam, **self._gain_kwargs())
        return self._with_feedforward(ctrl, env)

    def _gain_kwargs(self) -> dict:
        return {"gains": self.gains, "omega": self.omega, "zeta": self.zeta,
                "gain_payload_mass": self.gain_payload_mass}

    def _feedforward_kind(self) -> str:
        # EXACT_START is built on the gravity feedforward, then patched in by _with_feedforward
        return "gravity" if self.feedforward == EXACT_START else self.feedforward

    def _with_feedforward(self, ctrl, env):
        if self.feedforward == EXACT_START:
            ctrl.feedforward = ExactStartFeedforward(env.unwrapped.model, ctrl.feedforward)
        return ctrl


class ExactStartFeedforward:
    """Gravity feedforward, except the exact inverse dynamics at step k = 0.

    With the same initial state every trial, e_j(0) = e_dot_j(0) = y_j(0) = 0,
    so T_j(0) = T_{-1}(0): step 0 is never learnt.  This feedforward removes
    that one unlearnable step, to test whether it is what slackens the cables.
    """

    kind = EXACT_START

    def __init__(self, model, gravity):
        from cpmmc_gym.controllers.feedforward import Feedforward

        self._gravity = gravity
        self._exact = Feedforward(model, "inverse_dynamics")

    def __call__(self, info, indices=None):
        """tau_ff at the step of ``info`` (the ``Feedforward`` protocol: one env's info, or N envs' with ``indices``)."""
        import numpy as np

        gravity = self._gravity(info, indices)
        first = np.asarray(info["k"]) == 0
        if not first.any():
            return gravity
        exact = self._exact(info, indices)
        return exact if first.all() else np.where(first[:, None], exact, gravity)


def variant(base: Configuration, key: str, overrides: dict) -> Configuration:
    """``base`` renamed ``key`` with ``overrides``; ``robust_gain_scale`` sets E to that multiple of the default."""
    from cpmmc_gym.controllers import default_robust_gain

    kw = dict(overrides)
    scale = kw.pop("robust_gain_scale", None)
    if scale is not None:
        kw["robust_gain"] = tuple(scale * default_robust_gain(6))
    return replace(base, name=key, **kw)


CONFIGURATIONS = {
    "paper": Configuration(
        name="paper",
        title="Paper as printed (eq. 99 gains, gravity T_{-1}, the env's default geometry)",
        gains="paper",
        why=(
            "The paper's law and gains exactly. Open points read as: T_{-1} = G(q_d) (gravity along the "
            "reference, so PD = ILC's trial 0), beta(j) = 1 + 0.2 j, E = 20 N m / 10 N (a tenth of the eq. 98 "
            "disturbance amplitudes), Lambda = 1 (y = e_dot + e, eq. 84), the luffing angle theta of the env's "
            "default geometry (the paper gives none)."
        ),
    ),
    "plant": Configuration(
        name="plant",
        title="Plant-scaled (omega = 2 rad/s gains tuned for 3 t, gravity T_{-1}, the env's default geometry)",
        gains="plant",
        omega=2.0,
        gain_payload_mass=LIGHT,
        why=(
            "Gains K_p = omega^2 I, K_d = 2 zeta omega I (zeta = 1) with I the diagonal of M at the start of "
            "the helix for the 3 t load (values in the table above), omega = 2 rad/s: a loop several times "
            "faster than eq. 99's on this plant, yet slow enough that PD alone leaves an error for the learning "
            "to remove (table below). The gains stay those of 3 t for 7 and 10 t, as in the paper (one set of "
            "gains for the sweep); gains re-scaled per load would make the closed loop mass-independent and hide "
            "the payload effect of Fig. 34. Gravity feedforward as T_{-1}, not the exact inverse dynamics: with "
            "it PD alone already tracks closely and there is little left to learn but the disturbance (slack "
            "study, row `id`). Geometry, beta, E and Lambda as in 'paper'. omega = 2 rad/s is the default of "
            "plant_scaled_gains and the value of docs/model.md's prototype, not a value searched for; the sensitivity "
            "table shows which conclusions depend on it and on theta."
        ),
    ),
}
CONFIGURATIONS["plant_elastic"] = replace(
    CONFIGURATIONS["plant"],
    name="plant_elastic",
    title="`plant` on the elastic-cable plant (the rigid model's gains and ILC, default rope and winch)",
    cable=ELASTIC,
    rigid_twin="plant",
    why=(
        "Exactly `plant`'s controllers and gains (tuned on the rigid model for 3 t), run on ropes that stretch, "
        "go slack and snap taut (cable='elastic', the env's default 6x36 IWRC rope and winch inertia, "
        "docs/model.md s. 10.6): does the ILC, designed and tuned for rigid cables, still learn on a plant "
        "where slack is physics, and how large are the snap loads? On this plant slack is costed, not fatal, "
        "and a slack step is one that ends with a rope slack or in which a rope snapped taut."
    ),
)
