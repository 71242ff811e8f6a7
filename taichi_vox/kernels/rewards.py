"""EvoGym tasks' step rewards and terminations inside the kernel ("fused" tasks).

At the end of every env step the kernel has each object's read-back at the step's start and
end (`readback`: COM, COM velocity, orientation, extents); `outcome` turns them into the
task's reward and termination, as the host task functions (`envs.tasks`, the verified
reference) do from the points. One compiled kernel serves every task: the call's int params
select the reward kind (`layout.REWARD`) and the task object, the real params hold the
thresholds (`layout.TASK_PARAMS`; an absent rule gets a threshold that never fires). A task of
`register_task` whose reward is a weighted sum (kind "weighted", `TaskRules.terms`: catalogue
kinds and Taichi functions) compiles a variant of its own that sums them (`build_rewards`).

Every reward is then applied in EvoGym's order: the kind's base reward; unstable step -3
(EvoGym keeps its last snapshot, so the end read-back equals the start's); goals on the
robot's COM (``c1.x > goal_x``, ``c1.y > goal_y``) or the object's (``o1.x < object_goal_x``)
+ bonus and terminate; ``c1.y < fall_y`` -3 and terminate; ``flip_lo < ort1 < flip_hi`` -3
and terminate; ``c1.x < min_x`` terminate.

=================================  ============================================================
kind (tasks)                       base reward (c robot COM, o task object COM; 0 start, 1 end)
=================================  ============================================================
dx (Walker, Bridge, UpStepper,     c1.x - c0.x
DownStepper, ObstacleTraverser,
Hurdler, PlatformJumper,
GapJumper, Traverser, CaveCrawler)
dy (Climber-v0/v1)                 c1.y - c0.y
climb2 (Climber-v2)                (c1.y - c0.y) + 0.2 (c1.x - c0.x)
jump (Jumper-v0)                   10 (c1.y - c0.y) - 5 |c1.x - c0.x|
balance (Balancer-v0/v1)           (|tx - c0.x| - |tx - c1.x|) + (|ty - c0.y| - |ty - c1.y|)
flip (Flipper-v0)                  unrolled orientation gained (INSTANCE.flips counts turns)
carrier_v0 / carrier_v1 / push /   envs.tasks.manipulation's rules (the package or beam is
thrower / toppler / slider /       the task object)
lifter
wingspan / height                  x / y extent of the robot's points, end minus start
=================================  ============================================================
"""

import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import taichi as ti

from ..envs.constants import BIWALK_REACHED, FALL_PENALTY, UNSTABLE_PENALTY, VOXEL_SIZE
from ..envs.tasks.base import RewardRule
from ..envs.tasks.registry import CUSTOM_TASKS, TASKS
from .layout import INSTANCE, READBACK, READBACK_TIME, REWARD, TASK_PARAMS


@dataclass(frozen=True)
class TaskRules:
    """What the kernel needs to score one task: reward kind, task object, thresholds."""

    task_id: str
    kind: int  # layout.REWARD
    task_object: str | None = None  # the world object the reward reads (package, beam)
    values: dict = field(default_factory=dict)  # layout.TASK_PARAMS that apply
    observation: tuple = ()  # the task's envs.tasks.base.ObsPart, for the stepping API
    # kind REWARD.weighted: the envs.tasks.base.RewardTerm summed, which the kernel variant
    # compiled for them computes (`episode.episode_kernels(..., reward_terms=)`)
    terms: tuple = ()


# catalogue kinds a weighted sum may hold: not the paper's protocol, not the tasks whose reward
# walks per-instance goals or draws its start (biwalk, catcher), not a sum itself
SUMMABLE_KINDS = tuple(k for k in REWARD.names if k not in ("paper", "biwalk", "catcher", "weighted"))


def compile_rule(task_id: str, rule: RewardRule, observation: tuple = ()) -> TaskRules:
    """A task's rule table (`envs.tasks`) as the kernel's kind and parameters."""
    if not hasattr(REWARD, rule.kind):
        raise ValueError(f"{task_id}: reward kind {rule.kind!r} is not one the kernel computes ({REWARD.names})")
    values = {f"task_{k}": float(v) for k, v in rule.values.items()}
    unknown = sorted(set(values) - set(TASK_PARAMS))
    if unknown:
        raise ValueError(f"{task_id}: unknown rule thresholds {unknown}")
    terms = tuple(rule.terms)
    if (rule.kind == "weighted") != bool(terms):
        raise ValueError(f"{task_id}: reward kind 'weighted' and reward terms go together (kind {rule.kind!r}, "
                         f"{len(terms)} terms)")
    for term in terms:
        if term.func is None and term.name not in SUMMABLE_KINDS:
            raise ValueError(f"{task_id}: reward term {term.name!r} cannot be summed (summable: "
                             f"{', '.join(SUMMABLE_KINDS)}, or a Taichi function)")
        if not math.isfinite(term.weight):
            raise ValueError(f"{task_id}: reward term {term.name!r} has weight {term.weight!r}; a finite number")
    return TaskRules(task_id, getattr(REWARD, rule.kind), rule.task_object, values, tuple(observation), terms)


FUSED_TASKS: dict[str, TaskRules] = {t: compile_rule(t, task.rule, task.observation) for t, task in TASKS.items()}

# the tasks that `evaluate` does not score: those whose start a task draws anew for every
# episode (`Task.init_state`); the gymnasium environments step them in the kernel, drawing there
NOT_FUSED: frozenset[str] = frozenset(t for t, task in TASKS.items() if task.init_state is not None)
NOT_FUSED_REASON = ("its start is drawn anew at random for every episode; evaluate scores fixed episodes "
                    "(step it through the gymnasium environment)")


def task_rules(task_id: str) -> TaskRules:
    """The in-kernel rules of `task_id` for whole scored episodes; ValueError naming the task and
    why for one that `evaluate` does not score."""
    if task_id in NOT_FUSED:
        raise ValueError(f"{task_id} cannot be scored by evaluate: {NOT_FUSED_REASON}")
    if task_id in CUSTOM_TASKS:  # registered at run time (`register_task`)
        task = CUSTOM_TASKS[task_id]
        return compile_rule(task_id, task.rule, task.observation)
    if task_id not in FUSED_TASKS:
        raise ValueError(f"{task_id} has no in-kernel reward")
    return FUSED_TASKS[task_id]


def readback_struct(real):
    """The Taichi struct a custom reward term receives for one object at one time (see
    `build_rewards`): com, vel (2-vectors), orientation, width, height, hull_area (scalars)."""
    vec2 = ti.types.vector(2, real)
    return ti.types.struct(com=vec2, vel=vec2, orientation=real, width=real, height=real, hull_area=real)


def reads_hull_area(func) -> bool:
    """Whether a custom term's source names ``hull_area`` (the robot's convex hull is then
    computed every step, a gift-wrapping march; otherwise the field holds 0)."""
    import inspect

    try:
        return "hull_area" in inspect.getsource(func)  # (ti.func keeps __wrapped__)
    except (OSError, TypeError):
        return True


def needs_robot_hull(terms) -> bool:
    """Whether a weighted sum reads the robot's hull area (an area kind, or a custom term naming it)."""
    return any(t.name in ("area_max", "area_min") if t.func is None else reads_hull_area(t.func) for t in terms)


def _compile_error_line(exc: Exception) -> str:
    """Taichi's compile error (a traceback of source lines) as its last meaningful line."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip() and not ln.strip().startswith("^")]
    return f"{type(exc).__name__}: {lines[-1] if lines else exc!r}"


def _is_scalar(value) -> bool:
    """Whether a Taichi-scope value is a scalar (storing a vector where a scalar goes aborts the
    process inside LLVM, so the probe refuses it at compile time)."""
    if isinstance(value, (int, float)):
        return True
    get_shape = getattr(value, "get_shape", None)
    if get_shape is None:  # a struct
        return False
    try:
        return not get_shape()
    except Exception:  # noqa: BLE001 - Taichi raises for the shape of a scalar
        return True


def check_custom_term(task_id: str, name: str, func) -> None:
    """Compile a custom term alone in a small kernel (milliseconds, not the episode kernel's
    seconds), so that a term that does not compile, or that does not return a scalar, is one
    ValueError naming it at registration. Initialises Taichi if nothing did yet (`runtime`)."""
    from .runtime import active_arch, ensure_runtime

    arch = active_arch() or ensure_runtime("auto")
    real = ti.f64 if arch in ("cpu", "cuda") else ti.f32
    Readback = readback_struct(real)

    @ti.kernel
    def probe(out: ti.types.ndarray(dtype=real)):
        for i in range(1):
            s0 = Readback(com=ti.Vector([0.0, 0.0], dt=real), vel=ti.Vector([0.0, 0.0], dt=real), orientation=0.0,
                          width=0.0, height=0.0, hull_area=0.0)
            s1 = Readback(com=ti.Vector([0.1, 0.0], dt=real), vel=ti.Vector([0.0, 0.0], dt=real), orientation=0.0,
                          width=0.0, height=0.0, hull_area=0.0)
            value = func(s0, s1, s0, s1)
            ti.static_assert(ti.static(_is_scalar(value)), "it returns a vector or a struct, not a scalar")
            out[i] = ti.cast(value, real)

    import numpy as np

    try:
        probe(np.zeros(1, dtype=np.float64 if real == ti.f64 else np.float32))
    except Exception as exc:  # Taichi's compile errors have no common base class
        raise ValueError(f"{task_id}: reward term {name!r} does not compile as "
                         f"func(robot_start, robot_end, object_start, object_end) -> scalar: "
                         f"{_compile_error_line(exc)}") from None


def build_rewards(real, ix, terms: tuple = ()):
    """The reward functions; `terms` (`envs.tasks.base.RewardTerm`, empty for the catalogue's
    single kinds) compiles a weighted sum into `outcome` instead of the call's kind.

    A custom term (``RewardTerm.func``) is a ``@ti.func`` called once per env step and instance
    as ``func(robot_start, robot_end, object_start, object_end)``: four `readback_struct`
    values -- the robot's and the task object's (the robot's again without a task object)
    read-back at the step's start and end: ``.com`` and ``.vel`` (2-vectors: COM and mean point
    velocity), ``.orientation`` (EvoGym's estimate, radians), ``.width`` / ``.height`` (x / y
    extent of the points) and ``.hull_area`` (the robot's convex hull area, computed only when
    the term's source names it; 0 for objects), in simulation units (0.1 per voxel). It
    returns the term's step reward, a scalar (cast to the kernel's float precision). After an
    unstable step both ends hold the last stable read-back (EvoGym's snapshot)."""
    PI = math.pi
    Readback = readback_struct(real)
    term_kinds = tuple(-1 if t.func is not None else getattr(REWARD, t.name) for t in terms)  # -1: custom
    term_weights = tuple(float(t.weight) for t in terms)
    term_funcs = tuple(t.func for t in terms)

    @ti.func
    def read(readback: ti.template(), d: ti.template(), b, n_objects, t, o, f):
        return readback[ix.readback_at(d, b, n_objects, t, o, f)]

    V = VOXEL_SIZE

    @ti.func
    def below(height, thresh, y1, y0, gain):
        """EvoGym's 'fell below a height' term: gain (y1 - y0) where height < thresh, else 0."""
        out = real(0.0)
        if height < thresh:
            out = gain * (y1 - y0)
        return out

    @ti.func
    def flip_reward(instance_state: ti.template(), b, o0, o1):
        """Flipper-v0: the unrolled orientation gained; INSTANCE.flips counts full turns."""
        flips = instance_state[ix.instance(b, INSTANCE.flips)]
        unrolled0 = ti.cast(flips * 2, real) * real(PI) + o0
        new_flips = flips
        if o0 < real(PI / 3) and o1 > real(5 * PI / 3):
            new_flips -= 1
        if o0 > real(5 * PI / 3) and o1 < real(PI / 3):
            new_flips += 1
        instance_state[ix.instance(b, INSTANCE.flips)] = new_flips
        return (ti.cast(new_flips * 2, real) * real(PI) + o1) - unrolled0

    @ti.func
    def biwalk_reward(instance_state: ti.template(), task_ints: ti.template(), d: ti.template(), b, x0, x1):
        """BidirectionalWalker-v0 (EvoGym's GoalBase.get_reward): the current goal's distance
        gained; a goal the robot's COM ends within BIWALK_REACHED of is passed and the next one
        scored with the same positions. INSTANCE.goal_index advances; goal_index_start keeps the
        index at the step's start (the observation's)."""
        index = instance_state[ix.instance(b, INSTANCE.goal_index)]
        instance_state[ix.instance(b, INSTANCE.goal_index_start)] = index
        n_goals = task_ints[d.task_goals + b * d.goal_width]
        reward = real(0.0)
        active = index < n_goals
        while active:
            k = ti.min(ti.max(index, 0), d.goal_width - 2)
            gx = ti.cast(task_ints[d.task_goals + b * d.goal_width + 1 + k], real) * real(V)
            dist1 = ti.abs(gx - x1)
            reward = ti.abs(gx - x0) - dist1
            reached = dist1 < real(BIWALK_REACHED)
            if reached:
                index += 1
            active = reached and index < n_goals
        instance_state[ix.instance(b, INSTANCE.goal_index)] = index
        return reward

    @ti.func
    def kind_reward(instance_state: ti.template(), task_ints: ti.template(), ph: ti.template(), d: ti.template(), b,
                    k, c0, c1, q0, q1, r0, r1):
        """Kind k's reward from the robot's read-back (c*: COM, q*: orientation and extents)
        and the task object's COM (r*) at the step's start (0) and end (1)."""
        reward = real(0.0)
        if k == REWARD.dx:
            reward = c1[0] - c0[0]
        elif k == REWARD.dy:
            reward = c1[1] - c0[1]
        elif k == REWARD.climb2:
            reward = (c1[1] - c0[1]) + (c1[0] - c0[0]) * real(0.2)
        elif k == REWARD.jump:
            reward = (c1[1] - c0[1]) * real(10.0) - ti.abs(c1[0] - c0[0]) * real(5.0)
        elif k == REWARD.balance:
            tx, ty = ph.task_target_x, ph.task_target_y
            reward = ti.abs(tx - c0[0]) - ti.abs(tx - c1[0])
            reward = reward + (ti.abs(ty - c0[1]) - ti.abs(ty - c1[1]))
        elif k == REWARD.flip:
            reward = flip_reward(instance_state, b, q0[0], q1[0])
        elif k == REWARD.carrier_v0:
            reward = (r1[0] - r0[0]) * real(0.5) + (c1[0] - c0[0]) * real(0.5)
            reward = reward + below(r1[1], ph.task_low_y, r1[1], r0[1], real(10.0))
        elif k == REWARD.carrier_v1:
            tx = ph.task_target_x
            reward = ti.abs(tx - c0[0]) - ti.abs(tx - c1[0])
            thresh = ph.task_low_y
            if r1[0] > ph.task_switch_x:
                thresh = ph.task_low_y_far
            reward = reward + below(r1[1], thresh, r1[1], r0[1], real(10.0))
        elif k == REWARD.push:
            reward = (r1[0] - r0[0]) * real(0.75) + (c1[0] - c0[0]) * real(0.5)
            reward = reward + (ti.abs(c0[0] - r0[0]) - ti.abs(c1[0] - r1[0]))
            reward = reward + below(r1[1], ph.task_low_y, r1[1], r0[1], real(10.0))
        elif k == REWARD.thrower:
            penalty = (c0[0] - c1[0]) * real(0.25)
            if c1[0] < 0:
                penalty = -penalty
            reward = r1[0] - r0[0] + penalty
        elif k == REWARD.toppler:
            reward = ti.abs(r0[0] - c0[0]) - ti.abs(r1[0] - c1[0])
            reward = reward + ti.abs(r1[0] - r0[0]) * real(1.0)
            reward = reward + ti.abs(r1[1] - r0[1]) * real(3.0)
            reward = reward + (r0[1] - r1[1]) * real(10.0)
        elif k == REWARD.slider:
            reward = ti.abs(r0[0] - c0[0]) - ti.abs(r1[0] - c1[0])
            reward = reward + (r1[0] - r0[0]) * real(1.0)
        elif k == REWARD.lifter:
            tx = ph.task_target_x
            reward = (r1[1] - r0[1]) * real(10.0)
            reward = reward + (ti.abs(tx - r0[0]) - ti.abs(tx - r1[0])) * real(10.0)
            reward = reward + below(c1[1], ph.task_low_y, c1[1], c0[1], real(20.0))
        elif k == REWARD.catcher:
            reward = ti.abs(c0[0] - r0[0]) - ti.abs(c1[0] - r1[0])
            reward = reward + below(r1[1], ph.task_low_y, r1[1], r0[1], real(10.0))
        elif k == REWARD.biwalk:
            reward = biwalk_reward(instance_state, task_ints, d, b, c0[0], c1[0])
        elif k == REWARD.wingspan:
            reward = q1[1] - q0[1]
        elif k == REWARD.height:
            reward = q1[2] - q0[2]
        elif k == REWARD.area_max:
            reward = q1[3] * real(10.0) - q0[3] * real(10.0)
        elif k == REWARD.area_min:
            reward = q0[3] * real(10.0) - q1[3] * real(10.0)
        return reward

    @ti.func
    def base_reward(instance_state: ti.template(), task_ints: ti.template(), ph: ti.template(), d: ti.template(), b,
                    c0, c1, q0, q1, r0, r1):
        """The call's kind's reward (the 32 tasks, and a registered task of one catalogue term)."""
        return kind_reward(instance_state, task_ints, ph, d, b, d.task, c0, c1, q0, q1, r0, r1)

    @ti.func
    def object_struct(readback: ti.template(), d: ti.template(), b, n_objects, t, o):
        return Readback(com=ti.Vector([read(readback, d, b, n_objects, t, o, READBACK.com_x),
                                       read(readback, d, b, n_objects, t, o, READBACK.com_y)], dt=real),
                        vel=ti.Vector([read(readback, d, b, n_objects, t, o, READBACK.vel_x),
                                       read(readback, d, b, n_objects, t, o, READBACK.vel_y)], dt=real),
                        orientation=read(readback, d, b, n_objects, t, o, READBACK.orientation),
                        width=read(readback, d, b, n_objects, t, o, READBACK.width),
                        height=read(readback, d, b, n_objects, t, o, READBACK.height),
                        hull_area=read(readback, d, b, n_objects, t, o, READBACK.hull_area))

    @ti.func
    def weighted_reward(readback: ti.template(), instance_state: ti.template(), task_ints: ti.template(),
                        ph: ti.template(), d: ti.template(), b, n_objects, c0, c1, q0, q1, r0, r1):
        """The sum of `terms`, each times its weight, in their order (compiled in: `terms` is
        static)."""
        bt, at = READBACK_TIME.before, READBACK_TIME.after
        robot0 = object_struct(readback, d, b, n_objects, bt, 0)
        robot1 = object_struct(readback, d, b, n_objects, at, 0)
        object0 = object_struct(readback, d, b, n_objects, bt, d.task_object)
        object1 = object_struct(readback, d, b, n_objects, at, d.task_object)
        reward = real(0.0)
        for i in ti.static(range(len(terms))):
            if ti.static(term_kinds[i] >= 0):
                reward += real(term_weights[i]) * kind_reward(instance_state, task_ints, ph, d, b, term_kinds[i],
                                                              c0, c1, q0, q1, r0, r1)
            else:
                reward += real(term_weights[i]) * ti.cast(term_funcs[i](robot0, robot1, object0, object1), real)
        return reward

    @ti.func
    def outcome(readback: ti.template(), instance_state: ti.template(), world_ints: ti.template(),
                task_ints: ti.template(), ph: ti.template(), d: ti.template(), b, unstable):
        """The step's (reward, terminated, goal reached) of the call's task, as a 3-vector."""
        n_objects = world_ints[d.world_table_objects]
        bt, at = READBACK_TIME.before, READBACK_TIME.after
        o = d.task_object
        c0 = ti.Vector([read(readback, d, b, n_objects, bt, 0, READBACK.com_x),
                        read(readback, d, b, n_objects, bt, 0, READBACK.com_y)], dt=real)
        c1 = ti.Vector([read(readback, d, b, n_objects, at, 0, READBACK.com_x),
                        read(readback, d, b, n_objects, at, 0, READBACK.com_y)], dt=real)
        q0 = ti.Vector([read(readback, d, b, n_objects, bt, 0, f) for f in ti.static(
            (READBACK.orientation, READBACK.width, READBACK.height, READBACK.hull_area))], dt=real)
        q1 = ti.Vector([read(readback, d, b, n_objects, at, 0, f) for f in ti.static(
            (READBACK.orientation, READBACK.width, READBACK.height, READBACK.hull_area))], dt=real)
        r0 = ti.Vector([read(readback, d, b, n_objects, bt, o, READBACK.com_x),
                        read(readback, d, b, n_objects, bt, o, READBACK.com_y)], dt=real)
        r1 = ti.Vector([read(readback, d, b, n_objects, at, o, READBACK.com_x),
                        read(readback, d, b, n_objects, at, o, READBACK.com_y)], dt=real)
        reward = real(0.0)
        if ti.static(terms):
            reward = weighted_reward(readback, instance_state, task_ints, ph, d, b, n_objects, c0, c1, q0, q1, r0, r1)
        else:
            reward = base_reward(instance_state, task_ints, ph, d, b, c0, c1, q0, q1, r0, r1)
        done = False
        goal = False
        if unstable:
            reward = reward - real(UNSTABLE_PENALTY)
            done = True
        if d.task == REWARD.biwalk:
            if instance_state[ix.instance(b, INSTANCE.goal_index)] >= task_ints[d.task_goals + b * d.goal_width]:
                reward = reward + ph.task_goal_bonus
                goal = True
        if c1[0] > ph.task_goal_x:
            reward = reward + ph.task_goal_bonus
            goal = True
        if c1[1] > ph.task_goal_y:
            reward = reward + ph.task_goal_bonus
            goal = True
        if r1[0] < ph.task_object_goal_x:
            reward = reward + ph.task_goal_bonus
            goal = True
        if c1[1] < ph.task_fall_y:
            reward = reward - real(FALL_PENALTY)
            done = True
        if q1[0] > ph.task_flip_lo and q1[0] < ph.task_flip_hi:
            reward = reward - real(FALL_PENALTY)
            done = True
        if c1[0] < ph.task_min_x:
            done = True
        return ti.Vector([reward, ti.cast(done or goal, real), ti.cast(goal, real)], dt=real)

    return SimpleNamespace(outcome=outcome)
