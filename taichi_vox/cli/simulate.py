"""`tvox simulate`: an installation check."""
from __future__ import annotations

import click

from .options import arch_option, env_module_option, env_option, fail, steps_option

EXAMPLE_BODIES = (
    [[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]],
    [[1, 3, 2], [4, 0, 3], [3, 1, 4]],
    [[0, 4, 4, 0], [3, 3, 3, 3], [4, 0, 0, 4]],
)


@click.command()
@env_module_option()
@env_option(default="walker", show_default=True)
@steps_option()
@arch_option()
def simulate(env, steps, arch):
    """Score a few example bodies with the fixed controller (a quick installation check).

    Example: tvox simulate --env bridge
    """
    import numpy as np

    from ..evaluation import evaluate

    bodies = [np.array(b) for b in EXAMPLE_BODIES]
    try:
        res = evaluate(bodies, env=env, steps=steps, arch=arch)
    except ValueError as exc:
        fail(exc)
    for i, body in enumerate(bodies):
        click.echo(f"body {i} ({body.shape[0]}x{body.shape[1]}): fitness {res.fitness[i]:.4f}, "
                   f"dx {res.dx[i]:+.4f}, steps {res.steps[i]}, goal {bool(res.reached_goal[i])}, "
                   f"unstable {bool(res.unstable[i])}")
