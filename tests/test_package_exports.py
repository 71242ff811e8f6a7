"""EvoGym's top-level utility names from `import taichi_vox`, loaded on first use: importing the
package stays light (no Taichi, no torch), and each name is the body_utils function itself."""
import subprocess
import sys

import numpy as np

import taichi_vox
from taichi_vox.envs import body_utils

# what `from evogym import *` gives (evogym/__init__.py re-exports evogym.utils) that taichi_vox has
EVOGYM_TOP_LEVEL = ("VOXEL_TYPES", "BASELINE_ENV_NAMES", "get_uniform", "draw", "sample_robot",
                    "is_connected", "has_actuator", "get_full_connectivity")


def test_evogyms_names_come_from_the_top_level_package():
    for name in EVOGYM_TOP_LEVEL + ("load_robot",):
        assert getattr(taichi_vox, name) is getattr(body_utils, name)
        assert name in taichi_vox.__all__ and name in dir(taichi_vox)
    from taichi_vox import sample_robot  # the import that used to fail

    body, connections = sample_robot((5, 5))
    assert body.shape == (5, 5) and connections.shape[0] == 2
    assert taichi_vox.BASELINE_ENV_NAMES[:3] == ["Walker-v0", "BridgeWalker-v0", "BidirectionalWalker-v0"]
    assert len(taichi_vox.BASELINE_ENV_NAMES) == 32
    np.testing.assert_array_equal(taichi_vox.get_uniform(4), np.full(4, 0.25))


def test_importing_the_package_and_its_utilities_loads_neither_taichi_nor_torch():
    code = ("import sys, taichi_vox; from taichi_vox import sample_robot, get_full_connectivity; "
            "sample_robot((4, 4)); print('taichi' in sys.modules, 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["False", "False"], out.stdout + out.stderr
