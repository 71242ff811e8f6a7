"""`tvox landscape`: controller-only AFPO on every valid body of a box (or a sample), in chunks."""
from __future__ import annotations

import sys

import click

from ..controllers.constants import LEARNABLE_CONTROLLERS
from .options import (arch_option, env_module_option, env_module_worker_setup, env_option, fail, out_option,
                      population_option, precision_option, single_seed_option, steps_option)


@click.command()
@env_module_option()
@env_option(default="walker", show_default=True)
@click.option("--size", type=int, default=3, show_default=True,
              help="Box side, 3..5: every valid SIZE x SIZE body (4 and 5 need --sample).")
@click.option("--generations", type=click.IntRange(1), default=299, show_default=True,
              help="AFPO generations per body after the initial population (the study's 300 recorded "
                   "generations = 299).")
@click.option("--controller", type=click.Choice(LEARNABLE_CONTROLLERS), default="global", show_default=True,
              help="The evolved controller (global: one MLP over the box, like the study's centralised one).")
@click.option("--sample", type=click.IntRange(1), default=None,
              help="Evolve N valid bodies drawn uniformly with --seeds instead of all of them.")
@single_seed_option(help="Seed of the --sample draw (one seed).")
@click.option("--from-champions", "sources", type=click.Path(exists=True, file_okay=False), multiple=True,
              help="Evolve the champion bodies of these `evolve`/`grid` runs instead (repeatable): their place "
                   "in a landscape of the same protocol.")
@click.option("--shard", default=None, metavar="K/N",
              help="Run only chunks K-1, K-1+N, ... (shard K of N); shards may share --out.")
@click.option("--chunk-size", type=click.IntRange(1), default=1024, show_default=True,
              help="Bodies run in lockstep (one kernel call per generation: 17 x CHUNK robots).")
@population_option()
@steps_option()
@arch_option()
@precision_option()
@click.option("--checkpoint-every", type=click.IntRange(1), default=10, show_default=True,
              help="Checkpoint interval of a running chunk, in generations.")
@out_option("runs/landscape", "Output directory: landscape.json, chunks/, landscape.parquet, figures/.")
@click.option("--ray-address", default=None,
              help="Run --shards shards as Ray tasks ('local' or a cluster address); --out must be shared.")
@click.option("--shards", type=click.IntRange(1), default=None, help="With --ray-address: how many shards.")
@click.option("--figures/--no-figures", default=True, show_default=True,
              help="Draw the figures once every chunk is finished.")
def landscape(env, size, generations, controller, sample, seed, sources, shard, chunk_size, population, steps, arch,
              precision, checkpoint_every, out, ray_address, shards, figures):
    """Evolve a controller for each valid body of a box, the body fixed (Mertan & Cheney 2025).

    Bodies: 4-connected, >= 3 voxels, >= 3 actuators; 1,305,840 in the 3x3 box. Rerunning the
    same command skips finished chunks and resumes the others, also after kill -9.

    Example: tvox landscape --size 3 --sample 200 --seeds 1
    """
    from ..evo.landscape import LandscapePlan, champion_body_ids, parse_shard, run_landscape, run_shards_on_ray
    from ..evo.storage import LandscapeDir
    from ..evo.settings import canonical_env
    from .progress import graceful_interrupt

    env = canonical_env(env)  # Walker-v0 -> walker: one world, the paper's R
    try:
        bodies, outside = champion_body_ids(sources, size) if sources else (None, [])
        if outside:
            click.echo(f"left out {len(outside)} champion bodies with fewer than 3 voxels or actuators "
                       f"(not landscape bodies): ids {', '.join(map(str, outside))}", err=True)
        bodies = tuple(bodies) if bodies is not None else None
        plan = LandscapePlan(env=env, size=size, controller=controller, generations=generations,
                             population=population, steps=steps, sample=sample, seed=seed, chunk_size=chunk_size,
                             precision=precision, bodies=bodies)
        part = parse_shard(shard) if shard is not None else (1, 1)
        if ray_address is not None and shard is not None:
            raise ValueError("give either --shard (this process runs one shard) or --ray-address with --shards")
        if shards is not None and ray_address is None:
            raise ValueError("--shards runs shards on Ray: give --ray-address too (or run each --shard K/N yourself)")
        LandscapeDir(out).open(plan.comparable())
        n_bodies = len(plan.body_ids())
    except ValueError as exc:
        fail(exc)
    which = "champions" if sources else ("all valid" if sample is None else f"sample of {sample}, seed {seed}")
    click.echo(f"{n_bodies:,} bodies ({which}) "
               f"of {size}x{size} in {env}, {generations} generations each, chunks of {chunk_size}", err=True)
    if ray_address is not None:
        summaries = run_shards_on_ray(plan, out, shards or 1, ray_address=ray_address, arch=arch,
                                      checkpoint_every=checkpoint_every, use_gpu=arch == "cuda",
                                      worker_setup=env_module_worker_setup([env]))
        summary = summaries[-1]
    else:
        summary, stop = _run_with_progress(plan, out, part, arch, checkpoint_every, run_landscape, graceful_interrupt)
        if summary["stopped"]:
            click.echo("stopped; the running chunk is checkpointed. Rerun the same command to resume.", err=True)
            code = getattr(stop, "exit_code", 0)
            if code:
                sys.exit(code)
            return
    click.echo(f"{summary['chunks_finished']} of {summary['chunks_total']} chunks finished in {out}")
    if not summary["complete"]:
        click.echo("landscape.parquet and the figures come once every shard's chunks are finished "
                   "(rerun without --shard to run what is missing).")
        return
    click.echo(f"wrote {LandscapeDir(out).path / LandscapeDir.MERGED}")
    if figures:
        from ..analysis.landscape import make_landscape_figures

        made = make_landscape_figures(out)
        best = made["table"].sort_values("rank").iloc[0]
        click.echo(f"best body {best['body']} (id {best['body_id']}): fitness {best['final_fitness']:.4f}; "
                   f"median {made['table']['final_fitness'].median():.4f}")
        for path in made["files"]:
            click.echo(f"wrote {path}")


def _run_with_progress(plan, out, part, arch, checkpoint_every, run_landscape, graceful_interrupt):
    """run_landscape with a progress line in bodies (a running chunk counts by its generations)."""
    from .progress import ProgressLine

    bar = ProgressLine(f"landscape {part[0]}/{part[1]}", "bodies")

    def update(p):
        rate = (p.bodies_done - p.bodies_skipped) / max(p.elapsed, 1e-9)
        bar.update(round(p.bodies_done, 1), f"chunk {p.chunk} gen {p.generation}/{p.generations}, "
                   f"{rate:.3g} bodies/s, {p.evaluations_per_second:.0f} evals/s", total=p.bodies_total)

    try:
        with graceful_interrupt() as stop:
            summary = run_landscape(plan, out, shard=part, arch=arch, checkpoint_every=checkpoint_every,
                                    progress=update, should_stop=stop)
    except ValueError as exc:
        bar.close()
        fail(exc)
    bar.close()
    return summary, stop
