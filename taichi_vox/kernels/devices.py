"""Which compute devices this machine has, asked of their drivers without starting Taichi.

`--arch auto` must know whether a Vulkan device is a real GPU or a software rasteriser
(Mesa's lavapipe: correct, but slower than the CPU backend), and whether it has 64-bit floats;
Taichi only says so once initialised. The Vulkan loader answers in a few milliseconds through
ctypes (vkEnumeratePhysicalDevices, vkGetPhysicalDeviceProperties/Features).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import functools
import sys
from dataclasses import dataclass

# VkPhysicalDeviceType
_DEVICE_TYPES = {0: "other", 1: "integrated GPU", 2: "discrete GPU", 3: "virtual GPU", 4: "software"}
_SHADER_FLOAT64 = 39  # index of shaderFloat64 among VkPhysicalDeviceFeatures' 55 VkBool32s
_SHADER_INT64 = 40


@dataclass(frozen=True)
class VulkanDevice:
    name: str
    kind: str  # one of _DEVICE_TYPES' values
    float64: bool
    int64: bool

    @property
    def software(self) -> bool:
        return self.kind in ("software", "other")

    def describe(self) -> str:
        return f"{self.name} [{self.kind}, {'f64' if self.float64 else 'no f64'}]"


class _AppInfo(ctypes.Structure):
    _fields_ = [("sType", ctypes.c_int), ("pNext", ctypes.c_void_p), ("pApplicationName", ctypes.c_char_p),
                ("applicationVersion", ctypes.c_uint32), ("pEngineName", ctypes.c_char_p),
                ("engineVersion", ctypes.c_uint32), ("apiVersion", ctypes.c_uint32)]


class _InstanceInfo(ctypes.Structure):
    _fields_ = [("sType", ctypes.c_int), ("pNext", ctypes.c_void_p), ("flags", ctypes.c_uint32),
                ("pApplicationInfo", ctypes.POINTER(_AppInfo)), ("enabledLayerCount", ctypes.c_uint32),
                ("ppEnabledLayerNames", ctypes.c_void_p), ("enabledExtensionCount", ctypes.c_uint32),
                ("ppEnabledExtensionNames", ctypes.c_void_p)]


def _load_vulkan():
    for name in ("libvulkan.so.1", ctypes.util.find_library("vulkan"), "libvulkan.1.dylib", "vulkan-1.dll"):
        if not name:
            continue
        try:
            return ctypes.CDLL(name)
        except OSError:
            continue
    return None


@functools.lru_cache(maxsize=None)
def vulkan_devices() -> tuple[VulkanDevice, ...]:
    """The Vulkan physical devices the loader reports (empty without a loader or a driver)."""
    lib = _load_vulkan()
    if lib is None:
        return ()
    app = _AppInfo(0, None, b"taichi_vox", 1, b"taichi_vox", 1, (1 << 22))  # VK_STRUCTURE_TYPE_APPLICATION_INFO
    info = _InstanceInfo(1, None, 0, ctypes.pointer(app), 0, None, 0, None)  # ..._INSTANCE_CREATE_INFO
    instance = ctypes.c_void_p()
    try:
        if lib.vkCreateInstance(ctypes.byref(info), None, ctypes.byref(instance)) != 0:
            return ()
        count = ctypes.c_uint32(0)
        lib.vkEnumeratePhysicalDevices(instance, ctypes.byref(count), None)
        handles = (ctypes.c_void_p * count.value)()
        lib.vkEnumeratePhysicalDevices(instance, ctypes.byref(count), handles)
        found = []
        for handle in handles[:count.value]:
            props = (ctypes.c_uint8 * 4096)()  # VkPhysicalDeviceProperties is ~830 bytes
            lib.vkGetPhysicalDeviceProperties(ctypes.c_void_p(handle), props)
            kind = int.from_bytes(bytes(props[16:20]), sys.byteorder)
            name = bytes(props[20:276]).split(b"\0", 1)[0].decode(errors="replace")
            feats = (ctypes.c_uint32 * 64)()
            lib.vkGetPhysicalDeviceFeatures(ctypes.c_void_p(handle), feats)
            found.append(VulkanDevice(name, _DEVICE_TYPES.get(kind, "other"), bool(feats[_SHADER_FLOAT64]),
                                      bool(feats[_SHADER_INT64])))
        return tuple(found)
    except (AttributeError, OSError):  # pragma: no cover - a loader without these entry points
        return ()
    finally:
        if instance.value:
            lib.vkDestroyInstance(instance, None)


def metal_available() -> bool:
    """Taichi's Metal backend runs on macOS only."""
    return sys.platform == "darwin"


def cuda_available() -> bool:
    try:
        import torch

        return bool(torch.cuda.is_available())
    except Exception:  # pragma: no cover - torch import problems are reported elsewhere
        return False


# --arch: the Taichi backends, as every command and API names them
ARCHES = ("auto", "cpu", "cuda", "vulkan", "metal", "gpu")


class ArchUnavailable(ValueError):
    """An arch this machine lacks, or a precision its backend lacks: one line naming what is here."""


def available() -> list[str]:
    """The backends this machine can run, each described (devices and f64 where it matters)."""
    out = ["cpu"]
    if cuda_available():
        out.append("cuda")
    devices = vulkan_devices()
    if devices:
        out.append("vulkan (" + "; ".join(d.describe() for d in devices) + ")")
    if metal_available():
        out.append("metal (f32 only)")
    return out


def _vulkan_device(precision: str, allow_software: bool) -> VulkanDevice | None:
    for dev in vulkan_devices():
        if (allow_software or not dev.software) and (precision != "f64" or (dev.float64 and dev.int64)):
            return dev
    return None


def _unavailable(arch: str, why: str) -> ArchUnavailable:
    return ArchUnavailable(f"arch {arch!r} is not available here ({why}); available: {', '.join(available())}")


def resolve_arch(arch: str, precision: str = "f64") -> str:
    """The backend `arch` runs on here, for kernels of `precision`; refuses what this machine lacks.

    auto: CUDA, else a Vulkan GPU (not a software device such as lavapipe) or Metal that has the
    precision, else the CPU. gpu: Taichi's choice among GPU backends (CUDA, Vulkan, Metal),
    software Vulkan included."""
    if arch not in ARCHES:
        raise ValueError(f"unknown arch {arch!r}: expected one of {', '.join(ARCHES)}")
    if arch == "cpu":
        return "cpu"
    if arch in ("auto", "gpu"):
        if cuda_available():
            return "cuda"
        if _vulkan_device(precision, allow_software=arch == "gpu") is not None:
            return "vulkan"
        if metal_available() and precision == "f32":
            return "metal"
        if arch == "auto":
            return "cpu"
        raise _unavailable("gpu", "no GPU backend" + (" with f64" if precision == "f64" else ""))
    if arch == "cuda" and not cuda_available():
        raise _unavailable("cuda", "torch sees no CUDA device")
    if arch == "metal":
        if not metal_available():
            raise _unavailable("metal", "Metal runs on macOS only")
        if precision == "f64":
            raise ArchUnavailable("arch 'metal' has no 64-bit floats: use --precision f32")
    if arch == "vulkan":
        if not vulkan_devices():
            raise _unavailable("vulkan", "no Vulkan device; Mesa's software one: apt-get install mesa-vulkan-drivers")
        if _vulkan_device(precision, allow_software=True) is None:
            raise ArchUnavailable("arch 'vulkan': no device here has 64-bit floats (shaderFloat64): use "
                                  "--precision f32")
    return arch


def loop_capped(backend: str) -> bool:
    """Whether the kernel runs on a software Vulkan device only (Mesa's lavapipe). Mesa 22.3's
    gallivm ends every loop of a shader once its invocations have run 65,535 loop iterations
    in all (one counter per SIMD group of invocations, never reset); an env step of the bridge
    world runs more. The kernel then reports whether a launch ran whole, and the host launches
    an env step in parts that fit (`buffers.KernelBuffers._launch_step`)."""
    if backend != "vulkan":
        return False
    devices = vulkan_devices()
    return bool(devices) and all(d.software for d in devices)


def torch_device(backend: str) -> str:
    """Where torch tensors meet the kernel: CUDA shares device memory; Vulkan and Metal copy
    through host memory (Taichi stages external arrays), so their tensors stay on the CPU."""
    return "cuda" if backend == "cuda" else "cpu"
