"""Re-record the AFPO reference runs (tests/evo/test_strategies_afpo_reference.py compares against them).

First recorded at commit 339f878, before the strategy interface existed; recorded anew once the kernel's
and the host's floats stopped depending on the CPU (kernels/ieee_math.py, portable_math.py, fast math off),
on an AMD Zen 5 (EPYC, AVX-512), by running (from the repository root)::

    python tests/data/afpo_v0_reference/record.py

which runs these commands in a temporary directory and keeps, per run, the history (less
wall_time) as history.csv and the champion and final population as champion.json + final.npz (the population's weights as a sha256):

    tvox evolve --env walker --size 5 --controller fixed   --seeds 1-2 --generations 4 --steps 40 --arch cpu --out T
    tvox evolve --env walker --size 5 --controller modular --seeds 1-2 --generations 4 --steps 40 --arch cpu --out T
    tvox retrain --from-champions T/walker5-fixed --generations 3 --steps 40 --arch cpu --out T/retrain

Rerun it only to record a deliberate change of AFPO's results (and say so in the commit).
"""
from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TVOX = str(Path(sys.executable).with_name("tvox"))
COMMON = ["--steps", "40", "--arch", "cpu"]
COMMANDS = [
    ["evolve", "--env", "walker", "--size", "5", "--controller", "fixed", "--seeds", "1-2", "--generations", "4"],
    ["evolve", "--env", "walker", "--size", "5", "--controller", "modular", "--seeds", "1-2", "--generations", "4"],
]
RETRAIN = ["retrain", "--generations", "3"]


def weights_sha256(weights) -> str:
    """sha256 of a weight tensor's float64 bytes (the final population's weights are stored as this
    digest only: 16 x 2401 modular weights per run would be 300 kB)."""
    return hashlib.sha256(np.ascontiguousarray(weights.numpy(), dtype=np.float64).tobytes()).hexdigest()


def keep(run_dir: Path, name: str) -> None:
    from taichi_vox.evo import RunDir

    rd = RunDir(run_dir)
    dest = HERE / name
    dest.mkdir(parents=True, exist_ok=True)
    rd.read_history().drop(columns="wall_time").to_csv(dest / "history.csv", index=False, float_format="%.17g")
    ch = rd.read_champion()
    state = rd.load_checkpoint()
    (dest / "champion.json").write_text(json.dumps(
        {"body": ch.body.tolist(), "fitness": float(ch.fitness).hex(), "generation": ch.generation, "id": ch.id,
         "population_weights_sha256": weights_sha256(state.weights)}, indent=1) + "\n")
    np.savez_compressed(dest / "final.npz", champion_weights=ch.weights.numpy(), bodies=state.bodies,
                        fitness=state.fitness, ages=state.ages, ids=state.ids)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for cmd in COMMANDS:
            subprocess.run([TVOX, *cmd, *COMMON, "--out", str(out)], check=True)
        subprocess.run([TVOX, *RETRAIN, "--from-champions", str(out / "walker5-fixed"),
                        *COMMON, "--out", str(out / "retrain")], check=True)
        for exp in ("walker5-fixed", "walker5-modular"):
            for s in (1, 2):
                keep(out / exp / f"seed{s}", f"{exp}/seed{s}")
        for s in (1, 2):
            keep(out / "retrain" / "walker5-fixed-retrain-modular" / f"seed{s}",
                 f"walker5-fixed-retrain-modular/seed{s}")


if __name__ == "__main__":
    main()
