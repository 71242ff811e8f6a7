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

from ..envs.tasks.locomotion import LOCOMOTION_SPECS, UNSTABLE_PENALTY
from ..envs.tasks.sensing import VOXEL_SIZE
from .layout import INSTANCE, READBACK, READBACK_TIME, REWARD

V = VOXEL_SIZE  # EvoGym writes thresholds as k * VOXEL_SIZE; the same products here
FALL_PENALTY = 3.0  # fall_y and flip rules (EvoGym: reward -= 3)
MANIPULATION_GOAL_BONUS = 1.0


@dataclass(frozen=True)
class TaskRules:
    """What the kernel needs to score one task: reward kind, task object, thresholds."""

    task_id: str
    kind: int  # layout.REWARD
    task_object: str | None = None  # the world object the reward reads (package, beam)
    values: dict = field(default_factory=dict)  # layout.TASK_PARAMS that apply


def locomotion_rules(s) -> TaskRules:
    """The fused rules of a locomotion task's definition (`envs.tasks.locomotion.LocomotionSpec`)."""
    values = {}
    if s.goal_x is not None:
        values.update(task_goal_x=s.goal_x, task_goal_bonus=s.goal_bonus)
    if s.goal_y is not None:
        values.update(task_goal_y=s.goal_y, task_goal_bonus=s.goal_bonus)
    if s.fall_y is not None:
        values["task_fall_y"] = s.fall_y
    if s.flip is not None:
        values.update(task_flip_lo=s.flip[0], task_flip_hi=s.flip[1])
    if s.min_x is not None:
        values["task_min_x"] = s.min_x
    if s.balance_target is not None:
        values.update(task_target_x=s.balance_target[0], task_target_y=s.balance_target[1])
    return TaskRules(s.task_id, getattr(REWARD, s.reward), None, values)


def _manipulation_rules() -> dict[str, TaskRules]:
    robot_goal = lambda x: {"task_goal_x": x, "task_goal_bonus": MANIPULATION_GOAL_BONUS}  # noqa: E731
    beam_goal = {"task_object_goal_x": 2 * V, "task_goal_bonus": MANIPULATION_GOAL_BONUS}
    rules = (
        TaskRules("Carrier-v0", REWARD.carrier_v0, "package", robot_goal(99 * V)),
        TaskRules("Carrier-v1", REWARD.carrier_v1, "package"),
        TaskRules("Pusher-v0", REWARD.push, "package", robot_goal(99 * 0.1)),
        TaskRules("Pusher-v1", REWARD.push, "package", robot_goal(69 * V)),
        TaskRules("Thrower-v0", REWARD.thrower, "package"),
        TaskRules("BeamToppler-v0", REWARD.toppler, "beam", beam_goal),
        TaskRules("BeamSlider-v0", REWARD.slider, "beam", beam_goal),
        TaskRules("Lifter-v0", REWARD.lifter, "package"),
    )
    return {r.task_id: r for r in rules}


FUSED_TASKS: dict[str, TaskRules] = {
    **{t: locomotion_rules(s) for t, s in LOCOMOTION_SPECS.items()},
    **_manipulation_rules(),
    "WingspanMazimizer-v0": TaskRules("WingspanMazimizer-v0", REWARD.wingspan),
    "HeightMaximizer-v0": TaskRules("HeightMaximizer-v0", REWARD.height),
}

# the tasks whose reward or termination is not computed in the kernel, and why
NOT_FUSED: dict[str, str] = {
    "Catcher-v0": "its package and pegs are placed anew at random for every episode and environment, "
                  "but one kernel call simulates one world",
    "BidirectionalWalker-v0": "its reward follows a random per-episode sequence of goals that the kernel "
                              "does not hold",
    "AreaMaximizer-v0": "its reward is the area of the robot's convex hull, not computed in the kernel",
    "AreaMinimizer-v0": "its reward is the area of the robot's convex hull, not computed in the kernel",
}


def task_rules(task_id: str) -> TaskRules:
    """The fused rules of `task_id`; ValueError naming the task and why for one not fused."""
    if task_id in NOT_FUSED:
        raise ValueError(f"{task_id} cannot be scored in the kernel yet: {NOT_FUSED[task_id]}")
    if task_id not in FUSED_TASKS:
        raise ValueError(f"{task_id} has no in-kernel reward")
    return FUSED_TASKS[task_id]


def build_rewards(real, ix):
    PI = math.pi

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
    def base_reward(instance_state: ti.template(), ph, d, b, c0, c1, q0, q1, r0, r1):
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
            reward = reward + below(r1[1], real(3.0 * V), r1[1], r0[1], real(10.0))
        elif k == REWARD.carrier_v1:
            reward = ti.abs(real(40 * V) - c0[0]) - ti.abs(real(40 * V) - c1[0])
            thresh = real(6.0 * V)
            if r1[0] > real(20 * V):
                thresh = real(4.0 * V)
            reward = reward + below(r1[1], thresh, r1[1], r0[1], real(10.0))
        elif k == REWARD.push:
            reward = (r1[0] - r0[0]) * real(0.75) + (c1[0] - c0[0]) * real(0.5)
            reward = reward + (ti.abs(c0[0] - r0[0]) - ti.abs(c1[0] - r1[0]))
            reward = reward + below(r1[1], real(0.0 * V), r1[1], r0[1], real(10.0))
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
            reward = (r1[1] - r0[1]) * real(10.0)
            reward = reward + (ti.abs(real(5.5 * V) - r0[0]) - ti.abs(real(5.5 * V) - r1[0])) * real(10.0)
            reward = reward + below(c1[1], real(3 * V), c1[1], c0[1], real(20.0))
        elif k == REWARD.wingspan:
            reward = q1[1] - q0[1]
        elif k == REWARD.height:
            reward = q1[2] - q0[2]
        return reward

    @ti.func
    def read(readback: ti.template(), d, b, n_objects, t, o, f):
        return readback[ix.readback_at(d, b, n_objects, t, o, f)]

    @ti.func
    def outcome(readback: ti.template(), instance_state: ti.template(), world_ints: ti.template(), ph, d, b,
                unstable):
        """The step's (reward, terminated, goal reached) of the call's task, as a 3-vector."""
        n_objects = world_ints[d.world_table_objects]
        bt, at = READBACK_TIME.before, READBACK_TIME.after
        o = d.task_object
        c0 = ti.Vector([read(readback, d, b, n_objects, bt, 0, READBACK.com_x),
                        read(readback, d, b, n_objects, bt, 0, READBACK.com_y)], dt=real)
        c1 = ti.Vector([read(readback, d, b, n_objects, at, 0, READBACK.com_x),
                        read(readback, d, b, n_objects, at, 0, READBACK.com_y)], dt=real)
        q0 = ti.Vector([read(readback, d, b, n_objects, bt, 0, f) for f in ti.static(
            (READBACK.orientation, READBACK.width, READBACK.height))], dt=real)
        q1 = ti.Vector([read(readback, d, b, n_objects, at, 0, f) for f in ti.static(
            (READBACK.orientation, READBACK.width, READBACK.height))], dt=real)
        r0 = ti.Vector([read(readback, d, b, n_objects, bt, o, READBACK.com_x),
                        read(readback, d, b, n_objects, bt, o, READBACK.com_y)], dt=real)
        r1 = ti.Vector([read(readback, d, b, n_objects, at, o, READBACK.com_x),
                        read(readback, d, b, n_objects, at, o, READBACK.com_y)], dt=real)
        reward = base_reward(instance_state, ph, d, b, c0, c1, q0, q1, r0, r1)
        done = False
        goal = False
        if unstable:
            reward = reward - real(UNSTABLE_PENALTY)
            done = True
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
