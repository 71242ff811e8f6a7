"""The paper's workflow from Python: co-optimise bodies with the fixed and the modular
controller (AFPO), retrain fresh modular controllers on every champion body, then draw the
figures. The same steps as `tvox evolve`, `tvox retrain` and `tvox figures` (and, in one
resumable command with the statistics report, `tvox grid`).

    python examples/paper_workflow.py --out runs/example            # W5, 4 seeds, 50 + 25 generations
    python examples/paper_workflow.py --out /tmp/wf --size 4 --seeds 2 --generations 2 \\
        --retrain-generations 1 --steps 20                          # a tiny budget (the test runs this)

Every run directory is resumable: rerunning the same command continues from the checkpoints.
"""
import argparse
from pathlib import Path

from taichi_vox.analysis import make_all_figures
from taichi_vox.evo import EvolutionConfig, default_run_dirs, run_evolution
from taichi_vox.evo.champions import load_champions, retrain_plans


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/example")
    parser.add_argument("--env", default="walker", help="walker, bridge or an EvoGym task id (e.g. Climber-v0)")
    parser.add_argument("--size", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--generations", type=int, default=50)
    parser.add_argument("--retrain-generations", type=int, default=25)
    parser.add_argument("--steps", type=int, default=None, help="env steps per episode (default: the env's)")
    parser.add_argument("--arch", default="cpu")
    args = parser.parse_args()
    out = Path(args.out)
    common = dict(steps=args.steps, arch=args.arch)

    # 1. co-optimisation: all seeds of one controller in lockstep (one kernel call per generation)
    for controller in ("fixed", "modular"):
        config = EvolutionConfig(env=args.env, size=args.size, controller=controller,
                                 generations=args.generations, seeds=tuple(range(1, args.seeds + 1)), **common)
        for result in run_evolution(config, default_run_dirs(out / "coopt", config)):
            print(f"{result.run_dir}: champion fitness {result.champion.fitness:.3f}")

    # 2. the transfer study: each champion body frozen, a fresh modular controller evolved on it
    champions = load_champions([out / "coopt"])
    for config, dirs, bodies in retrain_plans(champions, out / "retrain", args.retrain_generations,
                                              controller="modular", **common):
        for result in run_evolution(config, dirs, bodies=bodies):
            print(f"{result.run_dir}: retrained champion fitness {result.champion.fitness:.3f}")

    # 3. figures (fitness over time, champions with Wilcoxon marks, t-SNE, retrain comparison, ...)
    written = make_all_figures([out / "coopt", out / "retrain"], out / "figures")
    print(f"{len(written['files'])} figures in {out / 'figures'} ({written['n_runs']} runs); "
          f"summary: {written['summary']}")


if __name__ == "__main__":
    main()
