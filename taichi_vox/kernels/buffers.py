"""The buffers of one episode-kernel call, allocated by name, and the call itself.

`KernelBuffers` (a part of `simulation.BatchSimulation`) allocates every buffer the kernel
declares (`layout.KERNEL_ARGUMENTS`) for a run or for stepping, with the int params of the
call, and calls the kernel (`_call`, or a `PreparedLaunch` for the stepping API).
"""
from __future__ import annotations

import numpy as np
import taichi as ti
import torch

from ..envs.constants import ROBOT_NAME
from ..envs.tasks.manipulation import BIWALK_MAX_GOALS
from .controller_plan import ControllerPlan
from .controllers import scratch_width as controller_scratch_width
from .devices import loop_capped, torch_device
from .episode import episode_kernels
from .launch import PreparedLaunch
from .layout import (BOX, CANDIDATES, CONTROLLER, DECISION_PERIOD, DECK, EDGE, INSTANCE, INT_INDEX, KERNEL_ARGUMENTS,
                     OBS, OBS_PART, POINT, READBACK, READBACK_TIME, REWARD, ROBOT_COUNT, STEP_OUT, WORLD_COUNT,
                     int_params, real_params)
from .rewards import TaskRules
from .runtime import vector_ndarray

KERNEL_ARGUMENT_NAMES = tuple(name for name, _ in KERNEL_ARGUMENTS)


class KernelBuffers:
    """The kernel call's buffers and params (a part of `BatchSimulation`; it reads the batch's
    packed topology: `batch`, `terrain`, the pooled tables and their offsets)."""

    def _f(self, a):
        return np.ascontiguousarray(a, dtype=self.real_np)

    # --- the kernel call -------------------------------------------------------------------
    def _allocate(self, steps: int, plan: ControllerPlan, deck_mode: int, trace, goal_x, readback: bool,
                  task: TaskRules | None = None, observe: bool = False, out_torch: bool = False):
        """Every buffer of `layout.KERNEL_ARGUMENTS`, by name, and the call's int params."""
        b, t = self.batch, self.terrain
        N = b.size
        self.deck_mode = deck_mode
        self._loop_capped = loop_capped(self.arch)
        real = ti.f64 if self.precision == "f64" else ti.f32
        CR, PR, ER = b.cell.shape[1], b.pos0.shape[1], b.edge.shape[1]
        A = b.ctrl.shape[1] - b.max_shape[0] * b.max_shape[1]
        n_points = PR + len(t.pos0)
        n_edges = ER + len(t.edge)
        n_box_rows = CR + len(t.cell) + t.n_groups
        cand_width = max(CR, len(t.cell))
        act_width = max(1, int(t.count[WORLD_COUNT.dynamic_points] + t.count[WORLD_COUNT.dynamic_edges]))
        scratch_width = controller_scratch_width(CR, A, plan.n_inputs)
        n_objects = len(self.world.objects)
        # state, flattened (see kernels.layout); numpy arrays are written through by the kernel
        self.pstate_shape = (N, POINT.count, n_points)
        self.pstate = vector_ndarray(real, (int(np.prod(self.pstate_shape)),))
        self.obj_state = ti.ndarray(dtype=real, shape=(
            N * READBACK_TIME.count * (n_objects + 1) * READBACK.count if readback else 1,))
        self.istate = np.zeros((N, INSTANCE.count), dtype=np.int32)
        self.istate[:, INSTANCE.placement] = self.world.default_placement
        self.episode_return = np.zeros(N, dtype=self.real_np)
        self.com_trace = np.full((N, steps + 1, 2), np.nan, dtype=self.real_np)
        buffers = {
            "point_state": self.pstate,
            "edge_state": ti.ndarray(dtype=real, shape=(N * EDGE.count * n_edges,)),
            "boxes": ti.ndarray(dtype=real, shape=(N * n_box_rows * BOX.count,)),
            "scratch": ti.ndarray(dtype=real, shape=(N * scratch_width,)),
            "readback": self.obj_state,
            "com_trace": self.com_trace,
            "episode_return": self.episode_return,
            "instance_state": self.istate.reshape(-1),
            "candidates": ti.ndarray(dtype=ti.i32, shape=(N * CANDIDATES.count * cand_width,)),
            "world_lists": ti.ndarray(dtype=ti.i32, shape=(N * act_width,)),
            "robot_ints": self.robot_ints, "robot_reals": self.robot_reals,
            "world_ints": self.world_ints, "world_reals": self.world_reals,
        }
        if deck_mode == DECK.lazy:
            trace_state, trace_box = self.deck.state, self.deck.boxes  # recorded in this precision
        elif deck_mode == DECK.record:
            trace_state, trace_box = trace
        else:
            trace_state = np.zeros((1, 3, 1, 2), dtype=self.real_np)
            trace_box = np.zeros((1, 1, 8), dtype=self.real_np)
        buffers["trace_state"], buffers["trace_box"] = trace_state, trace_box.reshape(-1)
        D = -(-steps // DECISION_PERIOD)
        if plan.record:
            rows = A if plan.kind == CONTROLLER.modular else 1
            self.rec_obs = np.full((N, D, rows, max(1, plan.n_inputs)), np.nan, dtype=self.real_np)
            self.rec_act = np.full((N, D, A), np.nan, dtype=self.real_np)
        else:
            self.rec_obs = np.zeros((1, 1, 1, 1), dtype=self.real_np)
            self.rec_act = np.zeros((1, 1, 1), dtype=self.real_np)
        self.record = plan.record
        buffers["rec_obs"], buffers["rec_act"] = self.rec_obs, self.rec_act
        weights = plan.weights
        if isinstance(weights, torch.Tensor):
            device = torch_device(self.arch)
            weights = weights.to(device=device, dtype=self.real_torch).contiguous()
        else:
            weights = self._f(weights)
        weights_width = weights.shape[1]
        buffers["weights"] = weights.reshape(-1)
        actions = plan.actions
        if not (isinstance(actions, np.ndarray) and actions.dtype == self.real_np and actions.flags.c_contiguous):
            actions = self._f(actions)
        buffers["actions"] = actions  # (the stepping API writes its actions through this array)
        self._shape = dict(
            n_instances=N, points=n_points, edges=n_edges, box_rows=n_box_rows, robot_cells=CR,
            robot_points=PR, robot_edges=ER, candidate_width=cand_width, world_list_width=act_width,
            robot_list_width=b.lists.shape[2], scratch_width=scratch_width, weights_width=weights_width,
            control_width=b.ctrl.shape[1], trace_groups=trace_box.shape[1], episode_steps=steps,
            robot_int_stride=self.robot_int_stride, robot_real_stride=self.robot_real_stride,
            **self.table_offsets, controller=plan.kind, n_inputs=plan.n_inputs, global_height=plan.grid[0],
            global_width=plan.grid[1], max_height=b.max_shape[0], max_width=b.max_shape[1],
            record=int(plan.record), deck_mode=deck_mode, readback=int(readback), substeps=self.physics.substeps,
            action_rows=actions.shape[1], task=REWARD.paper, task_object=0, zero=0,
            placed_lo=self.world.placed_points[0], placed_hi=self.world.placed_points[1])
        self._task_tables(task if observe else None, out_torch, buffers)
        goal = self.world.goal_x if goal_x is None else goal_x
        task_values = None
        if task is not None:
            names = [o.name for o in self.world.objects]
            if task.task_object is not None and task.task_object not in names:
                raise ValueError(f"{task.task_id}'s reward reads the object {task.task_object!r}, which world "
                                 f"{self.world.name!r} does not have")
            self._shape.update(task=task.kind,
                               task_object=0 if task.task_object is None else 1 + names.index(task.task_object))
            goal, task_values = np.inf, task.values  # the task's own termination rules end episodes
        self.task = task
        # two variants: the read-back and task rewards cost ~0.5 s of every kernel load, which
        # the paper's runs (fitness from the COM trace) need not pay
        self.advance_kernel = episode_kernels(self.precision, self.arch, with_readback=bool(readback) or task is not None,
                                              reward_terms=() if task is None else task.terms)
        buffers["reals"] = np.asarray(real_params(self.physics, goal, t.static_width, task_values,
                                                  self._static_shift()), dtype=self.real_np)
        self._buffers = buffers

    def _task_tables(self, task: TaskRules | None, out_torch: bool, buffers: dict):
        """The task table (observation parts, BidirectionalWalker-v0's goals) and the stepping
        API's output rows, with their int params (`layout`)."""
        N = self.batch.size
        names = [o.name for o in self.world.objects]
        records, D, goal_width = [], 0, 2
        if task is not None:
            if len(names) > 31:
                raise ValueError(f"world {self.world.name!r} has {len(names)} objects: a sensor sees at most 31")
            n_points = self.batch.count[:, ROBOT_COUNT.points]
            D = int(max(sum(p.size(n) for p in task.observation) for n in n_points))
            for p in task.observation:
                for name in (p.object, *p.terrain):
                    if name != ROBOT_NAME and name not in names:
                        raise ValueError(f"{task.task_id}'s observation reads the object {name!r}, which world "
                                         f"{self.world.name!r} does not have")
                obj = 0 if p.object == ROBOT_NAME else 1 + names.index(p.object)
                mask = sum(1 << names.index(n) for n in p.terrain)
                records += [getattr(OBS, p.kind), obj, p.sight_dist, mask]
            if task.kind == REWARD.biwalk:
                goal_width = 1 + BIWALK_MAX_GOALS
        parts = np.array([len(records) // OBS_PART.count, *records], dtype=np.int32)
        self._goal_table = np.zeros((N, goal_width), dtype=np.int32)
        self.task_ints = np.concatenate([parts, self._goal_table.reshape(-1)])
        self._goal_table = self.task_ints[len(parts):].reshape(N, goal_width)  # a view: written through
        self.obs_width = D
        width = D + STEP_OUT.count
        if out_torch and self.arch == "cuda":
            self.step_out = torch.zeros((N, width), dtype=self.real_torch, device="cuda")
        else:
            self.step_out = np.zeros((N, width), dtype=self.real_np)
            if out_torch:
                self.step_out = torch.from_numpy(self.step_out)  # shares the array's memory
        buffers["task_ints"] = self.task_ints
        buffers["step_out"] = self.step_out.reshape(-1) if task is not None else np.zeros(1, dtype=self.real_np)
        self._shape.update(observe=int(task is not None), obs_width=D, step_out_width=width, obs_parts=0,
                           task_goals=len(parts), goal_width=goal_width)

    def _static_shift(self) -> float:
        """How far a placement moves a point from the world's default placement (x), bounding how
        far a static cell's box is from its search key."""
        w = self.world
        if w.placements is None:
            return 0.0
        lo, hi = w.placed_points
        return float(np.abs(w.placements[:, :, 0] - w.terrain.positions[lo:hi, 0][None]).max())

    def _ints(self, reset: bool, n_steps: int) -> np.ndarray:
        return np.asarray(int_params(**self._shape, reset=int(reset), n_steps=n_steps, substep_first=0,
                                     substep_count=self._shape["substeps"]), dtype=np.int32)

    # what a launch reads but never writes: a part of an env step is retried from the others
    _READ_ONLY = frozenset({"ints", "reals", "robot_ints", "robot_reals", "world_ints", "world_reals", "actions",
                            "weights"})

    def _launch_step(self, ints: np.ndarray, launch) -> None:
        """`launch()` the kernel with `ints` (written in place). On a loop-capped device
        (`devices.loop_capped`: Mesa's lavapipe cuts every loop short once a launch has run
        65,535 loop iterations, and an env step of the bridge world runs more) an env step
        is launched in parts of `substeps_per_launch` substeps, each going on where the last
        stopped (`INSTANCE.substep_next`). The kernel reports whether a part ran whole
        (`INSTANCE.launch_whole`); one that did not is undone from a copy of the state and
        the step goes on in parts of half as many substeps, so the results are the whole
        step's, bit for bit (tests/kernels/test_gpu_backends.py)."""
        if not self._loop_capped or ints[INT_INDEX["n_steps"]] == 0:
            launch()
            return
        if ints[INT_INDEX["n_steps"]] != 1:
            raise ValueError("a loop-capped device runs one env step a launch")
        reset, substeps = int(ints[INT_INDEX["reset"]]), self._shape["substeps"]
        first = 0
        try:
            while first < substeps:
                count = min(self.substeps_per_launch, substeps - first)
                ints[INT_INDEX["substep_first"]], ints[INT_INDEX["substep_count"]] = first, count
                ints[INT_INDEX["reset"]] = reset if first == 0 else 0
                saved = self._copy_state()
                self.istate[:, INSTANCE.launch_whole] = 0
                launch()
                if self.istate[:, INSTANCE.launch_whole].all():
                    first += count
                    continue
                if count == 1:
                    raise RuntimeError(f"one substep of world {self.world.name!r} runs more loop iterations than "
                                       f"this Vulkan device allows a launch (Mesa's lavapipe: 65,535): use --arch cpu")
                self._restore_state(saved)
                self.substeps_per_launch = max(1, count // 2)
        finally:
            ints[INT_INDEX["substep_first"]], ints[INT_INDEX["substep_count"]] = 0, substeps
            ints[INT_INDEX["reset"]] = reset

    def _copy_state(self) -> dict:
        """A copy of every buffer the kernel writes (into twins kept for the next copy)."""
        twins = self._state_twins
        for name, buf in self._buffers.items():
            if name in self._READ_ONLY:
                continue
            twin = twins.get(name)
            if twin is None or twin[0] is not buf:
                copy = (buf.clone() if isinstance(buf, torch.Tensor) else np.array(buf) if isinstance(buf, np.ndarray)
                        else vector_ndarray(buf.dtype, buf.shape) if isinstance(buf, ti.lang.matrix.VectorNdarray)
                        else ti.ndarray(dtype=buf.dtype, shape=buf.shape))
                twins[name] = twin = (buf, copy)
            if isinstance(buf, torch.Tensor):
                twin[1].copy_(buf)
            elif isinstance(buf, np.ndarray):
                np.copyto(twin[1], buf)
            else:
                twin[1].copy_from(buf)
        return twins

    @staticmethod
    def _restore_state(twins: dict) -> None:
        for buf, copy in twins.values():
            if isinstance(buf, torch.Tensor):
                buf.copy_(copy)
            elif isinstance(buf, np.ndarray):
                np.copyto(buf, copy)
            else:
                buf.copy_from(copy)

    def _arguments(self, ints: np.ndarray) -> tuple:
        return tuple(ints if name == "ints" else self._buffers[name] for name in KERNEL_ARGUMENT_NAMES)

    def _prepare_launch(self, ints: np.ndarray) -> PreparedLaunch:
        return PreparedLaunch(self.advance_kernel, self._arguments(ints))

    def _call(self, reset: bool, n_steps: int):
        ints = self._ints(reset, n_steps)
        self._launch_step(ints, lambda: self.advance_kernel(*self._arguments(ints)))


__all__ = ["KernelBuffers", "KERNEL_ARGUMENT_NAMES"]
