"""Taichi physics and in-kernel controllers, one module per phase.

`layout` declares the data (slots, tables, kernel arguments); `episode` holds `advance`, the
driver of the phases `contacts`, `integrator` (springs, RK4), `projection`, `controllers`,
`deck` (the lazy movable world), `readback` and `rewards` (tasks); `cells` and `geometry`
are their shared helpers; `batch` packs topologies; `simulation` owns the buffers and calls
the kernel; `runtime` initialises Taichi.
"""
