"""Options shared by several `tvox` commands, each declared once, and small parsing helpers.

Nothing here imports the simulator: world names are loaded on first use (a `LazyChoice`), so
`tvox --help` and argument errors come back without Taichi or torch.
"""
from __future__ import annotations

import click

from ..controllers.constants import CONTROLLER_NAMES, LEARNABLE_CONTROLLERS, MAX_MULTIPLIER, MIN_MULTIPLIER
from ..kernels.devices import ARCHES

PRECISIONS = ("f64", "f32")


class LazyChoice(click.Choice):
    """A click.Choice whose choices come from `load()` the first time they are needed. Case is
    ignored (the registry's spelling is passed on), and an unknown name is answered with the
    closest valid ones before the list (a usage error: exit status 2)."""

    def __init__(self, load, case_sensitive: bool = False, kind: str = "env", refused=None):
        self._load, self.kind, self._refused = load, kind, refused
        self.case_sensitive = case_sensitive

    @property
    def choices(self):  # loaded anew each time: an --env-module may have registered tasks since
        return tuple(self._load())

    def convert(self, value, param, ctx):
        by_lower = {c.lower(): c for c in self.choices}
        if str(value) in self.choices:
            return str(value)
        if not self.case_sensitive and str(value).lower() in by_lower:
            return by_lower[str(value).lower()]
        refused = self._refused() if self._refused is not None else {}
        known = {k.lower(): k for k in refused}
        if str(value).lower() in known:
            name = known[str(value).lower()]
            self.fail(f"{name} cannot be scored by evaluate: {refused[name]}", param, ctx)
        from ..evo.settings import TASK_ID_FORM, unknown_name

        own = ("; a task of your own: give the file that registers it with --env-module"
               if self.kind == "env" and TASK_ID_FORM.fullmatch(str(value)) else "")
        self.fail(unknown_name(self.kind, value, self.choices) + own, param, ctx)


def evolvable_world_names():
    """The paper's short names, then the task ids a run can use (those scored in the kernel;
    the registry says which), in registry order, then those an --env-module registered."""
    from ..envs import WORLD_NAMES
    from ..envs.tasks.registry import custom_task_ids, kernel_scored_task_ids

    return (*WORLD_NAMES, *kernel_scored_task_ids(), *custom_task_ids())


def refused_task_reasons() -> dict:
    """Registered tasks a run cannot use, each with why (the registry says which)."""
    from ..envs.tasks.registry import RANDOM_START_REASON, random_start_task_ids

    return {t: RANDOM_START_REASON for t in random_start_task_ids()}


def ppo_world_names():
    """Every task id (PPO steps the gymnasium environment, random starts included), and the
    paper's short names for Walker-v0 and BridgeWalker-v0."""
    from ..envs import WORLD_NAMES
    from ..envs.tasks.registry import task_ids

    return (*WORLD_NAMES, *task_ids())


def fail(exc: Exception):
    """A user error as click's one-line message (no traceback)."""
    raise click.ClickException(str(exc)) from None


def parse_seeds(text: str) -> tuple[int, ...]:
    """'1-10' -> 1..10; '1,4,7' -> (1, 4, 7); ranges and lists combine: '1-3,8'."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            elif part:
                seeds.append(int(part))
    except ValueError:
        raise click.BadParameter(f"{text!r} is not a seed list such as 1-10 or 1,3,5") from None
    if not seeds:
        raise click.BadParameter("no seeds given")
    return tuple(seeds)


def _option(*decls, **attrs):
    """An option decorator whose attributes a command may override (default, help, ...)."""
    def make(**overrides):
        return click.option(*decls, **{**attrs, **overrides})
    return make


def _load_env_modules(ctx, param, values):
    """--env-module: import each file or module before any other option is read (it is eager),
    so that the tasks it registers are ids --env (and the runs read) know."""
    if values:
        from ..evogym_api.tasks import load_env_module

        for value in values:
            try:
                load_env_module(value)
            except ValueError as exc:
                fail(exc)
    return values


def env_module_worker_setup(env_ids):
    """What a Ray worker runs before its work: importing the --env-module files or modules that
    registered these task ids (None when none of them is a task of your own). Registered tasks
    are per process, and a worker is a process of its own."""
    import functools

    from ..envs.tasks.registry import CUSTOM_TASK_SOURCES
    from ..evogym_api.tasks import load_env_modules

    specs = sorted({CUSTOM_TASK_SOURCES.get(env, "") for env in env_ids} - {""})
    return functools.partial(load_env_modules, tuple(specs)) if specs else None


ENV_MODULE_HELP = ("A Python file (tasks.py) or module (my_pkg.tasks) that defines tasks with "
                   "taichi_vox.register_task; their ids then name --env, and the runs of them are read "
                   "(repeatable). A run's config.json records it.")
env_module_option = _option("--env-module", multiple=True, is_eager=True, expose_value=False,
                            callback=_load_env_modules, metavar="FILE|MODULE", help=ENV_MODULE_HELP)


CONTROLLER_HELP = (f"fixed: open-loop {MIN_MULTIPLIER}/{MAX_MULTIPLIER} alternation; modular: shared "
                   "per-voxel MLP; global: one MLP.")
EVOLVE_CONTROLLER_HELP = CONTROLLER_HELP + (" ppo: every new body's controller trained by PPO on the task's reward "
                                            "and scored by its evaluation return (walker runs as Walker-v0: "
                                            "OUT/Walker-v0-5-ppo; see --ppo-timesteps).")

def _check_backend(ctx: click.Context, arch: str | None, precision: str | None) -> None:
    """Refuse an arch this machine lacks (or f64 where its backend has none) in one line, while
    the options are parsed: before a command writes anything."""
    if arch in (None, "auto"):
        return
    from ..kernels.devices import ArchUnavailable, resolve_arch

    try:
        resolve_arch(arch, precision or "f64")
    except ArchUnavailable as exc:
        raise click.BadParameter(str(exc), ctx=ctx, param_hint="'--arch'") from None


def _arch_callback(ctx, param, value):
    _check_backend(ctx, value, ctx.params.get("precision"))
    return value


def _precision_callback(ctx, param, value):
    _check_backend(ctx, ctx.params.get("arch"), value)
    return value


ARCH_HELP = ("Taichi backend: cpu, cuda, vulkan, metal (macOS, f32 only), gpu (Taichi's pick of the GPU backends, "
             "a software Vulkan device included) or auto (CUDA, else a Vulkan or Metal GPU that is not a software "
             "device, else the CPU). Every backend computes the same results, so a run may resume on another; tvox ppo's networks run on CUDA there, else on the CPU.")
arch_option = _option("--arch", type=click.Choice(ARCHES), default="auto", show_default=True, callback=_arch_callback,
                      help=ARCH_HELP)
steps_option = _option("--steps", type=click.IntRange(1), default=None,
                       help="Episode length in env steps (default: the task's EvoGym limit, e.g. 400 for "
                            "Climber-v0; 500 for walker and bridge).")
precision_option = _option("--precision", type=click.Choice(PRECISIONS), default="f64", show_default=True,
                           callback=_precision_callback, help="Float precision of the physics.")
population_option = _option("--population", type=click.IntRange(1), default=16, show_default=True,
                            help="Parents kept each generation.")
checkpoint_every_option = _option("--checkpoint-every", type=click.IntRange(1), default=50, show_default=True,
                                  help="Checkpoint interval in generations.")
ALGORITHM_HELP = ("Search strategy: afpo (the paper's age-fitness Pareto optimisation), innovation-protection "
                  "(AFPO, a body mutation resets the age), map-elites (an archive over actuator fraction x voxel "
                  "count) or ga (EvoGym's GA baseline); see taichi_vox/evo/strategies.")
algorithm_option = _option("--algorithm", default="afpo", show_default=True, metavar="NAME", help=ALGORITHM_HELP)
generations_option = _option("--generations", type=click.IntRange(1), show_default=True, help="AFPO generations.")
seeds_option = _option("--seeds", default="1-10", show_default=True, callback=lambda ctx, param, v: parse_seeds(v),
                       help="Seeds run in lockstep, e.g. 1-10 or 1,3,5.")


def one_seed(ctx, param, value):
    """--seeds of a command that runs one seed: a single seed such as 3 (a list is refused)."""
    if value is None:
        return None
    seeds = parse_seeds(str(value))
    if len(seeds) != 1:
        raise click.BadParameter(f"{value!r} names {len(seeds)} seeds; this command takes one, e.g. --seeds 1 "
                                 "(run it once per seed)")
    return seeds[0]


single_seed_option = _option("--seeds", "seed", default="0", show_default=True, callback=one_seed, metavar="SEED")
SCORING_RULE = ("walker and Walker-v0 (bridge and BridgeWalker-v0) are one world and one setting (W5, "
                "walker5-fixed), scored by the paper's fitness R; every other EvoGym task id is scored by its "
                "episode return")
ENV_HELP = ("World: the paper's walker or bridge, or an EvoGym task id (e.g. Climber-v0, Carrier-v0); "
            + SCORING_RULE + ". Case is ignored.")
env_option = _option("--env", type=LazyChoice(evolvable_world_names, refused=refused_task_reasons), metavar="ENV",
                     help=ENV_HELP)
controller_option = _option("--controller", type=click.Choice(CONTROLLER_NAMES), help=CONTROLLER_HELP)
learnable_controller_option = _option("--controller", type=click.Choice(LEARNABLE_CONTROLLERS), default="modular",
                                      show_default=True, help="The fresh learnable controller evolved on the frozen bodies.")
from_champions_option = _option("--from-champions", "sources", type=click.Path(exists=True, file_okay=False),
                                multiple=True, required=True, help="An `evolve` output directory (repeatable).")


def out_option(default=None, help="Output directory.", file: bool = False):
    """--out: a directory (or, with `file`, a file) path."""
    kind = click.Path(dir_okay=False) if file else click.Path(file_okay=False)
    return click.option("--out", type=kind, default=default, show_default=default is not None, help=help)
