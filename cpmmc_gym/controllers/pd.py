"""PD tracking with model feedforward: the paper's baseline (MODEL.md s. 7)."""

from __future__ import annotations

import numpy as np

from .base import Controller, check_layout, gain_vector, joint_errors
from .feedforward import Feedforward

__all__ = ["PDController", "paper_gains", "plant_scaled_gains"]


def paper_gains(dof: int) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 99: K_p0 = 2 K_d0 = diag(3000, 3000, 3000, 1500, 1500, 1500).

    The paper has no luffing cylinders in its case study; for the 9-input
    model we give the cylinders the cable gains (our choice, documented).
    """
    kp = np.array([3000.0] * 3 + [1500.0] * (dof - 3))
    return kp, kp / 2.0


def plant_scaled_gains(
    model, omega: float = 2.0, zeta: float = 1.0, payload_mass: float | None = None, q0=None
) -> tuple[np.ndarray, np.ndarray]:
    """Gains scaled to the plant: K_p = omega^2 I_eff, K_d = 2 zeta omega I_eff per joint.

    I_eff is the diagonal of M at the pose ``q0`` (default: the start of the helix, theta =
    75 deg: slewing 2.19e4 kg m^2, boom plus turret, the load adding nothing
    to first order because each boom points at the load; cables 7.9e3-8.3e3
    kg for 3 t and 2.6e4-2.8e4 kg for 10 t, the load seen through the cable
    Jacobian), so every joint gets closed-loop natural frequency ~omega.  Choice (not the
    paper's): with the literal eq. 99 gains the loop is 0.37 rad/s (slewing) and
    0.44 rad/s (cables) for 3 t, against a 1.57 rad/s helix.

    Parameters
    ----------
    model : CPMMCModel
    omega : float
        Target natural frequency [rad/s], > 0.
    zeta : float
        Damping ratio, > 0.
    payload_mass : float, optional
        Payload [kg] the gains are tuned for; default the model's.  Pass the
        light-duty 3000 kg to run heavier loads with the same gains, as the
        paper does (one set of gains for the whole payload sweep).
    q0 : (dof,) array, optional
        Pose at which M is taken; ``from_env`` passes the env's q_d(0), so a
        user reference gets gains tuned at its own start.
    """
    from ..trajectory import HelixPath

    for name, v in (("omega", omega), ("zeta", zeta)):
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if q0 is None:
        q0 = model.inverse_kinematics(HelixPath().position(0.0))
    inertia = np.diag(model.mass_matrix(q0, payload_mass=payload_mass))
    return omega**2 * inertia, 2.0 * zeta * omega * inertia


class PDController(Controller):
    """tau = tau_ff(q_d) + K_p e + K_d e_dot, e = q_d - q.

    With the same gains and feedforward this is exactly the first trial (j = 0)
    of :class:`~cpmmc_gym.controllers.RobustILC`: tau = T_{-1}(t) + K_p0 e +
    K_d0 e_dot, so the two differ only by learning.  The command is returned
    unclipped (the env clips to its action limits).

    Parameters
    ----------
    model : CPMMCModel
        The env's model, for the feedforward.
    kp, kd : (dof,) arrays
        Diagonal gains [N m/rad, N/m; N m s/rad, N s/m].
    feedforward : {"none", "gravity", "inverse_dynamics"}
        Model term along q_d (the ILC's T_{-1}).
    layout : dict
        The env's ``observation_structure``.
    """

    def __init__(self, model, kp, kd, layout: dict, feedforward: str = "gravity"):
        self.model = model
        self.dof = model.dof
        self.kp = gain_vector("kp", kp, self.dof)
        self.kd = gain_vector("kd", kd, self.dof)
        self.layout = check_layout(layout)
        self.feedforward = Feedforward(model, feedforward)

    @classmethod
    def from_paper(cls, model, layout: dict, feedforward: str = "gravity") -> "PDController":
        """Eq. 99 gains exactly."""
        kp, kd = paper_gains(model.dof)
        return cls(model, kp, kd, layout, feedforward)

    @classmethod
    def from_env(
        cls,
        env,
        gains: str = "plant",
        feedforward: str = "gravity",
        omega: float = 2.0,
        zeta: float = 1.0,
        gain_payload_mass: float | None = None,
    ) -> "PDController":
        """Build from an env: ``gains="paper"`` (eq. 99) or ``"plant"``.

        ``"plant"``: :func:`plant_scaled_gains` with ``omega`` [rad/s],
        ``zeta`` and the payload ``gain_payload_mass`` [kg] the gains are
        tuned for (default: the env's).
        """
        u = env.unwrapped
        if gains == "paper":
            return cls.from_paper(u.model, u.observation_structure, feedforward)
        if gains == "plant":
            kp, kd = plant_scaled_gains(
                u.model, omega=omega, zeta=zeta, payload_mass=gain_payload_mass, q0=u.reference.q[0]
            )
            return cls(u.model, kp, kd, u.observation_structure, feedforward)
        raise ValueError(f"gains must be 'paper' or 'plant', got {gains!r}")

    def act(self, obs, info) -> np.ndarray:
        e, ed = joint_errors(obs, self.layout)
        return self.feedforward(info) + self.kp * e + self.kd * ed
