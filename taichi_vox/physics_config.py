"""EvoGym's physics constants as one typed, documented configuration.

Every number the simulation uses beyond a world's geometry lives here, with EvoGym 2.0.0's
value as the default (``../shared/spec/evogym-physics.md``, appendix and the sections cited
per field). A `PhysicsConfig` is handed to the kernels at run time, so changing one (EvoGym
issue #49 asks for exactly this) needs no recompilation. Spring stiffnesses per material are
part of a body's topology and are set where bodies are built (`envs.voxel_object`).

Not settable: the voxel size (0.1) and the point mass (1.0), which the world geometry and the
rewards assume.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields


@dataclass(frozen=True)
class PhysicsConfig:
    """Integrator, material, contact and ground constants (EvoGym 2.0.0 defaults)."""

    dt: float = 1e-4  # substep length in seconds (section 3)
    substeps: int = 30  # substeps per env step (section 3)
    gravity: float = 110.0  # downward acceleration of every point (3.1)
    drag: float = 0.1  # linear velocity drag force per unit velocity (3.1)
    rebase: float = 0.006  # rest lengths move this fraction of the way to their goal each substep (5)
    band: float = 0.25  # every edge is projected back into [1 - band, 1 + band] x L0 (3.3 pass 1)
    band_factor: float = 0.8  # fraction of the pass-1 correction applied to each end (3.3)
    rigid_band: float = 0.03  # rigid cells' sides are kept within [1 -, 1 +] this x L0 (3.3 pass 2)
    contact_stiffness: float = 2.1e6  # normal force per unit depth between objects (4)
    contact_offset: float = 0.005  # depth added to every contact, so touching already pushes (4)
    point_damping: float = 140.0  # normal damping on the penetrating point (4)
    edge_damping: float = 70.0  # normal damping on each end of the penetrated side (4)
    friction: float = 0.2  # friction limit as a fraction of the normal force (4)
    friction_gain: float = 1200.0  # slope of the tanh friction law (4)
    ground_stiffness: float = 1.4e7  # the y < 0 half-plane's normal force per unit depth (3.1)
    ground_friction: float = 0.2  # the half-plane's tanh friction constant (3.1)
    parallel_threshold: float = 1e-4  # |det| below which two sides count as parallel (4)
    degenerate_length: float = 1e-6  # a side shorter than this scores 1000 as contact side (4)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"PhysicsConfig.{f.name} must be a number, got {value!r}")
            if not value == value or value in (float("inf"), float("-inf")):
                raise ValueError(f"PhysicsConfig.{f.name} must be finite, got {value!r}")
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"PhysicsConfig.substeps must be a positive integer, got {self.substeps!r}")
        for name in ("dt", "contact_stiffness", "friction", "ground_stiffness", "degenerate_length"):
            if getattr(self, name) <= 0:
                raise ValueError(f"PhysicsConfig.{name} must be positive, got {getattr(self, name)!r}")
        if not 0 < self.band < 1 or not 0 < self.rigid_band < 1:
            raise ValueError("PhysicsConfig.band and rigid_band must lie in (0, 1)")

    def as_dict(self) -> dict:
        return asdict(self)


EVOGYM_PHYSICS = PhysicsConfig()
