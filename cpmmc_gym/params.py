"""Physical parameters of the CPMMC (Table 1 of Qian, Zi & Ding 2015) and the
modelling choices the paper leaves open.

The numba kernels of :mod:`cpmmc_gym.kinematics` and :mod:`cpmmc_gym.dynamics`
read the parameters from one flat float64 vector, :meth:`CPMMCParams.vector`;
the ``IDX_*`` constants below name its slots.  The payload mass is *not* in
that vector: it is passed per state so that a batch can hold different loads
(domain randomisation in the vector env).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np

__all__ = ["CPMMCParams", "CABLE_MODELS", "ELASTIC_DEFAULTS"]

#: the known cable models (``CPMMCParams.cable``)
CABLE_MODELS = ("rigid", "elastic")

#: defaults of the elastic-only fields (docs/model.md s. 10.6, handbook estimates):
#: a 20 mm 6x36 IWRC hoist rope (metallic area 0.58 pi d^2 / 4 = 182 mm^2,
#: rope modulus 100 GPa on that area -> EA = 1.8e7 N), 2 % of critical
#: axial damping, 1000 kg of drum and motor inertia reflected to the rope
ELASTIC_DEFAULTS = {"rope_stiffness": 1.8e7, "rope_damping": 0.02, "winch_mass": 1000.0}

# Slots of the rope vector (:meth:`CPMMCParams.rope_vector`) read by the elastic kernels.
IDX_ROPE_EA = 0
IDX_ROPE_ZETA = 1
IDX_WINCH_MASS = 2
N_ROPE_PARAMS = 3

# Slots of the parameter vector read by the kernels.
IDX_G = 0
IDX_BOOM_MASS = 1
IDX_TURRET_INERTIA = 2
IDX_D = 3
IDX_L = 4
IDX_H = 5
IDX_F = 6
IDX_S = 7
IDX_LS = 8
IDX_THETA = 9
IDX_LG = 10
IDX_TIP_DISTANCE = 11
IDX_OX = 12  # 12, 13, 14: x of O_1..O_3
IDX_OY = 15  # 15, 16, 17: y of O_1..O_3
IDX_PSI = 18  # 18, 19, 20: home headings psi_1..psi_3
IDX_SINGULAR_TOL = 21
IDX_COS_THETA = 22  # cos and sin of the fixed luffing angle, precomputed
IDX_SIN_THETA = 23
N_PARAMS = 24


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"CPMMCParams.{name} must be a finite number > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ValueError(f"CPMMCParams.{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class CPMMCParams:
    """Parameters of the three-crane cable parallel manipulator.

    All values are SI (kg, m, rad, s).  Defaults are Table 1 of the paper
    (light duty, 3 t) plus the documented readings of what the paper leaves
    open (``luffing_angle``, ``tip_to_load_distance``).

    Parameters
    ----------
    payload_mass : float
        Load mass ``m`` [kg].  Table 1: 3000 (light duty); 7000 and 10000 in
        the payload sweep.
    gravity : float
        ``g`` [m/s^2].
    boom_mass : float
        Boom mass ``m_L`` [kg] (thin uniform rod).
    turret_inertia : float
        Turret inertia ``J_r`` about the slewing axis [kg m^2].
    crane_spacing : float
        ``D``, distance between slewing centres [m]; the cranes stand on an
        equilateral triangle of side ``D`` (eqs. 2-4).
    boom_length : float
        ``L`` [m].
    cylinder_foot_height : float
        ``h``, vertical distance boom foot to cylinder foot [m].
    cylinder_foot_offset : float
        ``f``, horizontal distance boom foot to cylinder foot [m].
    boom_foot_offset : float
        ``s``, horizontal distance boom foot to slewing axis [m].
    boom_cog_distance : float
        ``l_g``, boom foot to the boom's centre of gravity [m] (``L/2``).
    cylinder_pivot_distance : float
        ``l_s``, boom foot to the cylinder's upper pivot [m].
    luffing : {"fixed", "actuated"}
        ``"fixed"``: the paper's 6-input case study, theta held at
        ``luffing_angle``, q = [phi_1..3, l_1..3].  ``"actuated"``: the full
        9-input model, q = [phi_1..3, l_1..3, l_c1..3].
    luffing_angle : float
        Fixed luffing angle theta [rad] of the 6-input model.  **Not given by
        the paper.**  Default 75 deg: it is the smallest of the candidate
        angles (50, 60, 70, 75 deg) at which the eq. 97 helix can be tracked
        with taut cables.  The helix's exact inverse dynamics needs a minimum
        cable tension of +1.3 kN (3 t) and +4.5 kN (10 t) at 75 deg, but
        -1.7 kN (a pushing cable, impossible) during the first 0.27 s at
        70 deg.  The cable direction matrix is also best conditioned there
        (condition number <= 3.1 along the helix; 4.1 at 70 deg, 29 at 50
        deg), and the tips (19.3 m high) stay above the helix's top (13 m).
    tip_to_load_distance : float
        ``d`` [m], horizontal distance from each boom tip to the load, the
        second inverse-kinematics constraint of the 9-input model (eqs.
        32-35).  **Not given by the paper.**  Default 7.0 m: theta is then
        73.2-79.1 deg along the helix (76 deg at the centroid), close to the
        fixed-luffing default, and the helix's inverse dynamics keeps every
        cable above +1.0 kN (3 t); with d = 5 m (theta ~ 70 deg) a cable
        would have to push (-2.5 kN).
    singular_tolerance : float
        Geometry is declared singular when the load is closer than this
        fraction of the cable length to the plane of the boom tips
        (the trilateration root becomes a double root and the cable
        direction matrix loses rank).  Default 0.02.
    cable : {"rigid", "elastic"}
        ``"rigid"`` (default): the paper's massless inextensible cables and
        massless winches (docs/model.md s. 5-9).  ``"elastic"``: ropes that
        stretch, go slack and snap taut, winches with a reflected inertia,
        the load's position and velocity part of the state (s. 10,
        :mod:`cpmmc_gym.elastic`).  The rigid fields keep their meaning in
        both; the rigid M, C, G of :class:`CPMMCModel` are the elastic
        plant's nominal model.
    rope_stiffness : float, optional
        Axial rigidity EA of each rope [N] (elastic only; a rope of
        unstretched length l has the stiffness EA / l).  Default 1.8e7 N: a
        20 mm 6x36 IWRC hoist rope, metallic area about 182 mm^2 (fill
        factor 0.58) times a rope modulus of about 100 GPa (handbook
        estimates, docs/model.md s. 10.6).
    rope_damping : float, optional
        Damping ratio zeta of each rope's axial mode (elastic only, >= 0;
        Kelvin-Voigt, c_i = 2 zeta sqrt(k_i m*), docs/model.md s. 10.2).
        Default 0.02 (estimate: a few per cent of critical is measured on
        steel wire ropes).
    winch_mass : float, optional
        Reflected inertia of each winch (drum, gearbox, motor) at the rope
        [kg] (elastic only, > 0).  Default 1000 kg (estimate for a
        hydraulic hoist with a 0.4 m drum, docs/model.md s. 10.6).

    Elastic-only fields left at None take :data:`ELASTIC_DEFAULTS` when
    ``cable="elastic"``; given explicitly with ``cable="rigid"`` they raise
    (they would be silently ignored).  :meth:`replace` drops them when it
    switches a parameter set to ``cable="rigid"`` without naming them.
    """

    payload_mass: float = 3000.0
    gravity: float = 9.81
    boom_mass: float = 2000.0
    turret_inertia: float = 4000.0
    crane_spacing: float = 20.0
    boom_length: float = 20.0
    cylinder_foot_height: float = 1.5
    cylinder_foot_offset: float = 2.45
    boom_foot_offset: float = 0.25
    boom_cog_distance: float = 10.0
    cylinder_pivot_distance: float = 7.0
    luffing: Literal["fixed", "actuated"] = "fixed"
    luffing_angle: float = math.radians(75.0)
    tip_to_load_distance: float = 7.0
    singular_tolerance: float = 0.02
    cable: Literal["rigid", "elastic"] = "rigid"
    rope_stiffness: float | None = None
    rope_damping: float | None = None
    winch_mass: float | None = None
    _vector: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in (
            "payload_mass",
            "gravity",
            "boom_mass",
            "crane_spacing",
            "boom_length",
            "cylinder_foot_offset",
            "boom_cog_distance",
            "cylinder_pivot_distance",
            "tip_to_load_distance",
            "singular_tolerance",
        ):
            _positive(name, getattr(self, name))
        for name in ("turret_inertia", "cylinder_foot_height", "boom_foot_offset"):
            _non_negative(name, getattr(self, name))
        if self.luffing not in ("fixed", "actuated"):
            raise ValueError(
                f"CPMMCParams.luffing must be 'fixed' or 'actuated', got {self.luffing!r}"
            )
        if not (
            isinstance(self.luffing_angle, (int, float))
            and 0.0 < self.luffing_angle < math.pi / 2
        ):
            raise ValueError(
                "CPMMCParams.luffing_angle must lie in (0, pi/2) rad, "
                f"got {self.luffing_angle!r}"
            )
        if self.boom_cog_distance > self.boom_length:
            raise ValueError(
                "CPMMCParams.boom_cog_distance must be <= boom_length "
                f"({self.boom_length}), got {self.boom_cog_distance}"
            )
        if self.cylinder_pivot_distance > self.boom_length:
            raise ValueError(
                "CPMMCParams.cylinder_pivot_distance must be <= boom_length "
                f"({self.boom_length}), got {self.cylinder_pivot_distance}"
            )
        if self.singular_tolerance >= 1.0:
            raise ValueError(
                f"CPMMCParams.singular_tolerance must lie in (0, 1), got {self.singular_tolerance}"
            )
        if self.luffing == "fixed" and self.boom_length * math.cos(self.luffing_angle) <= self.boom_foot_offset:
            raise ValueError(
                "CPMMCParams.luffing_angle puts the boom tip behind the slewing axis "
                "(L cos(theta) <= s); choose a smaller angle"
            )
        self._validate_cable()
        object.__setattr__(self, "_vector", self._build_vector())

    def _validate_cable(self) -> None:
        """The cable model and its fields (docs/model.md s. 10): fill elastic defaults, reject stray fields."""
        if self.cable not in CABLE_MODELS:
            raise ValueError(
                f"CPMMCParams.cable must be one of {', '.join(repr(c) for c in CABLE_MODELS)}, got {self.cable!r}"
            )
        if self.cable == "rigid":
            given = [name for name in ELASTIC_DEFAULTS if getattr(self, name) is not None]
            if given:
                raise ValueError(
                    f"CPMMCParams.{given[0]} is a field of the elastic plant; it has no effect with "
                    f"cable='rigid' (set cable='elastic', or leave {', '.join(given)} at None)"
                )
            return
        for name, default in ELASTIC_DEFAULTS.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, default)
        _positive("rope_stiffness", self.rope_stiffness)
        _positive("winch_mass", self.winch_mass)
        _non_negative("rope_damping", self.rope_damping)
        object.__setattr__(self, "_rope_vector", self._build_rope_vector())

    # ------------------------------------------------------------------ derived
    @property
    def dof(self) -> int:
        """Number of generalized coordinates: 6 (fixed luffing) or 9 (actuated)."""
        return 6 if self.luffing == "fixed" else 9

    @property
    def slewing_centres(self) -> np.ndarray:
        """O_1, O_2, O_3 (eqs. 2-4), shape (3, 3), one row per crane [m]."""
        D = self.crane_spacing
        return np.array([[0.0, 0.0, 0.0], [D, 0.0, 0.0], [D / 2, D * math.sqrt(3) / 2, 0.0]])

    @property
    def centroid(self) -> np.ndarray:
        """Centroid c of the cranes' triangle, shape (3,) [m]."""
        return self.slewing_centres.mean(axis=0)

    @property
    def home_headings(self) -> np.ndarray:
        """psi_i, horizontal direction from O_i to the centroid [rad], shape (3,)."""
        d = self.centroid[None, :2] - self.slewing_centres[:, :2]
        return np.arctan2(d[:, 1], d[:, 0])

    @property
    def boom_inertia_luffing(self) -> float:
        """Jbar = m_L L^2 / 3, boom inertia about its foot (eq. 49) [kg m^2]."""
        return self.boom_mass * self.boom_length**2 / 3.0

    def slewing_inertia(self, theta: float | np.ndarray) -> float | np.ndarray:
        """Jtilde(theta) + J_r: boom (eq. 50) plus turret inertia about the slewing axis."""
        return self.boom_mass * self.boom_length**2 * np.cos(theta) ** 2 / 3.0 + self.turret_inertia

    def vector(self) -> np.ndarray:
        """The flat float64 parameter vector read by the numba kernels (read-only)."""
        return self._vector

    @property
    def elastic(self) -> bool:
        """Whether the plant has elastic cables (``cable == "elastic"``)."""
        return self.cable == "elastic"

    def rope_vector(self) -> np.ndarray:
        """(EA, zeta, m_w), the read-only vector the elastic kernels read (slots ``IDX_ROPE_*``).

        Raises
        ------
        ValueError
            With ``cable="rigid"``: the rigid plant has no ropes.
        """
        if not self.elastic:
            raise ValueError("CPMMCParams.cable is 'rigid': rope_vector() needs cable='elastic'")
        return self._rope_vector

    def replace(self, **changes) -> "CPMMCParams":
        """A copy with some fields changed (validated again).

        Switching to ``cable="rigid"`` drops the elastic-only fields that
        ``changes`` does not name (naming one still raises).
        """
        values = {k: v for k, v in asdict(self).items() if k not in ("_vector", "_rope_vector")}
        if changes.get("cable") == "rigid":
            for name in ELASTIC_DEFAULTS:
                values[name] = None
        values.update(changes)
        return CPMMCParams(**values)

    def _build_rope_vector(self) -> np.ndarray:
        v = np.zeros(N_ROPE_PARAMS)
        v[IDX_ROPE_EA] = self.rope_stiffness
        v[IDX_ROPE_ZETA] = self.rope_damping
        v[IDX_WINCH_MASS] = self.winch_mass
        v.setflags(write=False)
        return v

    def _build_vector(self) -> np.ndarray:
        v = np.zeros(N_PARAMS)
        v[IDX_G] = self.gravity
        v[IDX_BOOM_MASS] = self.boom_mass
        v[IDX_TURRET_INERTIA] = self.turret_inertia
        v[IDX_D] = self.crane_spacing
        v[IDX_L] = self.boom_length
        v[IDX_H] = self.cylinder_foot_height
        v[IDX_F] = self.cylinder_foot_offset
        v[IDX_S] = self.boom_foot_offset
        v[IDX_LS] = self.cylinder_pivot_distance
        v[IDX_THETA] = self.luffing_angle
        v[IDX_LG] = self.boom_cog_distance
        v[IDX_TIP_DISTANCE] = self.tip_to_load_distance
        O = self.slewing_centres
        v[IDX_OX : IDX_OX + 3] = O[:, 0]
        v[IDX_OY : IDX_OY + 3] = O[:, 1]
        v[IDX_PSI : IDX_PSI + 3] = self.home_headings
        v[IDX_SINGULAR_TOL] = self.singular_tolerance
        v[IDX_COS_THETA] = math.cos(self.luffing_angle)
        v[IDX_SIN_THETA] = math.sin(self.luffing_angle)
        v.setflags(write=False)
        return v
