"""An EvoGym user's first hour through gymnasium, friction by friction: EvoGym's README example
runs with its imports changed, bare ids, episode ends are never a silent reset (and TimeLimit
truncates the next episode at 500, not 466), render_mode="human" and wrong-shape actions are
refused in one line naming what is offered, and the single env's info carries no masks."""
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec, registry

import taichi_vox
from taichi_vox.gym import register_envs
from taichi_vox.gym.env import VoxelEnv

# EvoGym 2.0.0's README example (examples/gym_test.py), as published
EVOGYM_README_EXAMPLE = textwrap.dedent("""\
    import gymnasium as gym
    import evogym.envs
    from evogym import sample_robot


    if __name__ == '__main__':

        body, connections = sample_robot((5,5))
        env = gym.make('Walker-v0', body=body, render_mode='human')
        env.reset()

        while True:
            action = env.action_space.sample()
            ob, reward, terminated, truncated, info = env.step(action)

            if terminated or truncated:
                env.reset()

        env.close()
    """)
# the port: imports and id; 'human' has no headless equivalent here, so frames instead of a
# window; and a budget instead of `while True` so that the test ends
PORT = {
    "import evogym.envs\n": "import taichi_vox\n",
    "from evogym import sample_robot": "from taichi_vox import sample_robot",
    "gym.make('Walker-v0', body=body, render_mode='human')":
        "gym.make('taichi_vox/Walker-v0', body=body, render_mode='rgb_array')",
    "while True:": "for _ in range(600):",
}
PROBE = np.array([[2, 4]] * 7)  # goes unstable on Walker-v0 at env step 34 under the square wave
BIPED = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])


def square_wave(n_actuators: int, t: int) -> np.ndarray:
    return np.full(n_actuators, 0.6 if (t // 5) % 2 == 0 else 1.6)


def test_evogyms_readme_example_runs_with_its_imports_and_id_changed(tmp_path):
    script = EVOGYM_README_EXAMPLE
    for before, after in PORT.items():
        assert script.count(before) == 1
        script = script.replace(before, after)
    changed = [(a, b) for a, b in zip(EVOGYM_README_EXAMPLE.splitlines(), script.splitlines()) if a != b]
    assert len(changed) == 4  # the two imports, the make line, the loop's budget
    path = tmp_path / "first_script.py"
    path.write_text(script + "    print('ran', env.unwrapped.max_episode_steps)\n")
    out = subprocess.run([sys.executable, str(path)], capture_output=True, text=True, timeout=300,
                         )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "ran 500"
    assert "[Taichi]" not in out.stdout + out.stderr  # no banner in a user's output


def test_bare_ids_make_taichi_vox_envs():
    env = gym.make("Walker-v0", body=BIPED, arch="cpu")
    assert isinstance(env.unwrapped, VoxelEnv) and env.spec.max_episode_steps == 500
    assert set(taichi_vox.BASELINE_ENV_NAMES) <= set(registry)


def test_bare_ids_never_clobber_a_registration_made_before():
    saved = registry.pop("Walker-v0")
    try:
        evogyms = EnvSpec("Walker-v0", entry_point="evogym.envs.walk:WalkingFlat", max_episode_steps=500)
        registry["Walker-v0"] = evogyms  # what `import evogym.envs` leaves in the registry
        register_envs()
        assert registry["Walker-v0"] is evogyms
        assert registry["taichi_vox/Walker-v0"].entry_point == "taichi_vox.gym.env:make_env"
    finally:
        registry["Walker-v0"] = saved


@pytest.fixture(scope="module")
def probe_env():
    return gym.make("taichi_vox/Walker-v0", body=PROBE, arch="cpu")


def test_a_step_after_termination_is_refused_and_the_next_episode_lasts_500(probe_env):
    env = probe_env
    env.reset(seed=0)
    A = env.action_space.shape[0]
    for t in range(500):
        obs, reward, terminated, truncated, info = env.step(square_wave(A, t))
        if terminated or truncated:
            break
    assert (t + 1, terminated, truncated) == (34, True, False)  # unstable at step 34
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)") as err:
        env.step(square_wave(A, 34))  # this used to reset silently
    assert "\n" not in str(err.value)
    env.reset(seed=0)
    for t in range(500):  # a gentle, stable gait: the episode runs to the time limit
        obs, reward, terminated, truncated, info = env.step(np.full(A, 1.0))
        if terminated or truncated:
            break
    assert (t + 1, terminated, truncated) == (500, False, True)  # 500, not 466
    with pytest.raises(RuntimeError, match=r"reset\(\)"):
        env.step(np.full(A, 1.0))


def test_human_rendering_is_refused_naming_the_offered_modes():
    for make in (lambda: gym.make("taichi_vox/Walker-v0", body=BIPED, render_mode="human"),
                 lambda: gym.make("Walker-v0", body=BIPED, render_mode="human"),
                 lambda: gym.make_vec("taichi_vox/Walker-v0", num_envs=2, vectorization_mode="vector_entry_point",
                                      body=BIPED, render_mode="human")):
        with pytest.raises(ValueError, match="'human' is not offered") as err:
            make()
        message = str(err.value)
        assert "'rgb_array'" in message and "'img'" in message and "pygame" not in message
        assert "\n" not in message


def test_a_wrong_shape_action_names_the_envs_own_shape():
    body = np.array([[3, 3, 3], [3, 0, 3], [3, 0, 3]])
    env = gym.make("taichi_vox/Walker-v0", body=body, arch="cpu")
    env.reset(seed=0)
    assert env.action_space.shape == (7,)
    with pytest.raises(ValueError, match=r"must have shape \(7,\).*got \(12,\)") as err:
        env.step(np.ones(12))
    assert "(1, " not in str(err.value)


def test_the_single_envs_info_has_no_masks():
    env = gym.make("taichi_vox/Carrier-v0", body=BIPED, arch="cpu")
    obs, info = env.reset(seed=0)
    assert info == {}
    assert env.step(env.action_space.sample())[4] == {}
    # where bodies differ (make_vec with bodies=[...]) the masks say which entries are real
    vec = gym.make_vec("taichi_vox/Carrier-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       bodies=[BIPED, np.array([[3, 3, 3], [3, 0, 3]])], arch="cpu")
    _, info = vec.reset(seed=0)
    assert info["action_mask"].sum(axis=1).tolist() == [22, 5]


def test_the_readmes_side_by_side_is_evogyms_example_and_this_port():
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme[readme.index("## Coming from EvoGym"):]
    evogym, ours = re.findall(r"<td>\s*```python\n(.*?)```", section, flags=re.S)[:2]
    assert evogym == EVOGYM_README_EXAMPLE
    port = evogym
    for before, after in PORT.items():
        if before != "while True:":  # the README keeps EvoGym's endless loop
            port = port.replace(before, after)
    assert ours == port
