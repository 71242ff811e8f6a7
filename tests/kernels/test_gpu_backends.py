"""The GPU code path against the CPU on the same work: Taichi's Vulkan backend, on Mesa's
lavapipe in CI (a software Vulkan device with f64; `.ci/run` installs mesa-vulkan-drivers).

f64: fitness equal to 1e-9 and episode lengths equal (evaluate on the walker and the bridge, the
biped and 8 sampled bodies, fixed and modular controllers, 100 steps); make_vec observations,
rewards and flags equal to 1e-9 over 40 steps (one task of each family). f32: fitness within
1e-3 relative. The fixed controller and make_vec agree bit for bit; the modular controller to
~1e-11 (SPIR-V lets the driver fuse a multiply and an add). On lavapipe an env step of the
bridge world runs past the 65,535 loop iterations it allows a launch, so the host launches it
in parts that fit (`kernels.buffers.KernelBuffers._launch_step`; docs/concepts/determinism.md)."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_vox.kernels.devices import vulkan_devices

import gpu_backend_probe as probe  # tests/kernels is on sys.path (rootdir-relative imports)

HERE = Path(__file__).resolve().parent
HAS_VULKAN_F64 = any(d.float64 and d.int64 for d in vulkan_devices())
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not HAS_VULKAN_F64, reason="no Vulkan device with f64 (apt-get install "
                                                            "mesa-vulkan-drivers)")]
EVALUATED = ["walker-fixed-f64", "walker-modular-f64", "bridge-fixed-f64", "bridge-modular-f64"]
AGREEING = [*EVALUATED, "walker-fixed-f32", *probe.GYM_TASKS]


def _run(arch: str, cases: list[str], out: Path) -> dict:
    res = subprocess.run([sys.executable, str(HERE / "gpu_backend_probe.py"), arch, str(out), ",".join(cases)],
                         capture_output=True, text=True, timeout=1500, cwd=HERE.parent.parent)
    assert res.returncode == 0, res.stderr[-3000:]
    with np.load(out) as z:
        return dict(z)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gpu")
    cases = AGREEING
    return _run("cpu", cases, tmp / "cpu.npz"), _run("vulkan", cases, tmp / "vulkan.npz")


@pytest.mark.parametrize("case", EVALUATED)
def test_evaluate_f64_equal(results, case):
    cpu, gpu = results
    np.testing.assert_array_equal(cpu[case + ":steps"], gpu[case + ":steps"])
    np.testing.assert_allclose(gpu[case + ":fitness"], cpu[case + ":fitness"], rtol=0, atol=1e-9)


def test_evaluate_f32_close(results):
    cpu, gpu = results
    case = "walker-fixed-f32"
    np.testing.assert_array_equal(cpu[case + ":steps"], gpu[case + ":steps"])
    np.testing.assert_allclose(gpu[case + ":fitness"], cpu[case + ":fitness"], rtol=1e-3)


@pytest.mark.parametrize("task", probe.GYM_TASKS)
def test_vector_env_f64_equal(results, task):
    cpu, gpu = results
    assert cpu[task].shape == (probe.GYM_STEPS, 3, cpu[task].shape[2])
    np.testing.assert_allclose(gpu[task], cpu[task], rtol=0, atol=1e-9)


@pytest.mark.parametrize("command", [
    ["evolve", "--env", "walker", "--size", "3", "--controller", "modular", "--seeds", "1", "--generations", "1",
     "--population", "2", "--steps", "10"],
    ["ppo", "--env", "Walker-v0", "--timesteps", "64", "--envs-per-body", "2"],
])
def test_commands_run_on_vulkan(tmp_path, results, command):
    """evolve (then retrain its champion) and ppo on the Vulkan backend, one generation or update."""
    out = tmp_path / "out"
    if command[0] == "ppo":
        body = tmp_path / "body.json"
        body.write_text("[[3, 3, 3], [3, 0, 3]]")
        command = [*command, "--body", str(body)]
    runs = [[*command, "--arch", "vulkan", "--out", str(out)]]
    if command[0] == "evolve":
        runs.append(["retrain", "--from-champions", str(out / "walker3-modular"), "--generations", "1",
                     "--population", "2", "--steps", "10", "--arch", "vulkan", "--out", str(tmp_path / "re")])
    for args in runs:
        res = subprocess.run([sys.executable, "-c", "from taichi_vox.cli import main; main()", *args],
                             capture_output=True, text=True,
                             timeout=900, cwd=tmp_path)
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]


def test_lavapipes_loop_cap_is_what_the_docs_say(tmp_path):
    """The cap the bridge world runs into is lavapipe's, not the kernel's: a Vulkan kernel that
    counts to 70,000 stops at 65,535 (Mesa 22.3); a newer Mesa without the cap passes as well."""
    script = tmp_path / "count.py"
    script.write_text(
        "import numpy as np, taichi as ti\n"
        "ti.init(arch=ti.vulkan, offline_cache=False, log_level=ti.ERROR)\n"
        "@ti.kernel\n"
        "def count(n: ti.i32, out: ti.types.ndarray(dtype=ti.i32)):\n"
        "    for k in range(1):\n"
        "        total = 0\n"
        "        for i in range(n):\n"
        "            total += 1\n"
        "        out[0] = total\n"
        "o = np.zeros(1, np.int32); count(70000, o); print('COUNT', int(o[0]))\n")
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    counted = int(res.stdout.split("COUNT")[1])
    assert counted in (65535, 70000), counted


def test_an_arch_this_machine_lacks_is_one_line():
    from taichi_vox.kernels.devices import ArchUnavailable, resolve_arch

    with pytest.raises(ArchUnavailable) as err:
        resolve_arch("metal", "f32") if sys.platform != "darwin" else resolve_arch("cuda")
    assert "\n" not in str(err.value) and "available: cpu" in str(err.value)
