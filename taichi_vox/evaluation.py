"""`evaluate`: score many bodies in one batched simulation."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import taichi as ti

from .envs.bodies import validate_bodies
from .envs.voxel_object import build_voxel_object
from .envs.worlds import EPISODE_STEPS, GOAL_BONUS, UNSTABLE_PENALTY, get_world
from .kernels import physics as P
from .kernels.batch import pack_robots, pack_terrain
from .kernels.runtime import PRECISIONS, ensure_runtime

DECISION_PERIOD = 5
DECISION_COST = 0.05
FITNESS_SHIFT = 5.0
MIN_ACTION, MAX_ACTION = 0.6, 1.6


@dataclass
class EvaluationResult:
    """Per-robot outcome of one episode; every array has the batch as first axis."""

    fitness: np.ndarray  # (N,) dx + goal - 3 unstable - 0.05 decisions + 5
    dx: np.ndarray  # (N,) COM x displacement (simulation units)
    steps: np.ndarray  # (N,) env steps simulated
    reached_goal: np.ndarray  # (N,) bool
    unstable: np.ndarray  # (N,) bool
    com: np.ndarray | None = None  # (N, steps+1, 2) COM after each env step, NaN after the end


def _check_options(env, steps, precision):
    get_world(env)  # raises ValueError for an unknown env
    if not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}: expected 'f64' or 'f32'")


def evaluate(
    bodies,
    env: str = "walker",
    controller="fixed",
    steps: int = EPISODE_STEPS,
    arch: str = "auto",
    precision: str = "f64",
    record_com: bool = False,
) -> EvaluationResult:
    """Simulate every body for one episode (at most `steps` env steps) and score it.

    `controller` is "fixed" (0.6 / 1.6 alternating every 5 env steps, starting contracted)
    or an array (N, steps, max_actuators) of target length multipliers per env step, in
    actuator scan order (clipped to [0.6, 1.6]).
    """
    result, _ = simulate(bodies, env, controller, steps, arch, precision)
    if not record_com:
        result.com = None
    return result


def simulate(bodies, env="walker", controller="fixed", steps=EPISODE_STEPS, arch="auto",
             precision="f64", robot_origin: tuple[int, int] | None = None):
    """`evaluate` that also returns the final `BatchSimulation` (for tests and tools).

    `robot_origin` overrides the world's start cell (e.g. to drop a robot from a height).
    """
    _check_options(env, steps, precision)
    bodies = validate_bodies(bodies)
    world = get_world(env)
    origin = world.robot_origin if robot_origin is None else tuple(robot_origin)
    robots = [build_voxel_object(b, origin) for b in bodies]
    batch = pack_robots(robots)
    N = batch.size

    if isinstance(controller, str):
        if controller != "fixed":
            raise ValueError(f"unknown controller {controller!r}: expected 'fixed' or an action array")
        kind = P.CTRL_FIXED
        actions = np.zeros((1, 1, 1), dtype=np.float64)
    else:
        actions = np.asarray(controller, dtype=np.float64)
        need = (N, steps, int(batch.n_actuators.max()))
        if actions.ndim != 3 or actions.shape[0] != N or actions.shape[1] < steps or actions.shape[2] < need[2]:
            raise ValueError(f"action array must have shape {need}, got {actions.shape}")
        if not np.all(np.isfinite(actions)):
            raise ValueError("action array contains NaN or infinite values")
        kind = P.CTRL_OPEN_LOOP
        actions = np.ascontiguousarray(np.clip(actions, MIN_ACTION, MAX_ACTION))

    resolved = ensure_runtime(arch)
    sim = BatchSimulation(batch, world, precision, resolved)
    sim.run(steps, kind, actions)
    return sim.result(steps, True), sim


class BatchSimulation:
    """Device state of one batch of episodes; the kernels advance it in chunks of env steps."""

    def __init__(self, batch, world, precision: str, arch: str = "cpu"):
        self.batch = batch
        self.world = world
        self.precision = precision
        self.real_np = np.float64 if precision == "f64" else np.float32
        self.terrain = pack_terrain(world, batch.pos0.shape[1])
        self.reset_kernel, self.advance_kernel = P.episode_kernels(precision, arch)

    def _f(self, a):
        return np.ascontiguousarray(a, dtype=self.real_np)

    def run(self, steps: int, controller_kind: int, actions: np.ndarray, chunk: int | None = None):
        b, t = self.batch, self.terrain
        N = b.size
        real = ti.f64 if self.precision == "f64" else ti.f32
        PT = len(t.pos0)
        n_points = b.pos0.shape[1] + PT
        n_edges = b.edge.shape[1] + len(t.edge)
        n_cells = b.cell.shape[1] + len(t.cell)
        vec2 = ti.types.vector(2, real)
        self.pstate = ti.ndarray(dtype=vec2, shape=(N, P.N_PSLOTS, n_points))
        self.estate = ti.ndarray(dtype=real, shape=(N, 2, n_edges))
        self.boxes = ti.ndarray(dtype=real, shape=(N, n_cells, 4))
        self.istate = np.zeros((N, 4), dtype=np.int32)
        self.com_trace = np.full((N, steps + 1, 2), np.nan, dtype=self.real_np)
        cand = ti.ndarray(dtype=ti.i32, shape=(N, max(1, len(t.cell))))
        self.args_static = dict(
            r_count=b.count, r_edge=b.edge, r_edgef=self._f(b.edgef), r_cell=b.cell, r_list=b.lists,
            t_count=t.count, t_edge=t.edge, t_edgef=self._f(t.edgef), t_cell=t.cell, t_list=t.lists,
            t_fixed=t.fixed, t_pairs=t.pairs, t_pos0=self._f(t.pos0), t_dyn=t.dynamic,
        )
        self.reset_kernel(
            self.pstate, self.estate, self.boxes, self.istate, self.com_trace,
            b.count, self._f(b.edgef), b.cell, self._f(b.pos0),
            t.count, self._f(t.edgef), t.cell, self._f(t.pos0),
        )
        actions = self._f(actions)
        a = self.args_static
        chunk = chunk or steps
        done_steps = 0
        while done_steps < steps:
            n = min(chunk, steps - done_steps)
            self.advance_kernel(
                n, controller_kind, self.world.goal_x,
                self.pstate, self.estate, self.boxes, self.istate, self.com_trace, cand, actions,
                a["r_count"], a["r_edge"], a["r_edgef"], a["r_cell"], a["r_list"],
                a["t_count"], a["t_edge"], a["t_edgef"], a["t_cell"], a["t_list"], a["t_fixed"],
                a["t_pairs"], a["t_pos0"], a["t_dyn"],
            )
            done_steps += n
            if self.istate[:, P.I_DONE].all():
                break

    def positions(self) -> np.ndarray:
        """Current point positions (N, PR + PT, 2): robot points first, then the terrain's."""
        return self.pstate.to_numpy()[:, P.POS].astype(np.float64)

    def result(self, steps: int, record_com: bool) -> EvaluationResult:
        ist = self.istate
        simulated = ist[:, P.I_T].astype(np.int64)
        goal = ist[:, P.I_GOAL] != 0
        unstable = ist[:, P.I_UNSTABLE] != 0
        com = self.com_trace.astype(np.float64)
        final_x = com[np.arange(len(com)), simulated, 0]
        dx = final_x - com[:, 0, 0]
        decisions = -(-simulated // DECISION_PERIOD)
        fitness = (dx + GOAL_BONUS * goal + UNSTABLE_PENALTY * unstable
                   - DECISION_COST * decisions + FITNESS_SHIFT)
        for i, n in enumerate(simulated):
            com[i, n + 1:] = np.nan
        return EvaluationResult(
            fitness=fitness, dx=dx, steps=simulated, reached_goal=goal, unstable=unstable,
            com=com if record_com else None,
        )
