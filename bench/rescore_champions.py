"""Re-score evolved champions in EvoGym 2.0.0 through its own gymnasium envs: evolution must not
have found an artefact of the port.

Run with the project's Python::

    python bench/rescore_champions.py RUNS [RUNS ...] [--venv /work/evogym_venv] [--workers 2]
        [--timeout 600] [--no-cross] [--mean-tol 0.2] [--rho-min 0.9]
        [--out bench/out/rescore_champions.md]

RUNS: run directories, or any folder above them (a ``tvox grid`` directory, a ``tvox evolve
--out``). Every champion found (co-optimisation and retraining runs, on the paper's worlds or on
any task with the fixed or the modular controller) is scored three ways:

* **stored**: the fitness evolution recorded in its champion.json;
* **taichi_vox**: re-evaluated now with ``taichi_vox.evaluate`` (the run's env, controller,
  weights, steps and precision, one batch per env x controller x steps);
* **EvoGym**: ``bench/evogym_champion_oracle.py`` in the venv: ``gymnasium.make(task,
  body=...)``, the same controller semantics (the fixed 0.6 / 1.6 alternation every 5 env steps,
  or the modular MLP evaluated in numpy from EvoGym's robot points every 5 env steps, its time
  input alternating 0, 1), one child process per champion with a timeout; a crash or timeout is
  reported per champion and counts as a failure.

Fitness is what evolution maximised: a task's episode return (sum of rewards, the episode ending
at termination, truncation or the run's steps), or the paper's R on walker / bridge. Unless
``--no-cross``, every modular co-optimisation champion's body is also scored with the fixed
controller (the grid's fixed-on-modular evaluation).

Criteria rows: each (task, controller) over the champions of that controller's runs
(co-optimisation and retraining; their groups -- "modular co-opt", "modular retrained on fixed
bodies", ... -- follow as rows of their own). Such a row PASSes when |mean EvoGym - mean
taichi_vox| <= ``--mean-tol``, Spearman's rho of the two >= ``--rho-min`` (with fewer than 3
champions, or no spread, rho is not checked) and every champion ran in EvoGym. The
cross-evaluated bodies ("fixed on modular bodies") are rows for information: they are not
champions of the controller that scores them.

Chaos reference: every row is also re-evaluated in taichi_vox with gravity x (1 + e) for each e
of ``--perturbations`` (rounding-level: by default +-1e-15 and +-1e-14, some units in the last
place of 110): the range of taichi_vox's mean differences against its own unperturbed scores,
and its smallest rho. A champion is the best of
thousands of evaluations; where a task's dynamics are chaotic, part of its score is a lucky
rounding-level outcome that another rounding (another simulator, or the same one nudged) does
not repeat, and re-scoring regresses towards the mean. A row whose every missed criterion lies
within that reference (a mean difference between 0 and taichi_vox's own perturbed mean
differences, a rho no lower than taichi_vox's own smallest) is marked "FAIL (chaos)": still a
FAIL.

The table goes to stdout and, as markdown, to ``--out``; the per-champion scores (perturbed ones
included) to the .csv next to it. Exit code 0 only when every criteria row passes.
"""
from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# first: parity_tasks puts this checkout's taichi_vox (not whichever one is installed) on sys.path
from parity_tasks import HERE, spearman  # noqa: E402
from evogym_champion_oracle import write_champion_job  # noqa: E402  (numpy only)
from parity_worlds import markdown, print_table, venv_python  # noqa: E402

ORACLE = HERE / "evogym_champion_oracle.py"
DEFAULT_VENV = os.environ.get("TVOX_EVOGYM_VENV", "/work/evogym_venv")


def log(msg: str) -> None:
    print(f"[rescore] {msg}", file=sys.stderr, flush=True)


def group_label(cfg: dict, controller: str) -> str:
    """'fixed co-opt', 'modular retrained on fixed bodies', 'fixed on modular bodies' (cross)."""
    if cfg.get("mode", "coopt") == "retrain":
        label = f"{controller} retrained on {cfg.get('source_controller', '?')} bodies"
        if cfg.get("source_env") and cfg["source_env"] != cfg["env"]:
            label += f" from {cfg['source_env']}"
        return label
    if controller != cfg["controller"]:
        return f"{controller} on {cfg['controller']} bodies"
    return f"{controller} co-opt"


def collect(paths, cross: bool) -> list[dict]:
    """One row per champion (and per cross-evaluated body): what both simulators need."""
    from taichi_vox.envs.worlds import PAPER_WORLDS
    from taichi_vox.evo.champions import find_run_dirs, load_champion
    from taichi_vox.evo.storage import RunDir

    rows = []
    for d in find_run_dirs(paths):
        rec, cfg = load_champion(d), RunDir(d).read_config()
        if rec.controller not in ("fixed", "modular"):
            log(f"skipping {d}: the {rec.controller} controller has no EvoGym-side implementation here")
            continue
        paper = rec.env in PAPER_WORLDS
        task = PAPER_WORLDS[rec.env][0] if paper else rec.env  # 'walker' -> 'Walker-v0'
        base = dict(run_dir=str(d), env=rec.env, task=task, seed=rec.seed, body=np.asarray(rec.body, dtype=np.int64),
                    steps=int(cfg["steps"]), precision=str(cfg.get("precision", "f64")),
                    fitness_kind="paper" if paper else "return")
        w = rec.weights.detach().cpu().double().numpy().reshape(-1)
        rows.append(dict(base, controller=rec.controller, group=group_label(cfg, rec.controller),
                         weights=w, stored=float(rec.fitness), champion=True))
        if cross and rec.mode == "coopt" and rec.controller == "modular":
            rows.append(dict(base, controller="fixed", group=group_label(cfg, "fixed"),
                             weights=np.zeros(0), stored=np.nan, champion=False))
    if not rows:
        raise SystemExit(f"[rescore] no champions of fixed or modular runs under {', '.join(map(str, paths))}")
    return rows


def taichi_vox_scores(rows: list[dict], perturbations: tuple[float, ...]) -> None:
    """rows[i]['taichi_vox']: evaluate() now, one batch per (env, controller, steps, precision);
    rows[i]['perturbed']: the same under gravity x (1 + e) for every e in `perturbations`."""
    import dataclasses

    import torch

    import taichi_vox as tv
    from taichi_vox.physics_config import EVOGYM_PHYSICS

    keys = sorted({(r["env"], r["controller"], r["steps"], r["precision"]) for r in rows})
    for env, controller, steps, precision in keys:
        ix = [i for i, r in enumerate(rows) if (r["env"], r["controller"], r["steps"], r["precision"])
              == (env, controller, steps, precision)]
        kw = dict(env=env, controller=controller, steps=steps, arch="cpu", precision=precision)
        if controller == "modular":
            kw["weights"] = torch.tensor(np.stack([rows[i]["weights"] for i in ix]), dtype=torch.float64)
        bodies = [rows[i]["body"] for i in ix]
        t0 = time.perf_counter()
        res = tv.evaluate(bodies, **kw)
        perturbed = [tv.evaluate(bodies, physics=dataclasses.replace(
            EVOGYM_PHYSICS, gravity=EVOGYM_PHYSICS.gravity * (1.0 + e)), **kw).fitness for e in perturbations]
        for k, i in enumerate(ix):
            rows[i]["taichi_vox"] = float(res.fitness[k])
            rows[i]["perturbed"] = [float(f[k]) for f in perturbed]
        log(f"taichi_vox: {len(ix)} {controller} champions on {env}, {1 + len(perturbations)} evaluations each, "
            f"in {time.perf_counter() - t0:.1f} s")


def run_champion_oracle(py: Path, rows: list[dict], workers: int, timeout: float, tag: str = "rescore") -> dict:
    """EvoGym's RESULT columns (``evogym_champion_oracle``) for rows with task, body, steps,
    controller, weights, fitness_kind and label; one child process per row."""
    with tempfile.TemporaryDirectory(prefix=f"{tag}_") as tmp:
        job, res_path = os.path.join(tmp, "job.npz"), os.path.join(tmp, "evogym.npz")
        write_champion_job(job, rows)
        proc = subprocess.run([str(py), str(ORACLE), job, res_path, "--workers", str(workers), "--timeout",
                               str(timeout), "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        for line in proc.stderr.strip().splitlines():
            print(f"[{tag}] {line}", file=sys.stderr, flush=True)
        if not os.path.exists(res_path):
            raise SystemExit(f"[{tag}] evogym_champion_oracle failed ({proc.returncode}):\n{proc.stderr}")
        with np.load(res_path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}


def evogym_scores(py: Path, rows: list[dict], workers: int, timeout: float) -> float:
    """rows[i]['evogym'] (NaN unless ok), ['evogym_status']; returns EvoGym's wall seconds."""
    log(f"EvoGym: {len(rows)} champions with {workers} worker(s), timeout {timeout:g} s per champion ...")
    res = run_champion_oracle(py, [dict(r, label=f"{r['group']}/seed{r['seed']}") for r in rows], workers, timeout)
    for i, r in enumerate(rows):
        r["evogym"] = float(res["fitness"][i])
        r["evogym_status"] = str(res["status"][i]) + ("" if str(res["status"][i]) == "ok" else f": {res['message'][i]}")
        r["evogym_steps"] = int(res["steps_done"][i])
    return float(res["wall_s"])


def summarise(name: str, sel: list[dict], mean_tol: float | None, rho_min: float | None) -> tuple[list[str], bool]:
    """One table row; with criteria (`mean_tol`), the verdict: PASS, FAIL, or "FAIL (chaos)" when
    EvoGym's mean difference lies within the mean differences taichi_vox shows against itself
    under its rounding-level perturbations (gravity x (1 + e)) and so does its rho."""
    tv = np.array([r["taichi_vox"] for r in sel])
    ev = np.array([r["evogym"] for r in sel])
    ok = np.isfinite(ev)
    diff = float(ev[ok].mean() - tv[ok].mean()) if ok.any() else np.nan
    rho = spearman(tv[ok], ev[ok]) if ok.sum() >= 3 else np.nan
    stored = np.array([r["stored"] for r in sel])
    has = np.isfinite(stored)
    stored_err = float(np.abs(stored[has] - tv[has]).max()) if has.any() else np.nan
    pert = np.array([r["perturbed"] for r in sel])  # (n, K)
    self_diffs = (pert - tv[:, None]).mean(axis=0) if pert.size else np.zeros(0)
    self_rhos = [spearman(tv, pert[:, k]) for k in range(pert.shape[1])] if pert.size and len(tv) >= 3 else []
    verdict, passed = "", True
    if mean_tol is not None:
        rho_ok = np.isnan(rho) or rho >= rho_min
        passed = bool(ok.all()) and abs(diff) <= mean_tol and rho_ok
        # each missed criterion must lie within taichi_vox's own perturbed spread: the mean difference
        # between 0 and its perturbed mean differences, rho no lower than its smallest perturbed rho
        within = abs(diff) <= mean_tol or (bool(self_diffs.size) and min(self_diffs.min(), 0.0) - 1e-12 <= diff
                                           <= max(self_diffs.max(), 0.0) + 1e-12)
        rho_within = rho_ok or (len(self_rhos) > 0 and rho >= np.nanmin(self_rhos) - 1e-12)
        verdict = "PASS" if passed else ("FAIL (chaos)" if ok.all() and within and rho_within else "FAIL")
    spread = f"{self_diffs.min():+.3f} .. {self_diffs.max():+.3f}" if self_diffs.size else "-"
    row = [name, str(len(sel)), f"{tv.mean():.4f}", f"{ev[ok].mean():.4f}" if ok.any() else "-",
           f"{diff:+.4f}", "-" if np.isnan(rho) else f"{rho:.3f}",
           f"{np.abs(ev[ok] - tv[ok]).max():.2e}" if ok.any() else "-", spread,
           f"{np.nanmin(self_rhos):.3f}" if len(self_rhos) and not np.all(np.isnan(self_rhos)) else "-",
           f"{stored_err:.1e}" if has.any() else "-", f"{int((~ok).sum())}", verdict]
    return row, passed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run directories or folders above them")
    ap.add_argument("--venv", type=Path, default=Path(DEFAULT_VENV), help="venv with evogym==2.0.0")
    ap.add_argument("--workers", type=int, default=2, help="EvoGym child processes at a time (default 2)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per EvoGym rollout (default 600)")
    ap.add_argument("--no-cross", action="store_true", help="skip the fixed controller on modular champion bodies")
    ap.add_argument("--mean-tol", type=float, default=0.2, help="largest |mean difference| per task x controller")
    ap.add_argument("--rho-min", type=float, default=0.9, help="smallest Spearman rho per task x controller")
    ap.add_argument("--perturbations", default="1e-15,-1e-15,1e-14,-1e-14",
                    help="relative gravity perturbations of taichi_vox's own chaos reference ('' for none)")
    ap.add_argument("--out", type=Path, default=HERE / "out" / "rescore_champions.md")
    args = ap.parse_args(argv)

    py = venv_python(args.venv)
    t0 = time.perf_counter()
    rows = collect(args.runs, cross=not args.no_cross)
    log(f"{len(rows)} champions from {len({r['run_dir'] for r in rows})} runs")
    perturbations = tuple(float(e) for e in args.perturbations.split(",") if e.strip())
    taichi_vox_scores(rows, perturbations)
    evo_wall = evogym_scores(py, rows, max(1, args.workers), args.timeout)

    header = ["task / group", "n", "mean taichi_vox", "mean EvoGym", "EvoGym - taichi_vox", "Spearman rho",
              "max |diff|", "taichi_vox vs itself perturbed: mean diff", "... min rho", "stored vs now",
              "EvoGym failed", "verdict"]
    table, all_pass = [header], True
    for task in sorted({r["task"] for r in rows}):
        for controller in ("fixed", "modular"):
            own = [r for r in rows if r["task"] == task and r["controller"] == controller and r["champion"]]
            if own:
                row, passed = summarise(f"**{task} / {controller} champions**", own, args.mean_tol, args.rho_min)
                table.append(row)
                all_pass &= passed
                for group in sorted({r["group"] for r in own}):
                    if len({r["group"] for r in own}) > 1:
                        table.append(summarise(f"  {group}", [r for r in own if r["group"] == group], None, None)[0])
            cross = [r for r in rows if r["task"] == task and r["controller"] == controller and not r["champion"]]
            for group in sorted({r["group"] for r in cross}):
                table.append(summarise(f"{task} / {group} (not champions)", [r for r in cross if r["group"] == group],
                                       None, None)[0])
    print_table(table)
    failed = [r for r in rows if r["evogym_status"] != "ok"]
    meta = [f"`python bench/rescore_champions.py {' '.join(str(p) for p in args.runs)}` on {time.strftime('%Y-%m-%d %H:%M')}: "
            f"{len(rows)} champions; EvoGym 2.0.0 through its gymnasium envs ({args.workers} workers, "
            f"{evo_wall:.0f} s); total {time.perf_counter() - t0:.0f} s.",
            f"Criteria per task x controller, over the champions of that controller's runs (co-optimisation and "
            f"retraining): |mean EvoGym - mean taichi_vox| <= {args.mean_tol}, Spearman rho >= {args.rho_min}, every "
            f"champion run in EvoGym. Overall: **{'PASS' if all_pass else 'FAIL'}**.",
            f"Chaos reference: taichi_vox re-evaluated with gravity x (1 + e), e in {list(perturbations)}: the range of "
            "its mean differences against its own unperturbed scores and its smallest rho. A champion is the best of "
            "thousands of evaluations, so where the task is chaotic its score carries a lucky rounding-level part "
            "that no other rounding repeats; 'FAIL (chaos)' marks a miss that lies within that reference."]
    notes = ["taichi_vox: `evaluate` now (the `stored vs now` column: largest |champion.json fitness - now|, "
             "'-' for the cross-evaluated rows, which store none).",
             "Fitness: a task's episode return; on walker / bridge the paper's R."]
    notes += [f"EvoGym did not finish {r['group']} seed {r['seed']} ({r['task']}): {r['evogym_status']}" for r in failed]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(markdown("Champions re-scored in EvoGym 2.0.0", meta, table, notes))
    with open(args.out.with_suffix(".csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["task", "group", "controller", "seed", "run_dir", "steps", "stored", "taichi_vox", "evogym",
                    "evogym_steps", "evogym_status"] + [f"taichi_vox_gravity_{e:+g}" for e in perturbations])
        for r in rows:
            w.writerow([r["task"], r["group"], r["controller"], r["seed"], r["run_dir"], r["steps"], r["stored"],
                        r["taichi_vox"], r["evogym"], r["evogym_steps"], r["evogym_status"]] + r["perturbed"])
    log(f"wrote {args.out} and {args.out.with_suffix('.csv')}")
    print(f"overall: {'PASS' if all_pass else 'FAIL'}")
    return 0 if all_pass else 1


if __name__ == "__main__":
    sys.exit(main())
