"""`evaluate`: score many bodies in one batched simulation, controllers run in-kernel."""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
import taichi as ti
import torch

from .controllers import get_controller
from .envs.bodies import validate_bodies
from .envs.voxel_object import VOXEL, build_voxel_object
from .envs.worlds import EPISODE_STEPS, GOAL_BONUS, UNSTABLE_PENALTY, World, get_world, task_world_model
from .kernels import physics as P
from .kernels.batch import RobotBatch, pack_robots, pack_terrain
from .kernels.runtime import PRECISIONS, ensure_runtime

DECISION_PERIOD = P.DECISION_PERIOD
DECISION_COST = 0.05
FITNESS_SHIFT = 5.0
MIN_ACTION, MAX_ACTION = 0.6, 1.6
CONTROLLER_KINDS = {"fixed": P.CTRL_FIXED, "modular": P.CTRL_MODULAR, "global": P.CTRL_GLOBAL}


@dataclass
class EvaluationResult:
    """Per-robot outcome of one episode; every array has the batch as first axis.

    With ``record_decisions=True``: ``observations`` is (N, D, A, 73) for modular (one row
    per actuator in scan order) or (N, D, 1, 8*H*W+1) for global, and ``actions`` (N, D, A)
    holds the target length multipliers chosen at each of the D = ceil(steps/5) decisions;
    entries past a robot's actuator count or past the end of its episode are NaN.
    """

    fitness: np.ndarray  # (N,) dx + goal - 3 unstable - 0.05 decisions + 5
    dx: np.ndarray  # (N,) COM x displacement (simulation units)
    steps: np.ndarray  # (N,) env steps simulated
    reached_goal: np.ndarray  # (N,) bool
    unstable: np.ndarray  # (N,) bool
    com: np.ndarray | None = None  # (N, steps+1, 2) COM after each env step, NaN after the end
    observations: np.ndarray | None = None
    actions: np.ndarray | None = None


def resolve_world(env, catcher_offsets=None) -> World:
    """A `World` as given, or the world of that name: a paper world's short name or an
    EvoGym task id (Catcher-v0's package and pegs at `catcher_offsets`)."""
    if isinstance(env, World):
        return env
    if not isinstance(env, str):
        raise ValueError(f"env must be a world name or a World (one world per batch: instances share its "
                         f"static terrain), got {type(env).__name__}")
    return task_world_model(env, catcher_offsets)  # raises ValueError for an unknown name


def _check_options(env, steps, precision):
    resolve_world(env)
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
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
    weights=None,
    record_decisions: bool = False,
) -> EvaluationResult:
    """Simulate every body for one episode (at most `steps` env steps) and score it.

    `controller`: "fixed" (0.6 / 1.6 alternating every 5 env steps, starting contracted);
    "modular" or "global" with `weights` (N, P) (torch tensor or array, one flat
    `parameters_to_vector` row per robot); or an array (N, steps, max_actuators) of target
    length multipliers per env step in actuator scan order (clipped to [0.6, 1.6]).
    """
    result, _ = simulate(bodies, env, controller, steps, arch, precision, weights=weights,
                         record_decisions=record_decisions)
    if not record_com:
        result.com = None
    return result


def simulate(bodies, env="walker", controller="fixed", steps=EPISODE_STEPS, arch="auto",
             precision="f64", robot_origin: tuple[int, int] | None = None, weights=None,
             record_decisions: bool = False):
    """`evaluate` that also returns the final `BatchSimulation` (for tests and tools).

    `robot_origin` overrides the world's start cell (e.g. to drop a robot from a height).
    """
    sim, plan = _prepare(bodies, env, controller, steps, arch, precision, robot_origin, weights,
                         record_decisions)
    sim.run(steps, plan)
    return sim.result(), sim


def record_trajectory(body, env="walker", controller="fixed", weights=None, steps=EPISODE_STEPS,
                      arch="auto", precision="f64"):
    """Simulate one robot and return (robot points (T+1, n, 2), terrain points (T+1, m, 2), result).

    Runs one kernel call per env step: meant for rendering a single champion, not for speed.
    """
    if weights is not None and not isinstance(controller, str):
        raise ValueError("weights go with a named controller")
    w = None if weights is None else torch.as_tensor(weights).reshape(1, -1)
    sim, plan = _prepare([body], env, controller, steps, arch, precision, None, w, False,
                         lazy_deck=False)  # frames show the whole deck as it moves
    n_r = sim.batch.count[0, P.RC_POINTS]
    PR = sim.batch.pos0.shape[1]
    n_t = sim.world.terrain.n_points
    frames = [(sim.batch.pos0[0, :n_r].copy(), sim.world.terrain.positions.copy())]

    def grab(s, _done):
        pos = s.positions()[0]
        frames.append((pos[:n_r].copy(), pos[PR:PR + n_t].copy()))

    sim.run(steps, plan, chunk=1, on_chunk=grab)
    robot_frames = np.stack([f[0] for f in frames])
    terrain_frames = np.stack([f[1] for f in frames])
    return robot_frames, terrain_frames, sim.result()


def _prepare(bodies, env, controller, steps, arch, precision, robot_origin, weights, record,
             lazy_deck=True, connections=None):
    """Check everything, build and pack the bodies, plan the controller: nothing simulated yet."""
    _check_options(env, steps, precision)
    bodies = validate_bodies(bodies)
    world = resolve_world(env)
    origin = world.robot_origin if robot_origin is None else tuple(robot_origin)
    if connections is None:
        robots = [build_voxel_object(b, origin) for b in bodies]
    else:
        if len(connections) != len(bodies):
            raise ValueError(f"connections must give one entry (None or a (2, k) array) per body: "
                             f"{len(connections)} for {len(bodies)} bodies")
        robots = [build_voxel_object(b, origin) if c is None else build_voxel_object(b, origin, connections=c)
                  for b, c in zip(bodies, connections)]
    batch = pack_robots(robots)
    plan = _controller_plan(controller, weights, batch, steps, record)
    return BatchSimulation(batch, world, precision, ensure_runtime(arch), lazy_deck), plan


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
                   robot_origin=None, catcher_offsets=None) -> Rollout:
    """Drive each body with its own target length multipliers (N, steps, A) in `world` (a
    `World` or a paper world's short name) and record every object's points and read-back
    after every env step. One kernel call per env step: for checks, not for speed."""
    actions = np.asarray(actions, dtype=np.float64)
    if actions.ndim != 3:
        raise ValueError(f"actions must be (N, steps, actuators), got shape {actions.shape}")
    steps = actions.shape[1]
    world = resolve_world(world, catcher_offsets)
    sim, plan = _prepare(bodies, world, actions, steps, arch, precision, robot_origin, None, False,
                         lazy_deck=False, connections=connections)
    N, w = sim.batch.size, sim.world
    n_r = sim.batch.count[:, P.RC_POINTS]
    PR = sim.batch.pos0.shape[1]
    slots = [("robot", 0, int(n_r.max()))] + [
        (o.name, PR + lo, PR + hi) for o, (lo, hi) in zip(w.objects, w.point_ranges)]
    pos_trace = np.full((N, steps + 1, PR + w.terrain.n_points, 2), np.nan)
    obj_trace = np.full((N, steps + 1, len(w.objects) + 1, P.N_READBACK), np.nan)

    def grab(s, done_steps):
        t_now = s.istate[:, P.I_T]
        pos, obj = s.positions(), s.object_state()
        for i in range(N):
            row = done_steps if done_steps > 0 else 0
            if done_steps > 0 and t_now[i] != done_steps:
                continue  # this instance had already ended
            if done_steps > 0 and s.istate[i, P.I_UNSTABLE]:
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
        points["robot"][i, :, n_r[i]:] = np.nan
    ist = sim.istate
    return Rollout(points, obj_trace, ist[:, P.I_UNSTABLE] != 0, ist[:, P.I_T].astype(np.int64), sim)


@dataclass
class ControllerPlan:
    """What the kernel needs to know about the controller of one batch."""

    kind: int
    actions: np.ndarray  # open-loop multipliers, or a dummy
    weights: torch.Tensor | np.ndarray  # (N, P), or a dummy
    n_inputs: int = 0
    grid: tuple[int, int] = (1, 1)
    record: bool = False

    def subset(self, idx: np.ndarray) -> "ControllerPlan":
        """The plan of the robots `idx` of the batch."""
        actions = self.actions if self.kind != P.CTRL_OPEN_LOOP else self.actions[idx]
        weights = self.weights
        if self.kind in (P.CTRL_MODULAR, P.CTRL_GLOBAL):
            weights = weights[torch.as_tensor(idx)] if isinstance(weights, torch.Tensor) else weights[idx]
        return replace(self, actions=np.ascontiguousarray(actions), weights=weights)


def _controller_plan(controller, weights, batch: RobotBatch, steps: int, record: bool) -> ControllerPlan:
    N = batch.size
    dummy_w = np.zeros((1, 1))
    if isinstance(controller, str):
        if controller not in CONTROLLER_KINDS:
            raise ValueError(
                f"unknown controller {controller!r}: expected one of {', '.join(CONTROLLER_KINDS)} "
                "or an action array")
        kind = CONTROLLER_KINDS[controller]
        if kind == P.CTRL_FIXED:
            if weights is not None and np.prod(np.shape(weights)) > 0:
                raise ValueError("the fixed controller takes no weights")
            return ControllerPlan(kind, np.zeros((1, 1, 1)), dummy_w, record=record)
        spec = get_controller(controller, grid_shape=batch.max_shape)
        expected = (N, spec.n_params)
        if weights is None:
            raise ValueError(f"controller {controller!r} needs weights of shape {expected}")
        if tuple(np.shape(weights)) != expected:
            raise ValueError(
                f"weights for controller {controller!r} must have shape {expected}, "
                f"got {tuple(np.shape(weights))}")
        w = weights if isinstance(weights, torch.Tensor) else torch.as_tensor(np.asarray(weights))
        if not torch.isfinite(w).all():
            raise ValueError("weights contain NaN or infinite values")
        return ControllerPlan(kind, np.zeros((1, 1, 1)), w.detach(), spec.n_inputs, batch.max_shape, record)
    if record:
        raise ValueError("record_decisions needs a fixed, modular or global controller")
    actions = np.asarray(controller, dtype=np.float64)
    need = (N, steps, int(batch.n_actuators.max()))
    if actions.ndim != 3 or actions.shape[0] != N or actions.shape[1] < steps or actions.shape[2] < need[2]:
        raise ValueError(f"action array must have shape {need}, got {actions.shape}")
    if not np.all(np.isfinite(actions)):
        raise ValueError("action array contains NaN or infinite values")
    actions = np.ascontiguousarray(np.clip(actions, MIN_ACTION, MAX_ACTION))
    return ControllerPlan(P.CTRL_OPEN_LOOP, actions, dummy_w)


@dataclass(frozen=True)
class SharedDeck:
    """The deck's trajectory when no robot is near it, shared by every instance of a batch.

    ``state`` (T+1, 3, D): position, velocity and finite-difference velocity of every dynamic
    terrain point after each env step; ``boxes`` (T, G, 8): per group and env step, the union
    of its surface cells' boxes over the step's substeps, then that box grown by the static
    cells touching the group's points (the box a robot must stay away from).
    """

    state: np.ndarray
    boxes: np.ndarray


def _probe_robot(world: World):
    """One rigid voxel far to the right of the terrain: it never touches it."""
    x_cells = int(np.ceil(world.terrain.positions[:, 0].max() / VOXEL)) + 20
    return pack_robots([build_voxel_object(np.array([[1]]), (x_cells, 1))])


@lru_cache(maxsize=8)
def shared_deck(world: World, precision: str, arch: str, steps: int) -> SharedDeck | None:
    """Record the untouched deck of `world` for `steps` env steps (None when the world has
    no deformable terrain, or when a contact couples two groups: then every instance simulates
    the whole deck)."""
    arch = ensure_runtime(arch)
    probe = BatchSimulation(_probe_robot(world), world, precision, arch, lazy_deck=False)
    t = probe.terrain
    if not world.soft_terrain or t.n_groups == 0 or t.n_groups > P.MAX_GROUPS:
        return None
    real = ti.f64 if precision == "f64" else ti.f32
    nt = int(t.count[P.TC_DYN_POINTS])
    state = ti.ndarray(dtype=ti.types.vector(2, real), shape=(steps + 1, 3, nt))
    boxes = np.tile(np.array([np.inf, -np.inf, np.inf, -np.inf] * 2, dtype=probe.real_np),
                    (steps, t.n_groups, 1))
    probe.run(steps, ControllerPlan(P.CTRL_FIXED, np.zeros((1, 1, 1)), np.zeros((1, 1))),
              deck_mode=P.DECK_RECORD, trace=(state, boxes), goal_x=np.inf)
    if probe.istate[0, P.I_VIOL] != 0:
        return None
    infl = t.influence_box
    boxes[:, :, 4] = np.minimum(boxes[:, :, 0], infl[:, 0])
    boxes[:, :, 5] = np.maximum(boxes[:, :, 1], infl[:, 1])
    boxes[:, :, 6] = np.minimum(boxes[:, :, 2], infl[:, 2])
    boxes[:, :, 7] = np.maximum(boxes[:, :, 3], infl[:, 3])
    return SharedDeck(state.to_numpy(), boxes)


def _flat(a) -> np.ndarray:
    """A contiguous one-dimensional view (or copy) of a kernel input table."""
    return np.ascontiguousarray(a).reshape(-1)


class BatchSimulation:
    """Device state of one batch of episodes; the kernels advance it in chunks of env steps.

    With `lazy_deck` (the default) a world's deformable terrain is split into groups (the
    bridge's spans between pillars) and an instance simulates a group only from the env step a
    robot comes near it; until then the group follows the shared untouched trajectory, bit for
    bit. An instance whose robot reaches a group faster than foreseen is flagged by the kernel
    and re-run with every group simulated, so results never depend on the option.
    """

    def __init__(self, batch: RobotBatch, world, precision: str, arch: str = "cpu",
                 lazy_deck: bool = True):
        self.batch = batch
        self.world = world
        self.precision = precision
        self.arch = arch
        self.lazy_deck = lazy_deck
        self.real_np = np.float64 if precision == "f64" else np.float32
        self.real_torch = torch.float64 if precision == "f64" else torch.float32
        self.terrain = pack_terrain(world, batch.pos0.shape[1])
        self.advance_kernel = P.episode_kernels(precision, arch)
        self.deck: SharedDeck | None = None
        self.deck_mode = P.DECK_EAGER
        self.eager_reruns = 0  # instances re-run with the whole deck (lazy assumption failed)

    def _f(self, a):
        return np.ascontiguousarray(a, dtype=self.real_np)

    def run(self, steps: int, plan: ControllerPlan, chunk: int | None = None, on_chunk=None,
            deck_mode: int | None = None, trace=None, goal_x: float | None = None,
            readback: bool = False):
        """Reset, then advance `steps` env steps in kernel calls of `chunk` steps each.

        `on_chunk(sim, steps_done)` is called after every kernel call (e.g. to record frames);
        it needs ``lazy_deck=False`` to see the deck's true state between calls. With
        `readback`, every object's COM, COM velocity and orientation are written at reset and
        after every env step (``object_state()``); the whole deck is then simulated.
        """
        b, t = self.batch, self.terrain
        N = b.size
        if deck_mode is None:
            deck_mode = P.DECK_EAGER
            if self.lazy_deck and self.world.soft_terrain and on_chunk is None and not readback:
                self.deck = shared_deck(self.world, self.precision, self.arch,
                                        max(steps, EPISODE_STEPS))
                if self.deck is not None:
                    deck_mode = P.DECK_LAZY
        self.deck_mode = deck_mode
        real = ti.f64 if self.precision == "f64" else ti.f32
        PT = len(t.pos0)
        CR = b.cell.shape[1]
        A = b.ctrl.shape[1] - b.max_shape[0] * b.max_shape[1]
        n_points = b.pos0.shape[1] + PT
        n_edges = b.edge.shape[1] + len(t.edge)
        n_cells = CR + len(t.cell)
        vec2 = ti.types.vector(2, real)
        # the kernels index every per-instance array flattened (see kernels.physics)
        self.pstate_shape = (N, P.N_PSLOTS, n_points)
        self.pstate = ti.ndarray(dtype=vec2, shape=(int(np.prod(self.pstate_shape)),))
        self.estate = ti.ndarray(dtype=real, shape=(N * 2 * n_edges,))
        n_box_rows = n_cells + t.n_groups
        self.boxes = ti.ndarray(dtype=real, shape=(N * n_box_rows * 4,))
        scratch_width = 3 * CR + P.N_HIDDEN + A + max(1, plan.n_inputs)
        scratch = ti.ndarray(dtype=real, shape=(N * scratch_width,))
        self.istate = np.zeros((N, P.N_ISTATE), dtype=np.int32)
        self.com_trace = np.full((N, steps + 1, 2), np.nan, dtype=self.real_np)
        cand_width = max(CR, len(t.cell))
        cand = ti.ndarray(dtype=ti.i32, shape=(N * 3 * cand_width,))
        act_width = max(1, int(t.count[P.TC_DYN_POINTS] + t.count[P.TC_DYN_EDGES]))
        act = ti.ndarray(dtype=ti.i32, shape=(N * act_width,))
        if deck_mode == P.DECK_LAZY:
            trace_state, trace_box = self.deck.state, self.deck.boxes  # recorded in this precision
        elif deck_mode == P.DECK_RECORD:
            trace_state, trace_box = trace
        else:
            trace_state = np.zeros((1, 3, 1, 2), dtype=self.real_np)
            trace_box = np.zeros((1, 1, 8), dtype=self.real_np)
        D = -(-steps // DECISION_PERIOD)
        if plan.record:
            rows = A if plan.kind == P.CTRL_MODULAR else 1
            self.rec_obs = np.full((N, D, rows, max(1, plan.n_inputs)), np.nan, dtype=self.real_np)
            self.rec_act = np.full((N, D, A), np.nan, dtype=self.real_np)
        else:
            self.rec_obs = np.zeros((1, 1, 1, 1), dtype=self.real_np)
            self.rec_act = np.zeros((1, 1, 1), dtype=self.real_np)
        self.record = plan.record
        weights = plan.weights
        if isinstance(weights, torch.Tensor):
            device = "cuda" if self.arch == "cuda" else "cpu"
            weights = weights.to(device=device, dtype=self.real_torch).contiguous()
        else:
            weights = self._f(weights)
        dims = P.kernel_dims(
            N, n_points, n_edges, n_box_rows, CR, b.pos0.shape[1], b.edge.shape[1], cand_width,
            act_width, b.lists.shape[2], scratch_width, weights.shape[1], b.ctrl.shape[1],
            trace_box.shape[1], steps)
        weights = weights.reshape(-1)
        r_count, r_edge, r_cell, r_list = (_flat(x) for x in (b.count, b.edge, b.cell, b.lists))
        r_edgef, t_edgef, t_pos0 = _flat(self._f(b.edgef)), _flat(self._f(t.edgef)), self._f(t.pos0)
        t_edge, t_cell = _flat(t.edge), _flat(t.cell)
        istate = self.istate.reshape(-1)  # views: the kernels write through them
        trace_box = trace_box.reshape(-1)
        actions = self._f(plan.actions)
        ctrl = _flat(b.ctrl)
        n_objects = len(self.world.objects)
        self.obj_state = ti.ndarray(dtype=real, shape=(N * (n_objects + 1) * P.N_READBACK if readback else 1,))
        static = (r_count, r_edge, r_edgef, r_cell, r_list,
                  t.count, t_edge, t_edgef, t_cell, t.fixed, t_pos0, t.dynamic, self._f(b.pos0),
                  deck_mode, act, t.groups, t.point_group, trace_state, trace_box, t.static_width,
                  int(readback), t.objects, self.obj_state)
        goal = self.world.goal_x if goal_x is None else goal_x
        chunk = chunk or steps
        done_steps = 0
        first = True  # the first call also resets every instance (even for 0 steps)
        while first or done_steps < steps:
            n = min(chunk, steps - done_steps)
            self.advance_kernel(
                int(first), n, plan.kind, goal, dims, plan.n_inputs, plan.grid[0], plan.grid[1],
                b.max_shape[0], b.max_shape[1], int(plan.record),
                self.pstate, self.estate, self.boxes, istate, self.com_trace, cand,
                scratch, actions, weights, ctrl, self.rec_obs, self.rec_act, *static,
            )
            first = False
            done_steps += n
            if on_chunk is not None:
                on_chunk(self, done_steps)
            if self.istate[:, P.I_DONE].all():
                break
        if deck_mode == P.DECK_LAZY:
            self._rerun_flagged(steps, plan)

    def _rerun_flagged(self, steps: int, plan: ControllerPlan):
        """Re-run, with the whole deck simulated, the instances the kernel flagged."""
        idx = np.flatnonzero(self.istate[:, P.I_VIOL])
        if len(idx) == 0:
            return
        self.eager_reruns = len(idx)
        sub = BatchSimulation(self.batch.subset(idx), self.world, self.precision, self.arch, lazy_deck=False)
        sub.run(steps, plan.subset(idx))
        self.istate[idx] = sub.istate
        self.com_trace[idx] = sub.com_trace
        if self.record:
            self.rec_obs[idx] = sub.rec_obs
            self.rec_act[idx] = sub.rec_act
        pstate = self.pstate_array()
        pstate[idx] = sub.pstate_array()
        self.pstate.from_numpy(pstate.reshape(-1, 2))

    def object_state(self) -> np.ndarray:
        """(N, 1 + world objects, N_READBACK) read-back after the last env step (robot first,
        then the world objects in ``world.objects`` order; columns physics.RB_*)."""
        n = len(self.world.objects) + 1
        return self.obj_state.to_numpy().reshape(self.batch.size, n, P.N_READBACK).astype(np.float64)

    def pstate_array(self) -> np.ndarray:
        """The per-point state as (N, N_PSLOTS, points, 2)."""
        return self.pstate.to_numpy().reshape(*self.pstate_shape, 2)

    def positions(self) -> np.ndarray:
        """Current point positions (N, PR + PT, 2): robot points first, then the terrain's
        (groups an instance left on the shared trajectory are read from it)."""
        pos = self.pstate_array()[:, P.POS].astype(np.float64)
        if self.deck_mode == P.DECK_LAZY:
            dyn = self.terrain.dynamic
            for k, (ordinals, _, _) in enumerate(self.terrain.group_slices()):
                for i in np.flatnonzero(((self.istate[:, P.I_ACTIVE] >> k) & 1) == 0):
                    pos[i, dyn[ordinals]] = self.deck.state[self.istate[i, P.I_T], 0, ordinals]
        return pos

    def result(self) -> EvaluationResult:
        """Scores of the episodes run so far, with the COM trace (and decisions if recorded)."""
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
        res = EvaluationResult(
            fitness=fitness, dx=dx, steps=simulated, reached_goal=goal, unstable=unstable,
            com=com,
        )
        if self.record:
            obs = self.rec_obs.astype(np.float64)
            act = self.rec_act.astype(np.float64)
            n_act = self.batch.n_actuators
            for i in range(len(obs)):
                act[i, :, n_act[i]:] = np.nan
                if obs.shape[2] > 1:
                    obs[i, :, n_act[i]:] = np.nan
            res.observations, res.actions = obs, act
        return res
