"""CPMMCParams: Table 1 defaults, derived geometry, validation, replace."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cpmmc_gym import CPMMCModel, CPMMCParams


def test_table1_defaults():
    p = CPMMCParams()
    assert p.payload_mass == 3000.0
    assert p.gravity == 9.81
    assert p.boom_mass == 2000.0
    assert p.turret_inertia == 4000.0
    assert p.crane_spacing == 20.0
    assert p.boom_length == 20.0
    assert p.cylinder_foot_height == 1.5
    assert p.cylinder_foot_offset == 2.45
    assert p.boom_foot_offset == 0.25
    assert p.boom_cog_distance == 10.0
    assert p.cylinder_pivot_distance == 7.0
    assert p.luffing == "fixed"
    assert 0.0 < p.luffing_angle < math.pi / 2


@pytest.mark.parametrize("luffing, dof", [("fixed", 6), ("actuated", 9)])
def test_dof(luffing, dof):
    p = CPMMCParams(luffing=luffing)
    assert p.dof == dof
    assert CPMMCModel(p).dof == dof
    assert len(CPMMCModel(p).coordinate_names) == dof


def test_geometry_of_the_crane_triangle():
    p = CPMMCParams(crane_spacing=20.0)
    O = p.slewing_centres
    D = 20.0
    np.testing.assert_allclose(O, [[0, 0, 0], [D, 0, 0], [D / 2, D * math.sqrt(3) / 2, 0]], atol=1e-12)
    # equilateral triangle of side D
    for i, j in ((0, 1), (1, 2), (0, 2)):
        assert np.linalg.norm(O[i] - O[j]) == pytest.approx(D, rel=1e-12)
    np.testing.assert_allclose(p.centroid, [D / 2, D / (2 * math.sqrt(3)), 0.0], atol=1e-12)
    # home headings psi = 30, 150, -90 deg: from O_i towards the centroid
    np.testing.assert_allclose(p.home_headings, np.radians([30.0, 150.0, -90.0]), atol=1e-12)


def test_inertias():
    p = CPMMCParams()
    Jbar = p.boom_mass * p.boom_length**2 / 3.0
    assert p.boom_inertia_luffing == pytest.approx(Jbar, rel=1e-14)
    th = np.array([0.0, 0.5, 1.2])
    np.testing.assert_allclose(p.slewing_inertia(th), Jbar * np.cos(th) ** 2 + p.turret_inertia, rtol=1e-14)


@pytest.mark.parametrize(
    "field, value",
    [
        ("payload_mass", -1.0),
        ("payload_mass", 0.0),
        ("payload_mass", math.nan),
        ("payload_mass", math.inf),
        ("gravity", math.nan),
        ("boom_mass", -2000.0),
        ("turret_inertia", -1.0),
        ("turret_inertia", math.inf),
        ("crane_spacing", -20.0),
        ("boom_length", math.inf),
        ("boom_foot_offset", -0.25),
        ("cylinder_foot_height", math.nan),
        ("cylinder_pivot_distance", 0.0),
        ("tip_to_load_distance", -5.0),
        ("singular_tolerance", 0.0),
        ("singular_tolerance", 1.5),
        ("luffing", "x"),
        ("luffing", "FIXED"),
        ("luffing_angle", 0.0),
        ("luffing_angle", -0.1),
        ("luffing_angle", math.pi / 2),
        ("luffing_angle", 2.0),
        ("luffing_angle", math.nan),
        ("luffing_angle", math.inf),
        ("luffing_angle", 1.565),  # L cos(theta) < s: tip behind the slewing axis
        ("boom_cog_distance", 25.0),  # beyond the boom
        ("payload_mass", "heavy"),
    ],
)
def test_invalid_values_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        CPMMCParams(**{field: value})


def test_replace():
    p = CPMMCParams()
    q = p.replace(payload_mass=7000.0, luffing="actuated")
    assert q.payload_mass == 7000.0 and q.luffing == "actuated" and q.dof == 9
    assert p.payload_mass == 3000.0 and p.luffing == "fixed"  # original untouched
    assert q.boom_length == p.boom_length
    # the kernels' vector follows the change
    r = p.replace(luffing_angle=math.radians(60.0), boom_length=22.0)
    assert r.vector()[9] == pytest.approx(math.radians(60.0))
    assert r.vector()[4] == 22.0
    assert p.vector()[4] == 20.0
    # replace validates again
    with pytest.raises(ValueError, match="payload_mass"):
        p.replace(payload_mass=-1.0)
    with pytest.raises(TypeError):
        p.replace(no_such_field=1.0)
    assert p.replace() == p


def test_frozen_and_read_only_vector():
    p = CPMMCParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.payload_mass = 1.0  # type: ignore[misc]
    v = p.vector()
    with pytest.raises(ValueError):
        v[0] = 1.0
    assert np.isfinite(v).all()


def test_model_rejects_non_params():
    with pytest.raises(ValueError, match="params"):
        CPMMCModel({"payload_mass": 3000.0})  # type: ignore[arg-type]
