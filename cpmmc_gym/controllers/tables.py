"""PD gains and gravity feedforward along a reference, for any payload mass at the cost of a few vector ops.

The load terms of the model are affine in the payload mass m (the load is a
point mass hung from massless cables):

    G(q; m)         = G(q; 0) + m G_1(q)
    diag M(q_0; m)  = diag M(q_0; 0) + m d_1

so :class:`PDTables` evaluates :func:`~cpmmc_gym.controllers.pd.plant_scaled_gains`
and the gravity vector along the reference at two masses once, and any
further mass (or an (N,) batch of masses, e.g. one per env of a vector env)
is a multiply-add.  The numbers equal those of
:meth:`PDController.from_env <cpmmc_gym.controllers.PDController.from_env>`
for an env of that load (to rounding, tested).
"""

from __future__ import annotations

import numpy as np

from .pd import paper_gains, plant_scaled_gains

__all__ = ["PDTables", "pd_tables"]

PD_GAIN_KINDS = ("plant", "paper")
PD_TABLE_FEEDFORWARDS = ("gravity", "none")


class PDTables:
    """(K_p(m), K_d(m), G_m(q_d[k]) for every k) of a PD on ``model`` along ``reference_q``.

    Parameters
    ----------
    model : CPMMCModel
        Geometry and parameters (its own payload mass is only the first of
        the two masses the affine terms are fitted through).
    reference_q : (K+1, dof) array
        q_d at every step.
    gains : {"plant", "paper"}
        :func:`plant_scaled_gains` at ``q0`` (default ``reference_q[0]``, as
        ``PDController.from_env``) for each mass, or the eq. 99 gains.
    feedforward : {"gravity", "none"}
        G(q_d[k]; m), or zeros.
    omega, zeta : float
        Of :func:`plant_scaled_gains`.
    q0 : (dof,) array, optional
        Pose of the plant gains' mass matrix.
    """

    def __init__(self, model, reference_q, gains: str = "plant", feedforward: str = "gravity",
                 omega: float = 2.0, zeta: float = 1.0, q0=None):
        if gains not in PD_GAIN_KINDS:
            raise ValueError(f"gains must be one of {PD_GAIN_KINDS}, got {gains!r}")
        if feedforward not in PD_TABLE_FEEDFORWARDS:
            raise ValueError(f"feedforward must be one of {PD_TABLE_FEEDFORWARDS}, got {feedforward!r}")
        q = np.asarray(reference_q, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != model.dof:
            raise ValueError(f"reference_q must have shape (K+1, {model.dof}), got {q.shape}")
        self.dof = model.dof
        self.gains = gains
        self.feedforward = feedforward
        self.q0 = q[0] if q0 is None else np.asarray(q0, dtype=np.float64)
        m_a = float(model.payload_mass)
        m_b = 2.0 * m_a
        self._m_a = m_a
        n = q.shape[0]
        if gains == "plant":
            kp_a, kd_a = plant_scaled_gains(model, omega=omega, zeta=zeta, payload_mass=m_a, q0=self.q0)
            kp_b, kd_b = plant_scaled_gains(model, omega=omega, zeta=zeta, payload_mass=m_b, q0=self.q0)
            self._kp = (kp_a, (kp_b - kp_a) / (m_b - m_a))
            self._kd = (kd_a, (kd_b - kd_a) / (m_b - m_a))
        else:
            kp, kd = paper_gains(self.dof)
            self._kp = (kp, np.zeros_like(kp))
            self._kd = (kd, np.zeros_like(kd))
        if feedforward == "gravity":
            G_a = model.gravity_vector(q, payload_mass=np.full(n, m_a))
            G_b = model.gravity_vector(q, payload_mass=np.full(n, m_b))
            self._G = (G_a, (G_b - G_a) / (m_b - m_a))
        else:
            self._G = (np.zeros_like(q), np.zeros_like(q))

    def __call__(self, payload_mass):
        """(kp, kd, G) for ``payload_mass`` [kg]: (dof,), (dof,), (K+1, dof); for an (N,) array of masses
        (N, dof), (N, dof), (N, K+1, dof)."""
        m = np.asarray(payload_mass, dtype=np.float64)
        if not (np.isfinite(m).all() and (m > 0).all()):
            raise ValueError(f"payload_mass must be finite and > 0 [kg], got {payload_mass!r}")
        dm = m - self._m_a
        kp = self._kp[0] + dm[..., None] * self._kp[1]
        kd = self._kd[0] + dm[..., None] * self._kd[1]
        G = self._G[0] + dm[..., None, None] * self._G[1]
        return kp, kd, G


def pd_tables(model, reference_q, gains: str = "plant", omega: float = 2.0, zeta: float = 1.0,
              payload_mass=None, feedforward: str = "gravity", q0=None):
    """(kp, kd, G_table) of a PD along ``reference_q`` for ``payload_mass`` (default the model's).

    One-shot form of :class:`PDTables` (keep a :class:`PDTables` to evaluate
    many masses).
    """
    tables = PDTables(model, reference_q, gains=gains, feedforward=feedforward, omega=omega, zeta=zeta, q0=q0)
    return tables(model.payload_mass if payload_mass is None else payload_mass)
