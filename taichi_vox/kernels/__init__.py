"""Taichi physics and in-kernel controllers, one module per phase.

`layout` declares the data (slots, tables, kernel arguments); `episode` holds `advance`, the
driver of the phases `contacts`, `integrator` (springs, RK4), `projection`, `controllers`,
`deck` (the lazy movable world), `readback` and `rewards` (tasks); `cells` and `geometry`
are their shared helpers; `batch` packs topologies; `simulation.BatchSimulation` owns the
buffers and calls the kernel, made of `device_batch`, `buffers`, `stepping`, `deck_recording`
and `controller_plan`; `runtime` initialises Taichi.

Taichi's import banner is off unless ``TVOX_TAICHI_BANNER=1`` (set here, before any module of
the package imports taichi; see `runtime`).
"""
import os as _os

if _os.environ.get("TVOX_TAICHI_BANNER", "").lower() not in ("1", "true", "yes", "on"):
    _os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")
