"""`evaluate`: score many bodies in one batched simulation, controllers run in-kernel.

Fitness: on the paper's worlds ('walker', 'bridge', and the task ids Walker-v0 and
BridgeWalker-v0) the paper's R = dx + goal - 3 unstable - 0.05 decisions + 5 (spec section 8).
On every other EvoGym task it is the task's episode return, the sum of its step rewards,
computed in the kernel (`kernels.rewards`), with the task's own termination rules ending the
episode there. The paper's decision cost (0.05 per decision) and +5 shift belong to R, not to
EvoGym's rewards, so a task's fitness has neither: the controller still decides every 5 env
steps and each env step's reward counts, exactly as an EvoGym episode whose action is held for
5 steps. Tasks not scored in the kernel (`kernels.rewards.NOT_FUSED`) are refused.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .controllers import get_controller
from .controllers.constants import CONTROLLER_NAMES, DECISION_PERIOD, MAX_MULTIPLIER, MIN_MULTIPLIER
from .envs.bodies import validate_bodies
from .envs.task_worlds import task_info
from .envs.tasks.base import Task
from .envs.tasks.registry import PAPER_WORLDS, has_task
from .envs.constants import GOAL_BONUS, ROBOT_NAME, UNSTABLE_PENALTY
from .envs.worlds import EPISODE_STEPS, World, task_world_model
from .kernels.batch import RobotBatch
from .kernels.rewards import NOT_FUSED_REASON, TaskRules, compile_rule, task_rules
from .kernels.runtime import PRECISIONS
from .kernels.simulation import (READBACK_FIELDS, BatchSimulation, ControllerPlan,
                                 shared_deck)  # noqa: F401 (shared_deck re-exported)
from .physics_config import EVOGYM_PHYSICS, PhysicsConfig

DECISION_COST = 0.05  # protocol: each decision costs 0.05 (spec section 8)
FITNESS_SHIFT = 5.0  # the paper's R = the code's fitness + 5 (spec section 8)
PAPER_TASKS = tuple(PAPER_WORLDS.values())  # task ids that keep the paper's fitness R (Walker-v0, BridgeWalker-v0)
MAX_STEPS = 1_000_000  # longest episode `evaluate` runs (EvoGym's task limits are 1000 at most)


@dataclass
class EvaluationResult:
    """Per-robot outcome of one episode; every array has the batch as first axis.

    With ``record_decisions=True``: ``observations`` is (N, D, A, 73) for modular (one row
    per actuator in scan order) or (N, D, 1, 8*H*W+1) for global, and ``actions`` (N, D, A)
    holds the target length multipliers chosen at each of the D = ceil(steps/5) decisions;
    entries past a robot's actuator count or past the end of its episode are NaN.
    """

    fitness: np.ndarray  # (N,) the paper's dx + goal - 3 unstable - 0.05 decisions + 5, or a task's return
    dx: np.ndarray  # (N,) COM x displacement (simulation units)
    steps: np.ndarray  # (N,) env steps simulated
    reached_goal: np.ndarray  # (N,) bool (a task: ended by one of its goal rules)
    unstable: np.ndarray  # (N,) bool
    com: np.ndarray | None = None  # (N, steps+1, 2) COM after each env step, NaN after the end
    observations: np.ndarray | None = None
    actions: np.ndarray | None = None
    episode_return: np.ndarray | None = None  # (N,) sum of the task's rewards (fused tasks only)
    task: str | None = None  # the task whose return is the fitness (None: the paper's R)


def resolve_world(env, catcher_offsets=None) -> World:
    """A `World` as given, or the world of that name: a paper world's short name or an
    EvoGym task id (Catcher-v0's package and pegs at `catcher_offsets`)."""
    if isinstance(env, World):
        return env
    if isinstance(env, Task):  # a task given as data (`register_task`)
        return task_world_model(env, catcher_offsets)
    if not isinstance(env, str):
        raise ValueError(f"env must be a world name or a World (one world per batch: instances share its "
                         f"static terrain), got {type(env).__name__}")
    return task_world_model(env, catcher_offsets)  # raises ValueError for an unknown name


def scoring_task(env) -> TaskRules | None:
    """The in-kernel task scoring of `env`: None for the paper's fitness R (its short names,
    Walker-v0, BridgeWalker-v0 and any `World`), else the task's rules; a task that cannot be
    scored in the kernel raises ValueError naming it and why."""
    if has_task(env) and env not in PAPER_TASKS:
        return task_rules(env)
    if isinstance(env, Task):
        if env.init_state is not None:
            raise ValueError(f"{env.task_id} cannot be scored by evaluate: {NOT_FUSED_REASON}")
        return compile_rule(env.task_id, env.rule, env.observation)
    return None


def default_steps(env) -> int:
    """The episode limit of `env`: an EvoGym task's own (e.g. 400 for Climber-v0), else 500."""
    if has_task(env) or (isinstance(env, Task) and env.world is not None):
        return task_info(env).max_episode_steps
    return EPISODE_STEPS


def _check_options(env, steps, precision):
    resolve_world(env)
    scoring_task(env)
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if steps > MAX_STEPS:  # the COM trace alone is 16 bytes per robot and step, allocated up front
        raise ValueError(f"steps must be at most {MAX_STEPS} env steps per episode, got {steps}")
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}: expected 'f64' or 'f32'")


def evaluate(
    bodies,
    env: str = "walker",
    controller="fixed",
    steps: int | None = None,
    arch: str = "auto",
    precision: str = "f64",
    record_com: bool = False,
    weights=None,
    record_decisions: bool = False,
    physics: PhysicsConfig = EVOGYM_PHYSICS,
    connections=None,
) -> EvaluationResult:
    """Simulate every body for one episode (at most `steps` env steps) and score it.

    `env`: 'walker', 'bridge', an EvoGym task id, a `Task` (`taichi_vox.register_task`) or a
    `World` (one world per call: the batch shares it). `steps`: the episode limit, by default the task's EvoGym limit (500 for the
    paper worlds and for a `World`). Fitness is the paper's R on the paper worlds (Walker-v0,
    BridgeWalker-v0 included) and on a `World`, and the task's episode return elsewhere (see
    the module docstring; Catcher-v0 and BidirectionalWalker-v0, `kernels.rewards.NOT_FUSED`, are refused).
    `controller`: "fixed" (0.6 / 1.6 alternating every 5 env steps, starting
    contracted); "modular" or "global" with `weights` (N, P) (torch tensor or array, one flat
    `parameters_to_vector` row per robot); or an array (N, steps, max_actuators) of target
    length multipliers per env step in actuator scan order (clipped to [0.6, 1.6]).
    `physics`: the simulator's constants (EvoGym's by default). `connections`: None (every
    body fully 4-connected) or one entry per body, None or EvoGym's (2, k) array of connected
    local cell-index pairs.
    """
    result, _ = simulate(bodies, env, controller, steps, arch, precision, weights=weights,
                         record_decisions=record_decisions, physics=physics, connections=connections)
    if not record_com:
        result.com = None
    return result


def simulate(bodies, env="walker", controller="fixed", steps=None, arch="auto",
             precision="f64", robot_origin: tuple[int, int] | None = None, weights=None,
             record_decisions: bool = False, physics: PhysicsConfig = EVOGYM_PHYSICS, connections=None,
             task="auto"):
    """`evaluate` that also returns the final `BatchSimulation` (for tests and tools).

    `robot_origin` overrides the world's start cell (e.g. to drop a robot from a height).
    `task`: "auto" (`scoring_task(env)`), None (the paper's fitness R) or a
    `kernels.rewards.TaskRules` to score with (e.g. Walker-v0's own reward).
    """
    steps = default_steps(env) if steps is None else steps
    sim, plan = _prepare(bodies, env, controller, steps, arch, precision, robot_origin, weights,
                         record_decisions, physics=physics, connections=connections)
    rules = scoring_task(env) if isinstance(task, str) and task == "auto" else task
    sim.run(steps, plan, task=rules)
    return episode_result(sim), sim


def record_trajectory(body, env="walker", controller="fixed", weights=None, steps=None,
                      arch="auto", precision="f64"):
    """Simulate one robot and return (robot points (T+1, n, 2), terrain points (T+1, m, 2), result).

    `record_trajectories` of one body, every env step: meant for rendering a single champion.
    """
    w = None if weights is None else torch.as_tensor(weights).reshape(1, -1)
    rec = record_trajectories([body], env, controller, w, steps, arch, precision)
    n_r = rec.robot_points[0]
    return rec.robot[0, :, :n_r], rec.world[0], rec.result


@dataclass
class Trajectories:
    """Point positions of a batch recorded every few env steps (`record_trajectories`).

    ``robot`` is (N, F, max robot points, 2), NaN past a body's own ``robot_points[i]``;
    ``world`` is (N, F, world points, 2) in the world's merged point order; frame k is the
    state after ``frame_steps[k]`` env steps (frame 0 the rest state). An instance's frames
    past its own ``result.steps`` hold its final state.
    """

    robot: np.ndarray
    world: np.ndarray
    robot_points: np.ndarray  # (N,) points of each robot
    frame_steps: np.ndarray  # (F,) env steps done at each frame
    result: EvaluationResult


def record_trajectories(bodies, env="walker", controller="fixed", weights=None, steps=None,
                        arch="auto", precision="f64", every: int = 1) -> Trajectories:
    """Simulate every body in one batch and record every object's points every `every` env
    steps (one kernel call per `every` steps, one read-back after each; the whole deck is
    simulated so the frames show it moving). `weights` (N, P) as for `evaluate`."""
    if weights is not None and not isinstance(controller, str):
        raise ValueError("weights go with a named controller")
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    steps = default_steps(env) if steps is None else steps
    sim, plan = _prepare(bodies, env, controller, steps, arch, precision, None, weights, False,
                         lazy_deck=False)
    n_r = sim.robot_points()
    PR = sim.batch.pos0.shape[1]
    n_t = sim.world.terrain.n_points
    robot0 = sim.batch.pos0.astype(np.float64).copy()
    for i, n in enumerate(n_r):
        robot0[i, n:] = np.nan
    robot, world = [robot0], [np.broadcast_to(sim.world.terrain.positions, (len(n_r), n_t, 2)).copy()]
    frame_steps = [0]

    def grab(s, done_steps):
        pos = s.positions()
        r = pos[:, :PR].copy()
        r[np.isnan(robot0)] = np.nan
        robot.append(r)
        world.append(pos[:, PR:PR + n_t].copy())
        frame_steps.append(done_steps)

    sim.run(steps, plan, chunk=every, on_chunk=grab, task=scoring_task(env))
    return Trajectories(np.stack(robot, axis=1), np.stack(world, axis=1), n_r, np.asarray(frame_steps),
                        episode_result(sim))


def _prepare(bodies, env, controller, steps, arch, precision, robot_origin, weights, record,
             lazy_deck=True, connections=None, physics: PhysicsConfig = EVOGYM_PHYSICS):
    """Check everything, build and pack the bodies, plan the controller: nothing simulated yet."""
    _check_options(env, steps, precision)
    bodies = validate_bodies(bodies)
    world = resolve_world(env)
    if connections is not None:
        given = len(connections) if hasattr(connections, "__len__") and not isinstance(connections, str) else None
        if given != len(bodies):
            raise ValueError(f"connections must give one entry (None or a (2, k) array) per body: "
                             f"{type(connections).__name__ if given is None else given} for {len(bodies)} bodies")
    if not isinstance(physics, PhysicsConfig):
        raise TypeError(f"physics must be a PhysicsConfig, got {type(physics).__name__}")
    sim = BatchSimulation.from_bodies(bodies, world, connections=connections, robot_origin=robot_origin,
                                      precision=precision, arch=arch, lazy_deck=lazy_deck, physics=physics)
    return sim, _controller_plan(controller, weights, sim.batch, steps, record)


@dataclass
class Rollout:
    """Every object's points after each env step of an open-loop episode (parity checks).

    ``points[name]`` is (N, steps + 1, n_points, 2) in simulation units and the object's own
    point order ('robot' and each world object); a row past an instance's end is NaN, and the
    unstable step repeats the previous row (EvoGym keeps the last snapshot). ``objects`` is
    the kernel's read-back (N, steps + 1, 1 + world objects, N_READBACK) in the same layout;
    ``simulation`` holds the state after the last step.
    """

    points: dict[str, np.ndarray]
    objects: np.ndarray
    unstable: np.ndarray
    steps: np.ndarray
    simulation: "BatchSimulation"


def rollout_points(bodies, world, actions, connections=None, arch="cpu", precision="f64",
                   robot_origin=None, catcher_offsets=None, physics: PhysicsConfig = EVOGYM_PHYSICS) -> Rollout:
    """Drive each body with its own target length multipliers (N, steps, A) in `world` (a
    `World` or a paper world's short name) and record every object's points and read-back
    after every env step. One kernel call per env step: for checks, not for speed."""
    actions = np.asarray(actions, dtype=np.float64)
    if actions.ndim != 3:
        raise ValueError(f"actions must be (N, steps, actuators), got shape {actions.shape}")
    steps = actions.shape[1]
    world = resolve_world(world, catcher_offsets)
    sim, plan = _prepare(bodies, world, actions, steps, arch, precision, robot_origin, None, False,
                         lazy_deck=False, connections=connections, physics=physics)
    N, w = sim.batch.size, sim.world
    n_r = sim.robot_points()
    PR = sim.batch.pos0.shape[1]
    slots = [(ROBOT_NAME, 0, int(n_r.max()))] + [
        (o.name, PR + lo, PR + hi) for o, (lo, hi) in zip(w.objects, w.point_ranges)]
    pos_trace = np.full((N, steps + 1, PR + w.terrain.n_points, 2), np.nan)
    obj_trace = np.full((N, steps + 1, len(w.objects) + 1, len(READBACK_FIELDS)), np.nan)

    def grab(s, done_steps):
        t_now = s.time()
        pos, obj, unstable = s.positions(), s.object_state(), s.unstable()
        for i in range(N):
            row = done_steps if done_steps > 0 else 0
            if done_steps > 0 and t_now[i] != done_steps:
                continue  # this instance had already ended
            if done_steps > 0 and unstable[i]:
                pos_trace[i, row] = pos_trace[i, row - 1]
                obj_trace[i, row] = obj_trace[i, row - 1]
            else:
                pos_trace[i, row] = pos[i]
                obj_trace[i, row] = obj[i]

    sim.run(0, plan, chunk=1, on_chunk=grab, readback=True)
    sim.run(steps, plan, chunk=1, on_chunk=grab, readback=True)
    points = {}
    for name, lo, hi in slots:
        points[name] = pos_trace[:, :, lo:hi].copy()
    for i in range(N):  # padding past a smaller robot's points
        points[ROBOT_NAME][i, :, n_r[i]:] = np.nan
    return Rollout(points, obj_trace, sim.unstable(), sim.time(), sim)


def _shape_of(x, what: str) -> tuple:
    """np.shape(x), or ValueError naming `what` when x's rows differ in length."""
    try:
        return tuple(np.shape(x))
    except ValueError:
        raise ValueError(f"{what} must be an array; its rows differ in length") from None


def _controller_plan(controller, weights, batch: RobotBatch, steps: int, record: bool) -> ControllerPlan:
    N = batch.size
    if isinstance(controller, str):
        if controller not in CONTROLLER_NAMES:
            raise ValueError(
                f"unknown controller {controller!r}: expected one of {', '.join(CONTROLLER_NAMES)} "
                "or an action array")
        if controller == "fixed":
            if weights is not None and np.prod(_shape_of(weights, "weights")) > 0:
                raise ValueError("the fixed controller takes no weights")
            return ControllerPlan.fixed(record=record)
        spec = get_controller(controller, grid_shape=batch.max_shape)
        expected = (N, spec.n_params)
        if weights is None:
            raise ValueError(f"controller {controller!r} needs weights of shape {expected}")
        if _shape_of(weights, "weights") != expected:
            raise ValueError(
                f"weights for controller {controller!r} must have shape {expected}, "
                f"got {tuple(np.shape(weights))}")
        if not isinstance(weights, torch.Tensor):
            arr = np.asarray(weights)
            if arr.dtype.kind not in "iuf":
                raise ValueError(f"weights must be real numbers, got dtype {arr.dtype}")
            weights = torch.as_tensor(arr)
        elif weights.is_complex() or weights.dtype == torch.bool:
            raise ValueError(f"weights must be real numbers, got dtype {weights.dtype}")
        w = weights
        if not torch.isfinite(w).all():
            raise ValueError("weights contain NaN or infinite values")
        return ControllerPlan.network(controller, w.detach(), spec.n_inputs, batch.max_shape, record)
    if record:
        raise ValueError("record_decisions needs a fixed, modular or global controller")
    try:
        actions = np.asarray(controller, dtype=np.float64)
    except (ValueError, TypeError):
        raise ValueError(f"controller must be {', '.join(map(repr, CONTROLLER_NAMES))} or an action array "
                         f"(N, steps, actuators) of numbers, got {type(controller).__name__}") from None
    need = (N, steps, int(batch.n_actuators.max()))
    if actions.ndim != 3 or actions.shape[0] != N or actions.shape[1] < steps or actions.shape[2] < need[2]:
        raise ValueError(f"action array must have shape {need}, got {actions.shape}")
    if not np.all(np.isfinite(actions)):
        raise ValueError("action array contains NaN or infinite values")
    actions = np.ascontiguousarray(np.clip(actions, MIN_MULTIPLIER, MAX_MULTIPLIER))
    return ControllerPlan.open_loop(actions)


def episode_result(sim: BatchSimulation) -> EvaluationResult:
    """Scores of the episodes `sim` ran, with the COM trace (and decisions if recorded): the
    research fitness dx + goal - 3 unstable - 0.05 per decision, + 5 (spec section 8), or,
    where the kernel scored a task, its episode return (no decision cost, no shift)."""
    simulated = sim.time()
    goal = sim.goal_reached()
    unstable = sim.unstable()
    com = sim.com_trace.astype(np.float64)
    final_x = com[np.arange(len(com)), simulated, 0]
    dx = final_x - com[:, 0, 0]
    decisions = -(-simulated // DECISION_PERIOD)
    fitness = (dx + GOAL_BONUS * goal - UNSTABLE_PENALTY * unstable
               - DECISION_COST * decisions + FITNESS_SHIFT)
    for i, n in enumerate(simulated):
        com[i, n + 1:] = np.nan
    res = EvaluationResult(fitness=fitness, dx=dx, steps=simulated, reached_goal=goal, unstable=unstable, com=com)
    task = getattr(sim, "task", None)
    if task is not None:
        res.episode_return = sim.episode_return.astype(np.float64)
        res.fitness = res.episode_return.copy()
        res.task = task.task_id
    if sim.record:
        obs = sim.rec_obs.astype(np.float64)
        act = sim.rec_act.astype(np.float64)
        n_act = sim.batch.n_actuators
        for i in range(len(obs)):
            act[i, :, n_act[i]:] = np.nan
            if obs.shape[2] > 1:
                obs[i, :, n_act[i]:] = np.nan
        res.observations, res.actions = obs, act
    return res
