"""EvoGym tasks' step rewards and terminations inside the kernel ("fused" tasks).

At the end of every env step the kernel has each object's read-back at the step's start and
end (`readback`: COM, COM velocity, orientation, extents); `outcome` turns them into the
task's reward and termination, as the host task functions (`envs.tasks`, the verified
reference) do from the points. One compiled kernel serves every task: the call's int params
select the reward kind (`layout.REWARD`) and the task object, the real params hold the
thresholds (`layout.TASK_PARAMS`; an absent rule gets a threshold that never fires).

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
from ..envs.tasks.registry import TASKS
from .layout import INSTANCE, READBACK, READBACK_TIME, REWARD, TASK_PARAMS


@dataclass(frozen=True)
class TaskRules:
    """What the kernel needs to score one task: reward kind, task object, thresholds."""

    task_id: str
    kind: int  # layout.REWARD
    task_object: str | None = None  # the world object the reward reads (package, beam)
    values: dict = field(default_factory=dict)  # layout.TASK_PARAMS that apply
    observation: tuple = ()  # the task's envs.tasks.base.ObsPart, for the stepping API


def compile_rule(task_id: str, rule: RewardRule, observation: tuple = ()) -> TaskRules:
    """A task's rule table (`envs.tasks`) as the kernel's kind and parameters."""
    if not hasattr(REWARD, rule.kind):
        raise ValueError(f"{task_id}: reward kind {rule.kind!r} is not one the kernel computes ({REWARD.names})")
    values = {f"task_{k}": float(v) for k, v in rule.values.items()}
    unknown = sorted(set(values) - set(TASK_PARAMS))
    if unknown:
        raise ValueError(f"{task_id}: unknown rule thresholds {unknown}")
    return TaskRules(task_id, getattr(REWARD, rule.kind), rule.task_object, values, tuple(observation))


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
    if task_id not in FUSED_TASKS:
        raise ValueError(f"{task_id} has no in-kernel reward")
    return FUSED_TASKS[task_id]


def build_rewards(real, ix):
    PI = math.pi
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
    def base_reward(instance_state: ti.template(), task_ints: ti.template(), ph: ti.template(), d: ti.template(), b,
                    c0, c1, q0, q1, r0, r1):
        """The kind's reward from the robot's read-back (c*: COM, q*: orientation and extents)
        and the task object's COM (r*) at the step's start (0) and end (1)."""
        k = d.task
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
    def read(readback: ti.template(), d: ti.template(), b, n_objects, t, o, f):
        return readback[ix.readback_at(d, b, n_objects, t, o, f)]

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
