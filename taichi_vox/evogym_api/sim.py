"""`EvoSim`: EvoGym's simulator API over the batched kernel, one env or N at once.

``EvoSim(world)`` behaves as ``evogym.EvoSim(world)``: `set_action` holds a robot's target
length multipliers, `step` runs one env step (30 substeps) and returns the unstable flag,
and the readers return EvoGym's arrays in EvoGym's units (voxels) and point order (robots
first, then the other objects by name; each object's points in creation order).

``EvoSim(world, num_envs=N)`` is the same API with a leading env dimension: every env holds
the same world and robot, `set_action` takes (N, actuators), `step` advances all N in one
kernel call and returns (N,) flags, `get_time` is (N,), and every reader returns (N, ...).
`reset(envs=mask)` resets some envs only. A task written with ``axis=-1`` reductions runs in
both forms (see ``examples/simple_env.py``).

Where this differs from EvoGym, on purpose, each refused in one line:

- history: EvoGym keeps a snapshot of every completed step. With ``history="full"`` (the
  default for one env) so does this; with ``history="current"`` (the default for N envs,
  whose full history would grow by N snapshots a step) only times 0 and now are kept, and
  any other time is refused naming the kept ones;
- after an unstable step EvoGym steps on from the half-done substeps; here the env stays at
  its last snapshot (as EvoGym's readers see it) and must be reset before it steps again;
- EvoGym's bare `set_action` does not clip, the kernel clips to [0.6, 1.6]: a value outside
  is refused (`EvoGymBase.step` clips first, as EvoGym's does);
- a world holds one robot (the kernel simulates one per env) and at least one other object;
- `max_steps` (default 10000) bounds the steps since a reset (the kernel's trace buffers).

The state is read from the device once per step (one compact copy of positions and
velocities); the readers slice that copy.
"""
from __future__ import annotations

import numpy as np

from ..controllers.constants import MAX_MULTIPLIER, MIN_MULTIPLIER
from ..envs.constants import EVOGYM_PI, VOXEL_SIZE
from ..envs.evo_world import EvoWorld
from ..envs.world_file import WorldSpec
from ..envs.worlds import world_from_spec
from ..kernels.runtime import PRECISIONS, ensure_runtime
from ..kernels.simulation import BatchSimulation
from ..physics_config import EVOGYM_PHYSICS, PhysicsConfig

HISTORY_MODES = ("full", "current")
DEFAULT_MAX_STEPS = 10_000


class EvoSim:
    """Create, step, reset and read an EvoGym world's simulation (one env, or `num_envs`)."""

    VOXEL_SIZE = VOXEL_SIZE

    def __init__(self, world: EvoWorld, num_envs: int | None = None, *, history: str | None = None,
                 max_steps: int = DEFAULT_MAX_STEPS, arch: str = "auto", precision: str = "f64",
                 physics: PhysicsConfig = EVOGYM_PHYSICS) -> None:
        if not isinstance(world, EvoWorld):
            raise TypeError(f"EvoSim takes an EvoWorld, got {type(world).__name__}")
        if num_envs is not None and (isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer))
                                     or num_envs < 1):
            raise ValueError(f"num_envs must be a positive integer or None (one env), got {num_envs!r}")
        self.batched = num_envs is not None
        self.num_envs = int(num_envs) if self.batched else 1
        history = history or ("current" if self.batched else "full")
        if history not in HISTORY_MODES:
            raise ValueError(f"history must be 'full' or 'current', got {history!r}")
        if history == "full" and self.num_envs > 1:
            raise ValueError("history='full' keeps every step of one env; with num_envs > 1 use history='current'")
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
        if precision not in PRECISIONS:
            raise ValueError(f"unknown precision {precision!r}: expected 'f64' or 'f32'")
        self.history = history
        self.max_steps = int(max_steps)
        specs = world.to_specs()
        robots = [s for s in specs if s.is_robot]
        if len(robots) != 1:
            raise ValueError(f"EvoSim simulates a world with exactly one robot (an object with actuator cells); "
                             f"this one has {len(robots)}: {[r.name for r in robots]}")
        robot = robots[0]
        others = [s for s in specs if not s.is_robot]
        if not others:
            raise ValueError(f"EvoSim needs an object besides the robot {robot.name!r} (a ground): the world has none")
        self.robot_name = robot.name
        kernel_world = world_from_spec(WorldSpec("evoworld", tuple(others)), robot.origin)
        self._sim = BatchSimulation.from_bodies(
            [robot.grid] * self.num_envs, kernel_world, connections=[robot.connections] * self.num_envs,
            robot_origin=robot.origin, precision=precision, arch=ensure_runtime(arch), lazy_deck=False,
            physics=physics)
        self._sim.start(self.max_steps)
        n_robot = int(self._sim.robot_points()[0])
        self._slices = {robot.name: slice(0, n_robot)}
        for obj, (lo, hi) in zip(kernel_world.objects, kernel_world.point_ranges):
            self._slices[obj.name] = slice(n_robot + lo, n_robot + hi)
        flat = robot.grid.reshape(-1)
        self._actuators = np.flatnonzero(np.isin(flat, (3, 4))).astype(np.int64)
        self._action = np.ones((self.num_envs, len(self._actuators)), dtype=np.float64)  # EvoGym: rest lengths
        self._now = self._sim.point_state()  # (N, 2, points, 2): positions, velocities after the last step
        self._initial = self._now[0].copy()  # time 0, the same for every env
        self._time = np.zeros(self.num_envs, dtype=np.int64)
        self._unstable = np.zeros(self.num_envs, dtype=bool)
        self._history = [self._initial.copy()] if self.history == "full" else None

    # --- state --------------------------------------------------------------------------------
    def _read_reset(self, envs: np.ndarray) -> None:
        """Take the state after a reset of `envs`: time 0, snapshot 0."""
        state = self._sim.point_state()
        self._now[envs] = state[envs]
        self._time[envs] = 0
        self._unstable[envs] = False
        self._history = [self._initial.copy()] if self.history == "full" else None

    def reset(self, envs=None) -> None:
        """Back to time 0 (EvoGym's `revert(0)`); with N envs, `envs` (an (N,) mask or indices)
        resets only those."""
        if envs is None:
            mask = np.ones(self.num_envs, dtype=bool)
        else:
            if not self.batched:
                raise ValueError("reset(envs=...) picks envs of a batched EvoSim(world, num_envs=N)")
            mask = self._env_mask(envs)
        if mask.any():
            self._sim.reset_instances(mask)
            self._read_reset(mask)

    def _env_mask(self, envs) -> np.ndarray:
        arr = np.asarray(envs)
        if arr.dtype == bool:
            if arr.shape != (self.num_envs,):
                raise ValueError(f"envs mask must have shape ({self.num_envs},), got {arr.shape}")
            return arr.copy()
        if arr.dtype.kind not in "iu" or arr.ndim > 1 or (arr.size and (arr.min() < 0 or arr.max() >= self.num_envs)):
            raise ValueError(f"envs must be an ({self.num_envs},) bool mask or env indices in 0..{self.num_envs - 1}, "
                             f"got {envs!r}")
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[arr] = True
        return mask

    def step(self):
        """One env step of every env with the actions set; returns EvoGym's unstable flag
        (a bool, or (N,) bools with N envs). An env that went unstable must be reset first."""
        if self._unstable.any():
            bad = np.flatnonzero(self._unstable).tolist()
            which = "" if not self.batched else f"env(s) {bad[:8]} "
            raise RuntimeError(f"EvoSim.step: {which}went unstable at time {int(self._time[bad[0]])}; EvoGym would step "
                               "on from the unfinished step, taichi_vox does not: reset() first")
        full = self._time >= self.max_steps
        if full.any():
            raise RuntimeError(f"EvoSim.step: time {self.max_steps} is max_steps; EvoSim(world, max_steps=...) "
                               "allows longer episodes")
        self._sim.step(self._action)
        state = self._sim.point_state()  # a new array: taken over whole when every env stepped
        unstable = self._sim.unstable()
        ok = ~unstable
        if ok.all():
            self._now = state
        else:
            self._now[ok] = state[ok]  # an unstable step leaves the last snapshot (EvoGym's readers see it)
        self._time[ok] += 1
        self._unstable = unstable
        if self._history is not None and ok[0]:
            self._history.append(self._now[0].copy())
        return unstable.copy() if self.batched else bool(unstable[0])

    # --- actions ---------------------------------------------------------------------------------
    def _check_robot(self, robot_name: str) -> None:
        if robot_name != self.robot_name:
            raise ValueError(f"{robot_name} is not a valid robot name")

    def get_actuator_indices(self, robot_name: str) -> np.ndarray:
        """Indices into ``body.flatten()`` (row 0 = top) of the robot's actuators, as EvoGym gives them."""
        self._check_robot(robot_name)
        return self._actuators.copy()

    def get_indices_of_actuators(self, robot_name: str) -> np.ndarray:
        """EvoGym's simulator-level name for `get_actuator_indices`."""
        return self.get_actuator_indices(robot_name)

    def get_dim_action_space(self, robot_name: str) -> int:
        self._check_robot(robot_name)
        return len(self._actuators)

    def set_action(self, robot_name: str, action) -> None:
        """Hold the robot's target length multipliers, one per actuator ((N, actuators) with N
        envs) in [0.6, 1.6]; the next steps use them."""
        self._check_robot(robot_name)
        action = np.asarray(action, dtype=np.float64)
        A = len(self._actuators)
        if self.batched:
            if action.shape != (self.num_envs, A):
                raise ValueError(f"expected action of shape ({self.num_envs}, {A}) (num_envs, actuators) for "
                                 f"{robot_name}, got {action.shape}")
        elif action.size != A:
            raise ValueError(f"expected action with {A} values but got action with {action.size} values for "
                             f"{robot_name}")
        action = action.reshape(self.num_envs, A)
        if not np.isfinite(action).all():
            raise ValueError(f"action for {robot_name} contains NaN or infinite values")
        if action.size and (action.min() < MIN_MULTIPLIER or action.max() > MAX_MULTIPLIER):
            raise ValueError(f"action for {robot_name} must lie in [{MIN_MULTIPLIER}, {MAX_MULTIPLIER}] (the kernel "
                             f"clips there; EvoGym's bare EvoSim would not), got {action.min():g}..{action.max():g}")
        self._action[:] = action

    # --- readers -------------------------------------------------------------------------------
    def get_time(self):
        """Completed env steps since the reset (an int, or (N,) ints)."""
        return self._time.copy() if self.batched else int(self._time[0])

    def _snapshot(self, time) -> np.ndarray:
        """(N, 2, points, 2) state at `time` (an int, or (N,) ints with N envs): at the current
        time the held snapshot itself (read only: every reader computes a new array from it)."""
        times = np.asarray(time)
        if times.dtype.kind not in "iu" or isinstance(time, bool) or (times.ndim and not self.batched):
            raise TypeError(f"time {time} is not of type int")
        times = np.broadcast_to(times, (self.num_envs,)) if times.ndim == 0 else times
        if times.shape != (self.num_envs,):
            raise ValueError(f"time must be an int or ({self.num_envs},) ints, got shape {times.shape}")
        outside = (times < 0) | (times > self._time)
        if outside.any():
            k = int(np.flatnonzero(outside)[0])
            which = f" for env {k}" if self.batched else ""
            raise ValueError(f"time {int(times[k])} is outside valid range [0, {int(self._time[k])}]{which}")
        if self._history is not None:
            return self._history[int(times[0])][None]
        now = times == self._time
        if now.all():
            return self._now
        out = np.empty_like(self._now)
        for k in np.flatnonzero(~now):
            if times[k] != 0:
                which = f"env {k} " if self.batched else ""
                raise ValueError(f"time {int(times[k])} is not kept: {which}history='current' keeps times 0 and "
                                 f"{int(self._time[k])}; EvoSim(world, history='full') keeps every step as EvoGym does")
            out[k] = self._initial
        out[now] = self._now[now]
        return out

    def _object(self, object_name: str) -> slice:
        if object_name not in self._slices:
            raise ValueError(f"{object_name} is not a valid object name")
        return self._slices[object_name]

    def _shape(self, arr: np.ndarray):
        return arr if self.batched else arr[0]

    def pos_at_time(self, time) -> np.ndarray:
        """(2, points) positions of every point, in voxels ((N, 2, points) with N envs)."""
        return self._shape(np.swapaxes(self._snapshot(time)[:, 0], 1, 2) / self.VOXEL_SIZE)

    def vel_at_time(self, time) -> np.ndarray:
        """(2, points) velocities of every point, in voxels per second."""
        return self._shape(np.swapaxes(self._snapshot(time)[:, 1], 1, 2) / self.VOXEL_SIZE)

    def object_pos_at_time(self, time, object_name: str) -> np.ndarray:
        """(2, n) positions of an object's points, in voxels ((N, 2, n) with N envs)."""
        sl = self._object(object_name)
        return self._shape(np.swapaxes(self._snapshot(time)[:, 0, sl], 1, 2) / self.VOXEL_SIZE)

    def object_vel_at_time(self, time, object_name: str) -> np.ndarray:
        sl = self._object(object_name)
        return self._shape(np.swapaxes(self._snapshot(time)[:, 1, sl], 1, 2) / self.VOXEL_SIZE)

    def object_orientation_at_time(self, time, object_name: str):
        """EvoGym's orientation estimate in [0, 2 pi] (a float, or (N,) floats)."""
        sl = self._object(object_name)
        now = self._snapshot(time)[:, 0, sl]  # (N, n, 2)
        start = self._initial[0, sl][None]
        return self._shape(orientation(now, start)) if self.batched else float(orientation(now, start)[0])

    # --- for the viewer --------------------------------------------------------------------------
    def object_names(self) -> tuple[str, ...]:
        """Every object, in EvoGym's simulation order (the robot, then the others by name)."""
        return tuple(self._slices)

    def cell_quads(self) -> tuple[np.ndarray, np.ndarray]:
        """Corner point indices (cells, 4) and materials of every cell (`BatchSimulation.cell_quads`)."""
        return self._sim.cell_quads(0)

    @property
    def batch_simulation(self) -> BatchSimulation:
        """The kernel's batch behind this simulation."""
        return self._sim


def eigen_mean(points: np.ndarray) -> np.ndarray:
    """The mean of points (N, n, 2) over n, summed in the order of Eigen 3.4's vectorised
    rowwise().sum() as EvoGym's C++ orientation sums (the kernel's twin: `kernels.readback`):
    the first point, then blocks ((p_i + p_i+1) + (p_i+2 + p_i+3)), then the rest one by one.
    Near a cosine of 1 the orientation turns last-bit differences of this COM into jumps of
    up to 0.0045 rad, so the order matters."""
    n = points.shape[1]
    n_blocks = ((n - 1) & ~3) // 4
    acc = points[:, 0].copy()
    for j in range(n_blocks):
        i = 1 + 4 * j
        acc = acc + ((points[:, i] + points[:, i + 1]) + (points[:, i + 2] + points[:, i + 3]))
    for i in range(1 + 4 * n_blocks, n):
        acc = acc + points[:, i]
    return acc / n


def orientation(now: np.ndarray, start: np.ndarray) -> np.ndarray:
    """EvoGym's `Environment::object_orientation_at_time` (spec 7) of points (N, n, 2) against
    their positions at time 0 (N or 1, n, 2): the mean angle between each point's offset from
    the COM now and then, weighted by the offset's length then, reflected to 2 pi - angle when
    the summed cross product is positive (a point exactly at its COM makes that sum NaN, so
    never reflected)."""
    r = now - eigen_mean(now)[:, None]
    r0 = start - eigen_mean(start)[:, None]
    m, m0 = np.sqrt(r[..., 0] * r[..., 0] + r[..., 1] * r[..., 1]), np.sqrt(r0[..., 0] * r0[..., 0] + r0[..., 1] * r0[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        u, u0 = r / m[..., None], r0 / m0[..., None]
        dot = (u * u0).sum(axis=2)
        dot = np.where(m * m0 < 1e-7, 0.99999, dot)
        dot = np.where(dot > 1.0, 0.99999, np.where(dot < -1.0, -0.99999, dot))
        angle = (np.arccos(dot) * m0).sum(axis=1) / np.broadcast_to(m0, m.shape).sum(axis=1)
        cross = (u[..., 0] * u0[..., 1] - u[..., 1] * u0[..., 0]).sum(axis=1)
    return np.where(cross > 0, 2.0 * EVOGYM_PI - angle, angle)


__all__ = ["EvoSim", "orientation", "HISTORY_MODES", "DEFAULT_MAX_STEPS"]
