"""Co-design at a small budget on Walker-v0: EvoGym's own GA with its PPO inner loop
(``examples/run_ga.py``, run unchanged in the EvoGym 2.0.0 venv) against
``tvox evolve --algorithm ga --controller ppo`` at the same budget (issue 22, item 5).

Usage (from the repository root, with the project's Python; OMP_NUM_THREADS=1 is set for both
sides here)::

    python bench/codesign_ga.py                       # every part, then the table
    python bench/codesign_ga.py --parts tvox,table    # one side (results cached per part)
    python bench/codesign_ga.py --parts table         # the table from the cache

Budget (both sides): 5x5 bodies, population P, M bodies trained in all (EvoGym's
``--max-evaluations``; tvox's GA runs the G generations whose EvoGym survival schedule spends
exactly M: P = 4, M = 10 -> G = 3, children 2, 2, 2), T PPO timesteps per body (SB3 rounds up to
whole 128-step rollouts, tvox to whole 16 x 128-step rollouts: T = 8192 is both), one evaluation
episode at the end of each body's training (EvoGym: ``--eval-interval`` above T, so only its
callback's end-of-training evaluation runs; tvox: its eval interval, 1e5, is above T too).

Parts
  * ``evogym``: a temporary copy of ``../shared/anchors/evogym-examples`` (code unchanged), run as
    ``python run_ga.py --exp-name codesign --env-name Walker-v0 --pop-size P --max-evaluations M
    --num-cores 1 --total-timesteps T --eval-interval 10T --n-evals 1 --n-eval-envs 1
    --verbose-ppo 0`` in ``--venv`` (child process, ``--timeout``). One core: ``--num-cores 1``
    trains one body at a time (``utils/mp_group``), one process each. Its best reward: the
    highest fitness in its ``generation_*/output.txt`` (run_ppo's best evaluation, EvoGym's
    callback, i.e. the *stochastic* policy); after the timed run, that robot's saved controller
    is evaluated once more with ``deterministic_policy=True`` (not timed).
  * ``tvox``: ``tvox evolve --env Walker-v0 --size 5 --controller ppo --algorithm ga
    --population P --generations G --seeds 1 --ppo-timesteps T --arch cpu`` in a fresh process,
    Taichi on one thread (``TVOX_CPU_THREADS=1``) with a fresh offline cache (the kernels
    compile inside the timed run). Best reward: champion.json's fitness (the deterministic
    policy's evaluation, EvoGym's documented protocol).
  * ``tvox-evogym-preset``: the same with ``--ppo-preset evogym`` (EvoGym's PPO settings: one env
    per body, minibatch 4, lr 2.5e-4), so the PPO settings match EvoGym's exactly.

Wall time is each child's whole life; CPU seconds are its user + system time and its
descendants' (resource.RUSAGE_CHILDREN). Each part's JSON (with ``uptime`` before and after)
goes to ``--cache`` (default ``bench/out/codesign_ga/``) and is reused unless ``--force``.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
EXAMPLES = ROOT.parent / "shared" / "anchors" / "evogym-examples"
DEFAULT_VENV = Path(os.environ.get("TVOX_EVOGYM_VENV", "/work/evogym_venv"))
PARTS = ("evogym", "tvox", "tvox-evogym-preset")
if str(ROOT) not in sys.path:  # `python bench/codesign_ga.py` puts bench/ first, not the repository
    sys.path.insert(1, str(ROOT))
ENV_ID = "Walker-v0"
SIZE = 5


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def one_thread_env(**extra) -> dict:
    env = dict(os.environ)
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", **extra)
    return env


def run_child(cmd, timeout: float, env: dict, cwd=None):
    """(completed process, wall s, CPU s of the child and its descendants)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd,
                          stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return proc, wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def ga_generations(population: int, max_evaluations: int) -> int:
    """tvox's G whose GA schedule (EvoGym's survival rule) spends exactly `max_evaluations`."""
    from taichi_vox.evo.strategies.ga import children_per_generation, schedule

    generations = len(children_per_generation(population, max_evaluations))
    if schedule(population, generations) != max_evaluations:
        raise SystemExit(f"no tvox GA generation count spends exactly {max_evaluations} evaluations at "
                         f"population {population} (G={generations} spends {schedule(population, generations)})")
    return generations


# --------------------------------------------------------------------------- EvoGym side
REEVAL_CHILD = r"""
import json, os, sys
import numpy as np
examples, structure, controller = sys.argv[1], sys.argv[2], sys.argv[3]
sys.path.insert(0, examples)
os.chdir(examples)
import evogym.envs  # registers the tasks, as the examples do
from stable_baselines3 import PPO
from ppo.eval import eval_policy
data = np.load(structure)
body, connections = data["arr_0"], data["arr_1"]
model = PPO.load(controller)
det = eval_policy(model, body, "Walker-v0", n_evals=1, n_envs=1, connections=connections, deterministic_policy=True)
print("RESULT " + json.dumps({"eval_return_deterministic": float(np.mean(det)), "body": body.astype(int).tolist()}))
"""


def evogym_rankings(home: Path) -> list[dict]:
    """Every (generation, label, fitness) of run_ga's output.txt files."""
    rows = []
    for gen_dir in sorted(home.glob("generation_*"), key=lambda p: int(p.name.split("_")[1])):
        out = gen_dir / "output.txt"
        if not out.exists():
            continue
        for line in out.read_text().splitlines():
            parts = line.split()
            if len(parts) == 2:
                rows.append({"generation": int(gen_dir.name.split("_")[1]), "label": int(parts[0]),
                             "fitness": float(parts[1])})
    return rows


def run_evogym(venv: Path, population: int, max_evaluations: int, timesteps: int, timeout: float) -> dict:
    with tempfile.TemporaryDirectory(prefix="codesign_ga_evogym_") as tmp:
        copy = Path(tmp) / "examples"
        shutil.copytree(EXAMPLES, copy)
        cmd = [str(venv / "bin" / "python"), "run_ga.py", "--exp-name", "codesign", "--env-name", ENV_ID,
               "--pop-size", str(population), "--max-evaluations", str(max_evaluations), "--num-cores", "1",
               "--total-timesteps", str(timesteps), "--eval-interval", str(10 * timesteps), "--n-evals", "1",
               "--n-eval-envs", "1", "--verbose-ppo", "0"]
        load_before = uptime()
        proc, wall, cpu = run_child(cmd, timeout, one_thread_env(), cwd=copy)
        load_after = uptime()
        home = copy / "saved_data" / "codesign"
        rows = evogym_rankings(home)
        if proc.returncode != 0 or not rows:
            raise RuntimeError(f"run_ga.py failed (rc {proc.returncode}): {proc.stderr.strip().splitlines()[-5:]}")
        # a survivor is listed again in later generations with the same fitness: count distinct robots by
        # the generation that trained it (its structure file holds the body)
        best = max(rows, key=lambda r: r["fitness"])
        first = min((r for r in rows if r["fitness"] == best["fitness"]), key=lambda r: r["generation"])
        gen_dir = home / f"generation_{first['generation']}"
        reeval, _, _ = run_child([str(venv / "bin" / "python"), "-c", REEVAL_CHILD, str(copy),
                                  str(gen_dir / "structure" / f"{first['label']}.npz"),
                                  str(gen_dir / "controller" / f"{first['label']}.zip")], 600, one_thread_env())
        line = next((ln for ln in reeval.stdout.splitlines() if ln.startswith("RESULT ")), None)
        det = json.loads(line[7:]) if line else {"error": reeval.stderr.strip().splitlines()[-3:]}
        trained = re.search(r"Trained exactly (\d+) robots", proc.stdout)
        return {"wall_s": wall, "cpu_s": cpu, "best_reward": best["fitness"], "best_generation": first["generation"],
                "best_label": first["label"], "best_reward_deterministic": det.get("eval_return_deterministic"),
                "best_body": det.get("body"), "generations": 1 + max(r["generation"] for r in rows),
                "evaluations": int(trained.group(1)) if trained else None, "rankings": rows, "rc": proc.returncode, "uptime_before": load_before, "uptime_after": load_after,
                "command": " ".join(cmd[1:])}


# --------------------------------------------------------------------------- taichi_vox side
REEVAL_TVOX = r"""
import json, sys
from pathlib import Path
import numpy as np, torch
from taichi_vox.evo import EvolutionConfig
from taichi_vox.learn.codesign import evaluate_rows
run = Path(sys.argv[1])
c = json.loads((run / "config.json").read_text())
config = EvolutionConfig(env=c["env"], size=c["size"], controller="ppo", generations=c["generations"], seeds=(c["seed"],),
                         population=c["population"], arch="cpu", steps=c["steps"], algorithm=c["algorithm"],
                         ppo_timesteps=c["ppo_timesteps"], ppo_preset=c["ppo_preset"])
bodies = np.load(run / "checkpoint" / "population.npz")["bodies"]
rows = torch.load(run / "checkpoint" / "weights.pt")
champion = json.loads((run / "champion.json").read_text())
out = {"population_deterministic": evaluate_rows(config, bodies, rows).tolist(),
       "population_stochastic": evaluate_rows(config, bodies, rows, deterministic=False).tolist(),
       "champion_deterministic": float(evaluate_rows(config, [np.asarray(champion["body"])],
                                                     torch.load(run / "champion.pt")[None])[0])}
print("RESULT " + json.dumps(out))
"""


def run_tvox(population: int, generations: int, timesteps: int, preset: str, timeout: float) -> dict:
    with tempfile.TemporaryDirectory(prefix="codesign_ga_tvox_") as tmp:
        out = Path(tmp) / "runs"
        args = ["evolve", "--env", ENV_ID, "--size", str(SIZE), "--controller", "ppo", "--algorithm", "ga",
                "--population", str(population), "--generations", str(generations), "--seeds", "1",
                "--ppo-timesteps", str(timesteps), "--arch", "cpu", "--checkpoint-every", "1"]
        if preset != "tvox":
            args += ["--ppo-preset", preset]
        cmd = [sys.executable, "-c", "from taichi_vox.cli import main; main()", *args, "--out", str(out)]
        env = one_thread_env(TVOX_CPU_THREADS="1", TI_OFFLINE_CACHE_FILE_PATH=str(Path(tmp) / "ticache"))
        load_before = uptime()
        proc, wall, cpu = run_child(cmd, timeout, env, cwd=ROOT)
        load_after = uptime()
        champions = list(out.rglob("champion.json"))
        if proc.returncode != 0 or len(champions) != 1:
            raise RuntimeError(f"tvox evolve failed (rc {proc.returncode}): {proc.stderr.strip().splitlines()[-5:]}")
        champion = json.loads(champions[0].read_text())
        # not timed: the final population's stored policies (4 of the 10 trained) evaluated once more,
        # deterministically and with one stochastic episode each (EvoGym's callback's protocol)
        reeval, _, _ = run_child([sys.executable, "-c", REEVAL_TVOX, str(champions[0].parent)], 900,
                                 one_thread_env(TVOX_CPU_THREADS="1"), cwd=ROOT)
        line = next((ln for ln in reeval.stdout.splitlines() if ln.startswith("RESULT ")), None)
        again = json.loads(line[7:]) if line else {"error": reeval.stderr.strip().splitlines()[-3:]}
        import pandas as pd

        history = pd.read_parquet(champions[0].parent / "history.parquet")
        return {"wall_s": wall, "cpu_s": cpu, "best_reward": champion["fitness"],
                "best_generation": champion["generation"], "best_body": champion["body"],
                "evaluations": int(history["evaluations"].iloc[-1]), "generations": int(len(history)),
                "best_per_generation": [float(x) for x in history["best_fitness"]], "rc": proc.returncode,
                "reeval": again,
                "best_reward_stochastic_final_population": max(again.get("population_stochastic", [float("nan")])),
                "uptime_before": load_before, "uptime_after": load_after, "command": "tvox " + " ".join(args)}


# --------------------------------------------------------------------------- table
LABELS = {"evogym": "EvoGym 2.0.0 run_ga.py (SB3 PPO, 1 env/body, num-cores 1)",
          "tvox": "tvox evolve --algorithm ga --controller ppo (tvox preset)",
          "tvox-evogym-preset": "tvox evolve ... --ppo-preset evogym"}


def table(results: dict) -> str:
    lines = ["| side | wall s | CPU s | bodies trained | best reward (its own eval) | best, deterministic policy | "
             "best, stochastic policy | ran at |",
             "|---|---:|---:|---:|---:|---:|---:|---|"]
    for part in PARTS:
        r = results.get(part)
        if r is None:
            continue
        own = "stochastic" if part == "evogym" else "deterministic"
        det = r.get("best_reward_deterministic", r["best_reward"] if part != "evogym" else None)
        n = r.get("evaluations")
        sto = r["best_reward"] if part == "evogym" else r.get("best_reward_stochastic_final_population")
        fmt = lambda x: "n/a" if x is None else f"{x:.4f}"  # noqa: E731
        lines.append(f"| {LABELS[part]} | {r['wall_s']:.0f} | {r['cpu_s']:.0f} | {n} | {r['best_reward']:.4f} ({own}) | "
                     f"{fmt(det)} | {fmt(sto)}{'' if part == 'evogym' else ' (final population)'} | {r['ran_at']} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--parts", default=",".join(PARTS) + ",table")
    ap.add_argument("--population", type=int, default=4)
    ap.add_argument("--max-evaluations", type=int, default=10)
    ap.add_argument("--timesteps", type=int, default=8192)
    ap.add_argument("--venv", type=Path, default=DEFAULT_VENV)
    ap.add_argument("--timeout", type=float, default=1500.0)
    ap.add_argument("--cache", type=Path, default=HERE / "out" / "codesign_ga")
    ap.add_argument("--force", action="store_true")
    args = ap.parse_args(argv)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    unknown = set(parts) - set(PARTS) - {"table"}
    if unknown:
        raise SystemExit(f"unknown parts: {', '.join(sorted(unknown))} (expected {', '.join(PARTS)}, table)")
    generations = ga_generations(args.population, args.max_evaluations)
    args.cache.mkdir(parents=True, exist_ok=True)
    budget = {"population": args.population, "max_evaluations": args.max_evaluations, "generations": generations,
              "timesteps": args.timesteps, "size": SIZE, "env": ENV_ID}
    for part in parts:
        if part == "table":
            continue
        path = args.cache / f"{part}.json"
        if path.exists() and not args.force:
            print(f"{part}: cached ({path})", file=sys.stderr)
            continue
        print(f"{part}: running ({uptime()})", file=sys.stderr)
        if part == "evogym":
            r = run_evogym(args.venv, args.population, args.max_evaluations, args.timesteps, args.timeout)
        else:
            r = run_tvox(args.population, generations, args.timesteps,
                         "evogym" if part == "tvox-evogym-preset" else "tvox", args.timeout)
        r.update(part=part, budget=budget, ran_at=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"))
        path.write_text(json.dumps(r, indent=2) + "\n")
        print(f"{part}: wall {r['wall_s']:.0f} s, CPU {r['cpu_s']:.0f} s, best {r['best_reward']:.4f}", file=sys.stderr)
    if "table" in parts:
        results = {}
        for part in PARTS:
            path = args.cache / f"{part}.json"
            if path.exists():
                results[part] = json.loads(path.read_text())
        print(table(results))


if __name__ == "__main__":
    main()
