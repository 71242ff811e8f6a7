"""The physics constants are a run-time configuration (EvoGym's values by default)."""
import dataclasses

import numpy as np
import pytest

from taichi_vox.envs.voxel_object import build_voxel_object
from taichi_vox.envs.worlds import make_world
from taichi_vox.evaluation import rollout_points, simulate
from taichi_vox.physics_config import EVOGYM_PHYSICS, PhysicsConfig

BODY = np.array([[3, 3], [1, 3]])


def airborne_drop(physics):
    w = make_world("air", [("ground", build_voxel_object(np.full((1, 30), 5), (0, 0)))], (10, 8))
    return rollout_points([BODY], w, np.full((1, 10, 3), 1.0), physics=physics).objects[0, :, 0, 1]


def test_defaults_are_evogyms_constants():
    assert EVOGYM_PHYSICS == PhysicsConfig()
    assert (EVOGYM_PHYSICS.dt, EVOGYM_PHYSICS.substeps, EVOGYM_PHYSICS.gravity) == (1e-4, 30, 110.0)
    assert (EVOGYM_PHYSICS.contact_stiffness, EVOGYM_PHYSICS.ground_stiffness) == (2.1e6, 1.4e7)


def test_gravity_and_substeps_are_taken_at_run_time():
    default = airborne_drop(EVOGYM_PHYSICS)
    weightless = airborne_drop(dataclasses.replace(EVOGYM_PHYSICS, gravity=0.0))
    doubled = airborne_drop(dataclasses.replace(EVOGYM_PHYSICS, gravity=220.0))
    assert default[-1] < default[0] - 1e-3
    np.testing.assert_allclose(weightless, weightless[0], atol=1e-12)  # no force at all in the air
    np.testing.assert_allclose(doubled - doubled[0], 2 * (default - default[0]), rtol=1e-6)
    # twice the substeps of half the length: the same simulated time per env step
    fine = airborne_drop(dataclasses.replace(EVOGYM_PHYSICS, dt=5e-5, substeps=60))
    np.testing.assert_allclose(fine, default, atol=1e-6)
    res, _ = simulate([BODY], "walker", "fixed", 5, "cpu", physics=EVOGYM_PHYSICS)
    assert res.steps[0] == 5


@pytest.mark.parametrize("field, value", [("dt", 0.0), ("substeps", 0), ("substeps", 2.5), ("band", 1.5),
                                          ("gravity", float("nan")), ("friction", "high")])
def test_bad_constants_are_refused(field, value):
    with pytest.raises((ValueError, TypeError), match=field):
        PhysicsConfig(**{field: value})
