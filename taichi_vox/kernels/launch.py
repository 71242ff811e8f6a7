"""A kernel call prepared once and launched many times: the stepping API's one call per step.

Taichi's Python launch path checks and sets every argument anew on each call, ~35 Python calls
per argument: ~830 calls for the episode kernel's 24 arguments, which at 64 environments cost
more than the physics of a step. Between two gymnasium steps no argument changes its object --
the same device arrays, the same host arrays written in place (actions, instance state, output
rows) -- so what Taichi's ``Kernel.launch_kernel`` works out for each argument (Taichi
ndarrays, C-contiguous numpy arrays, contiguous torch tensors) is worked out once, and each
launch only hands the same arguments to the launch context again (one call per argument: the
launcher rewrites an ndarray's slot with its device address, so a context cannot be launched
twice as it is). Every argument must stay alive and keep its memory while the launch is used
(`BatchSimulation` holds them). A scalar argument (an int for a signed integer parameter, or a
real) is bound by value.
"""
from __future__ import annotations

import numpy as np
from taichi.lang import impl
from taichi.lang._ndarray import Ndarray
from taichi.types import primitive_types

SIGNED_INT_IDS = {id(t) for t in (primitive_types.i8, primitive_types.i16, primitive_types.i32, primitive_types.i64)}


class PreparedLaunch:
    """`kernel` (a ``ti.kernel``) with `args` bound; ``launch()`` runs it."""

    def __init__(self, kernel, args: tuple):
        kernel = getattr(kernel, "_primal", kernel)  # ti.kernel wraps the Kernel in a function
        key = kernel.ensure_compiled(*args)
        t_kernel = kernel.compiled_kernels[key]
        ctx = t_kernel.make_launch_context()
        setters = []
        for i, (arg, v) in enumerate(zip(kernel.arguments, args)):
            needed = arg.annotation
            if isinstance(v, Ndarray):
                setters.append((ctx.set_arg_ndarray, ((i,), v.arr)))
                continue
            if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
                if id(needed) in SIGNED_INT_IDS and isinstance(v, (int, np.integer)):
                    setters.append((ctx.set_arg_int, ((i,), int(v))))
                elif id(needed) in primitive_types.real_type_ids:
                    setters.append((ctx.set_arg_float, ((i,), float(v))))
                else:
                    raise TypeError(f"argument {arg.name}: a scalar is bound only to a signed integer parameter "
                                    f"(an int) or a real one, got {type(v).__name__} for {needed}")
                continue
            shape = tuple(v.shape)
            if needed.dtype is not None and id(needed.dtype) not in primitive_types.type_ids:
                shape = shape[:len(shape) - needed.dtype.ndim]  # element dims are compiled in
            if isinstance(v, np.ndarray):
                if not v.flags.c_contiguous:
                    raise ValueError(f"argument {arg.name} must be C-contiguous for a prepared launch")
                setters.append((ctx.set_arg_external_array_with_shape, ((i,), int(v.ctypes.data), v.nbytes, shape, 0)))
            else:  # a torch tensor on the kernel's device
                if not v.is_contiguous():
                    raise ValueError(f"argument {arg.name} must be contiguous for a prepared launch")
                setters.append((ctx.set_arg_external_array_with_shape,
                                ((i,), int(v.data_ptr()), v.element_size() * v.nelement(), shape, 0)))
        prog = impl.get_runtime().prog
        self._compiled = prog.compile_kernel(prog.config(), prog.get_device_caps(), t_kernel)
        self._prog, self._ctx, self._setters = prog, ctx, tuple(setters)
        self._args = args  # kept alive: the context holds their addresses

    def launch(self) -> None:
        for setter, values in self._setters:
            setter(*values)
        self._prog.launch_kernel(self._compiled, self._ctx)
