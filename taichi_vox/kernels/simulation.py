"""Device state of one batch of episodes, and the one place that calls the episode kernel.

`BatchSimulation` is made of parts, one module each:

- `device_batch.DeviceBatch`: the packed topology on the device, named readers, chunked runs;
- `buffers.KernelBuffers`: every buffer the kernel declares (`layout.KERNEL_ARGUMENTS`), by
  name, and the kernel call;
- `stepping.SteppingAPI`: one env step per call (the gymnasium API), with the replay of the
  instances the lazy deck flags;
- `deck_recording`: the lazy deck's shared trajectory (`shared_deck`);
- `controller_plan.ControllerPlan`: what the kernel needs to know about the controller.

Here: whether a run follows the lazy deck, and the re-run of the instances the kernel flagged.
The parts' public names are re-exported, so imports from this module keep working.
"""
from __future__ import annotations

import numpy as np

from ..envs.worlds import EPISODE_STEPS
from .batch import static_keys  # noqa: F401 (re-exported)
from .buffers import KERNEL_ARGUMENT_NAMES  # noqa: F401 (re-exported)
from .controller_plan import FIXED_PLAN, ControllerPlan
from .deck_recording import COUPLING_ROUNDS, SharedDeck, _probe_robot, shared_deck  # noqa: F401 (re-exported)
from .device_batch import DeviceBatch
from .layout import DECK, INSTANCE, READBACK
from .rewards import TaskRules
from .stepping import SteppingAPI

READBACK_FIELDS = READBACK.names  # the columns of `object_state`


class BatchSimulation(SteppingAPI, DeviceBatch):
    """Device state of one batch of episodes in one world; the kernel advances it in chunks.

    A batch shares its world's static topology, so every instance is in the same world:
    instances in different worlds are different batches. With `lazy_deck` (the default) a
    world's movable parts are split into groups (the bridge's spans between pillars, a
    package) and an instance simulates a group only from the env step a robot comes near it;
    until then the group follows the shared untouched trajectory, bit for bit. An instance
    whose robot reaches a group faster than foreseen is flagged by the kernel and re-run with
    every group simulated, so results never depend on the option.
    """

    def run(self, steps: int, plan: ControllerPlan, chunk: int | None = None, on_chunk=None,
            deck_mode: int | None = None, trace=None, goal_x: float | None = None, readback: bool = False,
            task: TaskRules | None = None):
        """`DeviceBatch.run` (its arguments and outputs), with the movable world chosen here:
        the lazy deck when the world has soft terrain and no `on_chunk` needs the whole deck,
        and afterwards the re-run of every instance the kernel flagged."""
        if deck_mode is None:
            deck_mode = DECK.eager
            if self.lazy_deck and self.world.soft_terrain and on_chunk is None:
                self.deck = shared_deck(self.world, self.precision, self.arch, max(steps, EPISODE_STEPS),
                                        self.physics)
                if self.deck is not None:
                    deck_mode = DECK.lazy
                    self.use_coupled_groups(self.deck.coupled)
        super().run(steps, plan, chunk, on_chunk, deck_mode, trace, goal_x, readback, task)
        if deck_mode == DECK.lazy:
            self._rerun_flagged(steps, plan)

    def _rerun_flagged(self, steps: int, plan: ControllerPlan):
        """Re-run, with the whole deck simulated, the instances the kernel flagged."""
        idx = np.flatnonzero(self.istate[:, INSTANCE.violated])
        if len(idx) == 0:
            return
        self.eager_reruns = len(idx)
        sub = BatchSimulation(self.batch.subset(idx), self.world, self.precision, self.arch, lazy_deck=False,
                              physics=self.physics)
        sub.run(steps, plan.subset(idx), readback=self._readback, task=self.task)
        self.istate[idx] = sub.istate
        self.com_trace[idx] = sub.com_trace
        self.episode_return[idx] = sub.episode_return
        if self.record:
            self.rec_obs[idx] = sub.rec_obs
            self.rec_act[idx] = sub.rec_act
        pstate = self.pstate_array()
        pstate[idx] = sub.pstate_array()
        self.pstate.from_numpy(pstate.reshape(-1, 2))
        if self._readback:
            rows = self.obj_state.to_numpy().reshape(self.batch.size, -1)
            rows[idx] = sub.obj_state.to_numpy().reshape(len(idx), -1)
            self.obj_state.from_numpy(rows.reshape(-1))


__all__ = ["BatchSimulation", "ControllerPlan", "FIXED_PLAN", "SharedDeck", "shared_deck", "READBACK_FIELDS",
           "static_keys", "KERNEL_ARGUMENT_NAMES", "COUPLING_ROUNDS"]
