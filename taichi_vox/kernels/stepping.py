"""The stepping API (the gymnasium environments'): one env step of a batch per kernel call.

`SteppingAPI` (a part of `simulation.BatchSimulation`) allocates for stepping (`start`), steps
with per-call actions (`step`), resets chosen instances, and replays, with every movable group
simulated, an instance the lazy deck's kernel flagged (`_replay_flagged`).
"""
from __future__ import annotations

import numpy as np
import torch

from ..envs.worlds import EPISODE_STEPS
from .controller_plan import ControllerPlan
from .deck_recording import shared_deck
from .episode import snapshot_kernel
from .launch import PreparedLaunch
from .layout import CONTROLLER, DECK, INSTANCE, POINT, STEP_OUT
from .rewards import TaskRules
from .runtime import host_view


class SteppingAPI:
    """One env step per call (a part of `BatchSimulation`)."""

    def start(self, episode_steps: int, readback: bool = False, task: TaskRules | None = None,
              out_torch: bool = False, placements: np.ndarray | None = None):
        """Allocate for stepping with per-step actions (`step`) and reset every instance.

        Episodes end in the kernel at `episode_steps` (no goal line), and with `task` also by
        its termination rules. With read-back (or `task`) and `lazy_deck`, a movable world's
        groups no robot is near follow the shared deck; an instance whose robot reaches one
        faster than foreseen is replayed from its reset with every group simulated
        (`_replay_flagged`), so every call's results are an eager run's. Actions are given per call:
        (N, actuators) multipliers. With `task`, every call writes each stepped or reset
        instance's observation, reward and flags (`outputs`; on CUDA with `out_torch` a torch
        tensor on the device). `placements`: each instance's start (`World.placements`), by
        default the world's default one.
        """
        A = max(1, int(self.batch.n_actuators.max()))
        self._actions = np.ones((self.batch.size, 1, A), dtype=self.real_np)
        plan = ControllerPlan(CONTROLLER.open_loop, self._actions, np.zeros((1, 1)))
        deck_mode, self._history = DECK.eager, None
        if self.lazy_deck and self.world.soft_terrain and (readback or task is not None):
            self.deck = shared_deck(self.world, self.precision, self.arch, max(episode_steps, EPISODE_STEPS),
                                    self.physics)
            if self.deck is not None:
                deck_mode = DECK.lazy
                self.use_coupled_groups(self.deck.coupled)
                # each instance's actions since its reset, for a replay (`_replay_flagged`)
                self._history = np.ones((self.batch.size, episode_steps, A), dtype=self.real_np)
        self._start_args = (episode_steps, readback, task, out_torch)
        self._allocate(episode_steps, plan, deck_mode, None, np.inf, readback or task is not None, task,
                       observe=task is not None, out_torch=out_torch)
        self.istate[:, INSTANCE.placement] = self.world.default_placement if placements is None else placements
        self._call(reset=True, n_steps=0)
        # the stepping calls, prepared once: their arguments never change object (kernels.launch)
        self._step_ints = self._ints(reset=False, n_steps=1)  # bound by address: parts rewrite it in place
        self._step_launch = self._prepare_launch(self._step_ints)
        self._reset_launch = self._prepare_launch(self._ints(reset=False, n_steps=0))

    def step(self, actions: np.ndarray, reset: np.ndarray | None = None):
        """One env step of every running instance with `actions` (N, actuators) (clipped to
        the action limits in the kernel); instances with `reset` set are reset instead of
        stepped (gymnasium's next-step autoreset). One kernel call."""
        self._actions[:, 0, :actions.shape[1]] = actions
        if reset is not None:
            self.istate[:, INSTANCE.reset_request] = reset
        if self._history is not None:
            t = np.minimum(self.istate[:, INSTANCE.t], self._history.shape[1] - 1)
            self._history[np.arange(self.batch.size), t] = self._actions[:, 0]
        self._launch_step(self._step_ints, self._step_launch.launch)
        if self._history is not None and self.istate[:, INSTANCE.violated].any():
            self._replay_flagged()

    def _replay_flagged(self):
        """Stepping with a lazy deck: replay every instance the kernel flagged (its robot
        reached a group on the shared trajectory faster than foreseen) from its reset, one
        instance at a time with every group simulated, through the actions it was given, and
        take over that run's state, so that this call's outputs are an eager run's."""
        per_instance = ("point_state", "edge_state", "boxes", "scratch", "readback", "com_trace", "episode_return",
                        "instance_state", "candidates", "world_lists", "step_out")
        N = self.batch.size
        for b in np.flatnonzero(self.istate[:, INSTANCE.violated]):
            self.eager_reruns += 1
            sub = type(self)(self.batch.subset(np.array([b])), self.world, self.precision, self.arch,
                                  lazy_deck=False, physics=self.physics)
            sub.use_coupled_groups(self.terrain_coupling())  # the same table layout as this batch's
            episode_steps, readback, task, _ = self._start_args
            sub.start(episode_steps, readback, task, placements=self.istate[b:b + 1, INSTANCE.placement])
            sub._goal_table[0] = self._goal_table[b]
            sub.reset_instances(np.ones(1, dtype=bool))  # (with the goals in place)
            for s in range(int(self.istate[b, INSTANCE.t]) + 1):
                sub.step(self._history[b:b + 1, s])
            for name in per_instance:
                mine, theirs = self._buffers[name], sub._buffers[name]
                host = isinstance(mine, (np.ndarray, torch.Tensor))
                arr, row = (mine, theirs) if host else (mine.to_numpy(), theirs.to_numpy())
                if arr.shape[0] != N * row.shape[0] and not (arr.ndim > 1 and arr.shape[0] == N):
                    continue  # not allocated in this mode (a placeholder)
                arr.reshape(N, -1)[b] = torch.as_tensor(row).reshape(-1) if isinstance(arr, torch.Tensor) \
                    else np.asarray(row).reshape(-1)
                if not host:
                    mine.from_numpy(arr)

    def reset_instances(self, mask: np.ndarray):
        """Reset the instances in `mask` now, without stepping the others."""
        self.istate[:, INSTANCE.reset_request] = mask
        self._reset_launch.launch()

    def set_placements(self, mask: np.ndarray, placements: np.ndarray):
        """The placement (`World.placements`) the instances in `mask` start from at their next reset."""
        self.istate[mask, INSTANCE.placement] = placements[mask]

    def set_goals(self, mask: np.ndarray, n_goals: np.ndarray, goals: np.ndarray):
        """BidirectionalWalker-v0's goals (voxels; (N, width) with n_goals (N,) of them valid)
        of the instances in `mask`, for their next reset."""
        rows = self._goal_table[mask]
        rows[:, 0] = n_goals[mask]
        rows[:, 1:1 + goals.shape[1]] = goals[mask]
        self._goal_table[mask] = rows

    def outputs(self):
        """(observations (N, D), rewards (N,), terminated (N,), truncated (N,)) of the last
        call, views of the kernel's output rows (numpy, or torch with `out_torch`); the flags
        as 0/1 reals."""
        out, D = self.step_out, self.obs_width
        return (out[:, :D], out[:, D + STEP_OUT.reward], out[:, D + STEP_OUT.terminated],
                out[:, D + STEP_OUT.truncated])

    def point_state(self) -> np.ndarray:
        """(N, 2, points, 2) float64, a new array: every point's position and velocity (RK4
        state). On CPU a copy out of the point state's own memory (`runtime.host_view`: no
        launch); on a device gathered there into a compact host array by one prepared launch
        (one transfer of just these, no Taichi launch path and no to_numpy)."""
        N, _, n_points = self.pstate_shape
        prepared = self._snapshot_buffer
        if prepared is None or prepared[0] is not self.pstate:  # (start() allocates a new point state)
            if self.arch == "cpu":
                view = host_view(self.pstate, self.real_np).reshape(N, POINT.count, n_points, 2)
                prepared = (self.pstate, view[:, POINT.pos:POINT.vel + 1], None)
            else:
                host = np.empty((N * 2 * n_points, 2), dtype=self.real_np)
                launch = PreparedLaunch(snapshot_kernel(self.precision, self.arch), (self.pstate, host, N, n_points))
                prepared = (self.pstate, host.reshape(N, 2, n_points, 2), launch)
            self._snapshot_buffer = prepared
        if prepared[2] is not None:
            prepared[2].launch()
        return np.array(prepared[1], dtype=np.float64)


__all__ = ["SteppingAPI"]
