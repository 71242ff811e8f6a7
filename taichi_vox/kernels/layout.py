"""The episode kernel's data, declared once: every slot, column, table and kernel argument.

Everything per instance is indexed instance first and flattened to one dimension; the
extents and table offsets travel in one int array (``ints``) and are read once per instance
into a struct of locals (`Ints`), so they live in registers: indexing a multi-dimensional
ndarray reloads its extents after every store (LLVM cannot rule out aliasing), which made the
spring loop about 1.5x slower. Points of one instance form one index space -- the robot's
points ``[0, robot_points)`` (padded to the batch's largest body), then the world's; edges and
cells likewise. The world's topology is shared by all instances; its state is per instance.

The Python side (`kernels.simulation`) builds every array from these declarations, and the
kernel's signature is checked against `KERNEL_ARGUMENTS` when it is built.
"""

from types import SimpleNamespace

import taichi as ti

from ..controllers.constants import CONTROLLER_NAMES, DECISION_PERIOD  # noqa: F401 (DECISION_PERIOD: the kernels')
from ..physics_config import PhysicsConfig


class Fields:
    """Named positions 0..n-1 of a slot axis or a table's columns (``POINT.vel == 1``)."""

    def __init__(self, *names: str):
        object.__setattr__(self, "names", tuple(names))
        for i, n in enumerate(names):
            object.__setattr__(self, n, i)

    @property
    def count(self) -> int:
        return len(self.names)

    def __setattr__(self, name, value):
        raise AttributeError("Fields are constant")

    def __repr__(self) -> str:
        return f"Fields{self.names}"


# --- per-instance state ---------------------------------------------------------------
# points: slot-major blocks of 2-vectors. stage_*: the RK4 stage's start state; rk_d*: the
# running RK4 increments; force: spring forces of a stage, then the projection's corrections
POINT = Fields("pos", "vel", "vel_true", "pos_last", "contact_force", "stage_pos", "stage_vel",
               "rk_dpos", "rk_dvel", "force")
EDGE = Fields("rest_length", "goal_length")
# episode bookkeeping. active_groups: bit mask of the movable world groups this instance
# simulates (lazy deck); violated: a lazy-deck assumption failed (the instance is re-run
# eagerly); n_world_*: lengths of the instance's lists of simulated world points, edges and
# surface cells; reset_request: the host asks for this instance alone to be reset at the next
# call (which then does not step it: gymnasium's autoreset); flips: Flipper-v0's count of
# full turns (kernels.rewards); goal_index, goal_index_start: BidirectionalWalker-v0's current
# goal, now and at the step's start (its observation reports the latter); placement: which of
# the world's alternative placements (`World.placements`) the instance starts from, set by the
# host before a reset and kept by it; substep_next: where the next launch goes on in an env step
# launched in parts (substeps [substep_first, substep_first + substep_count) a launch, on a
# loop-capped device: `devices.loop_capped`); launch_whole: set by the kernel there when the
# launch ran every loop to its end (the host clears it before each launch)
INSTANCE = Fields("t", "done", "goal", "unstable", "active_groups", "violated", "n_world_points",
                  "n_world_edges", "n_world_surface", "reset_request", "flips", "goal_index", "goal_index_start",
                  "placement", "substep_next", "launch_whole")
KEPT_AT_RESET = (INSTANCE.placement,)
# rows of the per-instance candidate lists: world cells near the robot this substep, the
# robot's surface cells sorted by box left edge, the simulated world surface cells likewise
CANDIDATES = Fields("near_world", "robot_sweep", "world_sweep")
BOX = Fields("x0", "x1", "y0", "y1")
# per-object read-back after every env step (object 0 the robot, then the world's objects):
# COM, COM velocity, orientation, x and y extents (max - min of the points), the area of the
# points' convex hull (the robot's, and only for the tasks that read it); two copies per
# instance, at the end of the last env step ("after") and at its start ("before")
READBACK = Fields("com_x", "com_y", "vel_x", "vel_y", "orientation", "width", "height", "hull_area")
READBACK_TIME = Fields("after", "before")

# --- topology tables --------------------------------------------------------------------
# a cell: corners, the ends of its four sides in stored (outward normal) order, surface bits
# (bit s: side s has no connected neighbour), grid position, material, its sides' edge
# indices, its movable world group (-1 static or robot) and its simulated object
CELL = Fields("tl", "tr", "br", "bl", "top_a", "top_b", "right_a", "right_b", "bottom_a", "bottom_b",
              "left_a", "left_b", "surface_sides", "row", "col", "material", "top_edge", "right_edge",
              "bottom_edge", "left_edge", "group", "object")
ROBOT_EDGE = Fields("a", "b", "driver0", "driver1")  # driver*: actuators driving the side, or -1
EDGE_PARAM = Fields("rest", "stiffness")
ROBOT_COUNT = Fields("points", "edges", "cells", "surface", "rigid", "actuators", "height", "width")
ROBOT_LIST = Fields("surface", "rigid")
# dynamic_points: world points that can influence a movable one (movable ones and fixed ones
# sharing an edge with one); dynamic_edges: edges with a movable end (listed first, by group)
WORLD_COUNT = Fields("points", "edges", "cells", "surface", "dynamic_points", "dynamic_edges")

# tables concatenated per instance (robot) or once (world) into one int and one real array;
# their offsets are `ints` fields named "<pool>_table_<table>"
ROBOT_INT_TABLES = ("count", "edges", "cells", "lists", "controls")
WORLD_INT_TABLES = ("count", "edges", "cells", "fixed", "dynamic", "groups", "point_group", "objects")
ROBOT_REAL_TABLES = ("edge_params", "initial_positions")
# static_keys: each static surface cell's box left edge at the world's default placement, in
# the static list's order (the key of the binary search); placements: alternative initial
# positions of the world points [placed_lo, placed_hi), one block per placement
WORLD_REAL_TABLES = ("edge_params", "initial_positions", "static_keys", "placements")


def group_table_offsets(n_groups: int):
    """Offsets in the packed world group table: [G, n_static, n_rigid, point starts (G+1),
    edge starts (G+1), cell starts (G+1), group surface cells..., static surface cells sorted
    by x..., rigid cells...]."""
    gp = 3
    ge = gp + n_groups + 1
    gc = ge + n_groups + 1
    cl = gc + n_groups + 1
    return gp, ge, gc, cl


# --- modes ------------------------------------------------------------------------------
# (the controller names are controllers.constants'; "global" is spelt global_ in Python)
CONTROLLER = Fields("open_loop", *(n if n != "global" else "global_" for n in CONTROLLER_NAMES))
CONTROLLER_KIND = {name: 1 + i for i, name in enumerate(CONTROLLER_NAMES)}  # name -> CONTROLLER value
# every group simulated per instance; untouched groups read from a shared trajectory; or
# record that trajectory (and flag contacts coupling two groups)
DECK = Fields("eager", "lazy", "record")
# the fused task reward of the call (kernels.rewards): "paper" is the paper's protocol (its
# goal line on the COM, no per-step reward); every other kind is an EvoGym task's step reward;
# "weighted" a registered task's weighted sum of terms (compiled into a kernel variant of its own)
REWARD = Fields("paper", "dx", "dy", "climb2", "jump", "balance", "flip", "carrier_v0", "carrier_v1", "push",
                "thrower", "toppler", "slider", "lifter", "catcher", "biwalk", "wingspan", "height", "area_max",
                "area_min", "weighted")
# the parts of an observation (kernels.observations), written in a task's order: an object's COM
# velocity (2), orientation (1), COM minus the robot's (2); the robot's points minus its COM (2n);
# floor / ceiling distances in 2 sight_dist + 1 columns; BidirectionalWalker-v0's goal index (1)
# and goal (goal x, goal x - robot COM x)
OBS = Fields("vel", "ort", "delta", "rel", "floor", "ceil", "goal_index", "goal_x")
# a part's record in the task table (terrain_mask: bit o-1 set for world object o that a sensor sees)
OBS_PART = Fields("kind", "object", "sight_dist", "terrain_mask")
# per instance after every call of the stepping API: the observation (obs_width), then these
STEP_OUT = Fields("reward", "terminated", "truncated")
LAZY_MARGIN = 0.05  # a group is taken over when a robot's box comes this close to its box
MAX_GROUPS = 30  # groups a lazy deck can track in INSTANCE.active_groups
BOX_SLACK = 1e-9  # widening of a cell's box before the exact point-in-quad test
CPU_SPREAD = 512  # Taichi's minimal CPU block range (make_cpu_multithreaded_range_for)

# --- the scalar arguments ----------------------------------------------------------------
# extents of the flattened arrays, table offsets and the call's modes, in one int array
INT_PARAMS = (
    "n_instances", "points", "edges", "box_rows", "robot_cells", "robot_points", "robot_edges",
    "candidate_width", "world_list_width", "robot_list_width", "scratch_width", "weights_width",
    "control_width", "trace_groups", "episode_steps",
    *(f"robot_table_{t}" for t in ROBOT_INT_TABLES), "robot_int_stride",
    *(f"world_table_{t}" for t in WORLD_INT_TABLES),
    *(f"robot_real_table_{t}" for t in ROBOT_REAL_TABLES), "robot_real_stride",
    *(f"world_real_table_{t}" for t in WORLD_REAL_TABLES),
    "reset", "n_steps", "controller", "n_inputs", "global_height", "global_width", "max_height",
    "max_width", "record", "deck_mode", "readback", "substeps", "substep_first", "substep_count", "action_rows",
    "task", "task_object", "zero",
    # the stepping API's outputs: observe (write STEP_OUT rows), their width, the observation's
    # parts in task_ints, BidirectionalWalker-v0's per-instance goals there ([n_goals, goals...]
    # per instance, goal_width wide), the world points that a placement moves
    "observe", "obs_width", "step_out_width", "obs_parts", "task_goals", "goal_width", "placed_lo", "placed_hi",
)
# zero: always 0, but unknown to the compiler (kernels.readback.rounded: keeps a sum in the
# order written under Taichi's fast math)
INT_INDEX = {n: i for i, n in enumerate(INT_PARAMS)}  # a field's place in the `ints` argument
Ints = ti.types.struct(**{n: ti.i32 for n in INT_PARAMS})
# physics constants (PhysicsConfig, with the derived squared projection bands), the goal line
# and the widest static cell, then the fused task's thresholds (kernels.rewards.TaskRules), in
# one real array
PHYSICS_PARAMS = tuple(n for n in PhysicsConfig.__dataclass_fields__ if n != "substeps")
# (task_low_y: the height below which a reward's 'fell' term applies, task_low_y_far the same
# past task_switch_x; envs.tasks' rule tables name them without the prefix)
TASK_PARAMS = ("task_goal_x", "task_goal_y", "task_goal_bonus", "task_object_goal_x", "task_fall_y",
               "task_flip_lo", "task_flip_hi", "task_min_x", "task_target_x", "task_target_y", "task_low_y",
               "task_low_y_far", "task_switch_x")
# static_shift: how far a placement moves static cells from their keys (the search's slack)
REAL_PARAMS = (*PHYSICS_PARAMS, "band_lo_sq", "band_hi_sq", "goal_x", "static_width", "static_shift",
               *TASK_PARAMS)


def int_params(**values) -> "list[int]":
    """The `ints` argument in declaration order (every field must be given)."""
    missing = [n for n in INT_PARAMS if n not in values]
    extra = [n for n in values if n not in INT_PARAMS]
    if missing or extra:
        raise ValueError(f"int params: missing {missing}, unknown {extra}")
    return [int(values[n]) for n in INT_PARAMS]


def real_params(physics: PhysicsConfig, goal_x: float, static_width: float,
                task_values: "dict[str, float] | None" = None, static_shift: float = 0.0) -> "list[float]":
    """The `reals` argument in declaration order (`task_values`: the TASK_PARAMS of a fused
    task; those not given are inactive thresholds)."""
    values = {n: float(getattr(physics, n)) for n in PHYSICS_PARAMS}
    # squared band limits with a relative margin: an edge clearly inside the band needs no
    # square root in the projection's pre-check
    values["band_lo_sq"] = (1 - physics.band) ** 2 * (1 + 1e-9)
    values["band_hi_sq"] = (1 + physics.band) ** 2 * (1 - 1e-9)
    values["goal_x"] = goal_x
    values["static_width"] = static_width
    values["static_shift"] = static_shift + 1e-9
    values.update(inactive_task_values())
    values.update(task_values or {})
    return [values[n] for n in REAL_PARAMS]


def inactive_task_values() -> "dict[str, float]":
    """TASK_PARAMS whose rules never fire (c.x > big, c.y < -big, big < ort < -big, ...): finite,
    as Taichi's fast math may assume that no value is infinite, and within f32's range."""
    inf = 1e30
    return {"task_goal_x": inf, "task_goal_y": inf, "task_goal_bonus": 0.0, "task_object_goal_x": -inf,
            "task_fall_y": -inf, "task_flip_lo": inf, "task_flip_hi": -inf, "task_min_x": -inf,
            "task_target_x": 0.0, "task_target_y": 0.0, "task_low_y": -inf, "task_low_y_far": -inf,
            "task_switch_x": inf}


# --- the kernel's arguments, in order ----------------------------------------------------
# (name, element kind): "i" int32, "r" real, "v" 2-vector of reals, "w" weights (torch or
# numpy, real)
KERNEL_ARGUMENTS = (
    ("ints", "i"), ("reals", "r"),
    # per-instance state
    ("point_state", "v"), ("edge_state", "r"), ("boxes", "r"), ("scratch", "r"), ("readback", "r"),
    ("com_trace", "v"), ("episode_return", "r"), ("instance_state", "i"), ("candidates", "i"), ("world_lists", "i"),
    # topology
    ("robot_ints", "i"), ("robot_reals", "r"), ("world_ints", "i"), ("world_reals", "r"),
    # controller inputs and records
    ("actions", "r"), ("weights", "w"), ("rec_obs", "r"), ("rec_act", "r"),
    # the lazy deck's shared trajectory
    ("trace_state", "v"), ("trace_box", "r"),
    # the task's tables (observation parts, per-instance goals) and the stepping API's outputs
    ("task_ints", "i"), ("step_out", "r"),
)


def build_indexing():
    """Index functions of every flattened array (Taichi scope), named after what they index.

    `d` is the instance's `Ints`, `b` the instance.
    """
    @ti.func
    def load_ints(ints: ti.template()):
        """The extents, offsets and modes as locals (registers), read once per instance.

        Every Taichi function takes this struct (`d`) and the physics constants (`ph`) as
        `ti.template()`, by reference: a plain struct argument is copied member by member at
        each of the kernel's ~1,000 call sites, which Taichi's frontend rebuilds at every load."""
        return Ints(**{n: ints[i] for i, n in ti.static(enumerate(INT_PARAMS))})

    @ti.func
    def point(d: ti.template(), b, slot, i):  # points[b, slot, i]
        return (b * POINT.count + slot) * d.points + i

    @ti.func
    def edge(d: ti.template(), b, slot, e):  # edges[b, slot, e]
        return (b * EDGE.count + slot) * d.edges + e

    @ti.func
    def box(d: ti.template(), b, c, k):  # boxes[b, c, k]: cell (or group) c's box
        return (b * d.box_rows + c) * BOX.count + k

    @ti.func
    def instance(b, field):  # instance[b, field]
        return b * INSTANCE.count + field

    @ti.func
    def candidate(d: ti.template(), b, row, q):  # candidates[b, row, q]
        return (b * CANDIDATES.count + row) * d.candidate_width + q

    @ti.func
    def world_list(d: ti.template(), b, q):  # world_lists[b, q]: simulated world points, then edges
        return b * d.world_list_width + q

    @ti.func
    def scratch_at(d: ti.template(), b, q):  # scratch[b, q]
        return b * d.scratch_width + q

    @ti.func
    def readback_at(d: ti.template(), b, n_objects, k, o, field):  # readback[b, k (READBACK_TIME), o, field]
        return ((b * READBACK_TIME.count + k) * (n_objects + 1) + o) * READBACK.count + field

    @ti.func
    def robot_count(d: ti.template(), b, field):  # robot tables: count[b, field]
        return b * d.robot_int_stride + d.robot_table_count + field

    @ti.func
    def robot_edge(d: ti.template(), b, e, col):  # edges[b, e, col]
        return b * d.robot_int_stride + d.robot_table_edges + e * ROBOT_EDGE.count + col

    @ti.func
    def robot_cell(d: ti.template(), b, c, col):  # cells[b, c, col]
        return b * d.robot_int_stride + d.robot_table_cells + c * CELL.count + col

    @ti.func
    def robot_list(d: ti.template(), b, row, q):  # lists[b, row, q]
        return b * d.robot_int_stride + d.robot_table_lists + row * d.robot_list_width + q

    @ti.func
    def robot_control(d: ti.template(), b, q):  # controls[b, q]: actuator cells, then the cell at each (r, c)
        return b * d.robot_int_stride + d.robot_table_controls + q

    @ti.func
    def robot_edge_param(d: ti.template(), b, e, col):  # edge_params[b, e, col]
        return b * d.robot_real_stride + d.robot_real_table_edge_params + e * EDGE_PARAM.count + col

    @ti.func
    def robot_initial(d: ti.template(), b, i, k):  # initial_positions[b, i, k]
        return b * d.robot_real_stride + d.robot_real_table_initial_positions + i * 2 + k

    @ti.func
    def world_edge(d: ti.template(), e, k):  # world edges[e, end]
        return d.world_table_edges + e * 2 + k

    @ti.func
    def world_cell(d: ti.template(), c, col):  # world cells[c, col] (c counted from the world's first cell)
        return d.world_table_cells + c * CELL.count + col

    @ti.func
    def world_edge_param(d: ti.template(), e, col):
        return d.world_real_table_edge_params + e * EDGE_PARAM.count + col

    @ti.func
    def world_initial(d: ti.template(), j, k):
        return d.world_real_table_initial_positions + j * 2 + k

    @ti.func
    def placed_initial(d: ti.template(), placement, j, k):  # placements[placement, j - placed_lo, k]
        return d.world_real_table_placements + (placement * (d.placed_hi - d.placed_lo) + j - d.placed_lo) * 2 + k

    @ti.func
    def step_out_at(d: ti.template(), b, q):  # step_out[b, q]
        return b * d.step_out_width + q

    @ti.func
    def trace_box_at(d: ti.template(), t, g, col):  # trace_box[t, g, col]
        return (t * d.trace_groups + g) * 8 + col

    return SimpleNamespace(
        load_ints=load_ints, point=point, edge=edge, box=box, instance=instance, candidate=candidate,
        world_list=world_list, scratch_at=scratch_at, readback_at=readback_at, robot_count=robot_count,
        robot_edge=robot_edge, robot_cell=robot_cell, robot_list=robot_list, robot_control=robot_control,
        robot_edge_param=robot_edge_param, robot_initial=robot_initial, world_edge=world_edge,
        world_cell=world_cell, world_edge_param=world_edge_param, world_initial=world_initial,
        placed_initial=placed_initial, step_out_at=step_out_at, trace_box_at=trace_box_at)
