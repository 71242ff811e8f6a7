"""--arch: an arch this machine lacks is one line at option parsing, before anything is written;
the arch is not part of a run's identity (every backend computes the same results)."""
import sys

import pytest
from click.testing import CliRunner

from taichi_vox import cli
from taichi_vox.kernels import devices

TINY = ["evolve", "--env", "walker", "--size", "3", "--controller", "fixed", "--seeds", "1", "--generations", "1",
        "--population", "2", "--steps", "10"]


@pytest.mark.skipif(devices.cuda_available(), reason="this machine has CUDA")
@pytest.mark.parametrize("command", [TINY, ["simulate", "--steps", "5"]])
def test_cuda_without_a_gpu_is_one_line_and_writes_nothing(tmp_path, command):
    out = tmp_path / "runs"
    args = [*command, "--arch", "cuda"] + (["--out", str(out)] if command is TINY else [])
    res = CliRunner().invoke(cli.main, args)
    assert res.exit_code == 2
    line = [ln for ln in res.output.splitlines() if "arch 'cuda'" in ln]
    assert len(line) == 1 and "available: cpu" in line[0] and "Traceback" not in res.output
    assert not out.exists()


@pytest.mark.skipif(sys.platform == "darwin", reason="Metal is there on macOS")
def test_metal_off_macos_names_what_is_available(tmp_path):
    res = CliRunner().invoke(cli.main, [*TINY, "--arch", "metal", "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "Metal runs on macOS only" in res.output and "available: cpu" in res.output


def test_f64_on_metal_is_refused_naming_the_backend(monkeypatch):
    monkeypatch.setattr(devices, "metal_available", lambda: True)
    with pytest.raises(devices.ArchUnavailable, match="arch 'metal' has no 64-bit floats"):
        devices.resolve_arch("metal", "f64")
    assert devices.resolve_arch("metal", "f32") == "metal"


def test_auto_skips_a_software_vulkan_device(monkeypatch):
    soft = devices.VulkanDevice("llvmpipe", "software", True, True)
    gpu = devices.VulkanDevice("Some GPU", "discrete GPU", True, True)
    monkeypatch.setattr(devices, "cuda_available", lambda: False)
    monkeypatch.setattr(devices, "metal_available", lambda: False)
    monkeypatch.setattr(devices, "vulkan_devices", lambda: (soft,))
    assert devices.resolve_arch("auto") == "cpu"
    assert devices.resolve_arch("gpu") == "vulkan"
    monkeypatch.setattr(devices, "vulkan_devices", lambda: (soft, gpu))
    assert devices.resolve_arch("auto") == "vulkan"
    no_f64 = devices.VulkanDevice("Some GPU", "discrete GPU", False, True)
    monkeypatch.setattr(devices, "vulkan_devices", lambda: (no_f64,))
    assert devices.resolve_arch("auto", "f64") == "cpu" and devices.resolve_arch("auto", "f32") == "vulkan"
    with pytest.raises(devices.ArchUnavailable, match="shaderFloat64"):
        devices.resolve_arch("vulkan", "f64")


def test_a_run_resumes_under_another_arch(tmp_path):
    out = str(tmp_path / "runs")
    first = CliRunner().invoke(cli.main, [*TINY, "--arch", "auto", "--out", out])
    assert first.exit_code == 0, first.output
    again = CliRunner().invoke(cli.main, [*TINY[:-6], "--generations", "2", *TINY[-4:], "--arch", "cpu",
                                          "--out", out])
    assert again.exit_code == 0, again.output
    assert "refusing" not in again.output
