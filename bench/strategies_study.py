"""Issue 21's study of search strategies (item 6), resumable, then docs/notes/results-strategies.md.

Part 1: fixed vs modular controllers x {afpo, innovation-protection, map-elites} on W5 (the
paper's walker, 5x5 bodies, fitness R) and on EvoGym's Climber-v0 task (5x5, episode return;
in this package Walker-v0 is scored by the paper's R, i.e. it is W5, so another task is used):
does protection or an archive remove the modular controller's disadvantage in final champion
fitness, or its loss of morphological diversity over time?

Part 2: a sample of the controller-only landscape of 3x3 walker bodies (`tvox landscape`), and
co-optimisation runs on 3x3 bodies (the same world and the landscape's controller, 'global')
with each strategy (afpo, innovation-protection, map-elites, ga). The champions' bodies go
through the same controller-only protocol (`tvox landscape --from-champions`); the report gives
each champion body's percentile in the landscape sample's distribution (Mertan & Cheney 2025).

Every run is a `tvox` command in a child process (seeds in lockstep: one kernel call per
generation for all seeds of a group). A finished job leaves OUT/jobs/NAME.done.json (its
command, wall and CPU seconds summed over attempts); rerunning the same command skips it, and
an unfinished one resumes from its checkpoints (`tvox evolve` and `tvox landscape` resume
themselves). SIGINT/SIGTERM are passed on to the running child, which checkpoints and exits.

    python bench/strategies_study.py run      # the runs, then the report (default budget below)
    python bench/strategies_study.py report   # the document and figures from what has run
    python bench/strategies_study.py measure  # a tiny run of every job: seconds per generation

Outputs of the runs go to --out (default bench/out/strategies, git-ignored); the document to
docs/notes/results-strategies.md and PNG figures to figures/strategies/.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ALGORITHMS_P1 = ("afpo", "innovation-protection", "map-elites")
ALGORITHMS_P2 = ("afpo", "innovation-protection", "map-elites", "ga")
WORLDS_P1 = (("walker", "W5"), ("Climber-v0", "Climber-v0:5"))
CONTROLLERS_P1 = ("fixed", "modular")
P2_ENV, P2_SIZE, P2_CONTROLLER = "walker", 3, "global"
LANDSCAPE_CHUNK = 16  # bodies in lockstep per landscape chunk (17 x 16 robots a kernel call)


@dataclass(frozen=True)
class Budget:
    p1_seeds: int = 5
    p1_generations: int = 20
    p2_seeds: int = 5
    p2_generations: int = 25
    landscape_sample: int = 64
    landscape_generations: int = 10
    landscape_seed: int = 0
    population: int = 16
    checkpoint_every: int = 5


@dataclass(frozen=True)
class Job:
    name: str
    part: str  # 'part1' or 'part2'
    args: tuple[str, ...]  # tvox arguments

    def command(self) -> str:
        return "tvox " + " ".join(shlex.quote(a) for a in self.args)


def experiment_dir(env: str, size: int, controller: str, algorithm: str) -> str:
    """The directory name `tvox evolve` gives a group (see its --out help)."""
    base = f"{env}{size}-{controller}" if env in ("walker", "bridge") else f"{env}-{size}-{controller}"
    return base if algorithm == "afpo" else f"{base}-{algorithm}"


def jobs(b: Budget, out: Path) -> list[Job]:
    """Every job of the study, in the order they run."""
    common = ["--population", str(b.population), "--arch", "cpu", "--checkpoint-every", str(b.checkpoint_every)]
    js = []
    for env, _ in WORLDS_P1:
        for algorithm in ALGORITHMS_P1:
            for controller in CONTROLLERS_P1:
                js.append(Job(f"p1-{experiment_dir(env, 5, controller, algorithm)}", "part1",
                              ("evolve", "--env", env, "--size", "5", "--controller", controller,
                               "--algorithm", algorithm, "--seeds", f"1-{b.p1_seeds}",
                               "--generations", str(b.p1_generations), "--out", str(out / "part1"), *common)))
    for algorithm in ALGORITHMS_P2:
        js.append(Job(f"p2-{experiment_dir(P2_ENV, P2_SIZE, P2_CONTROLLER, algorithm)}", "part2",
                      ("evolve", "--env", P2_ENV, "--size", str(P2_SIZE), "--controller", P2_CONTROLLER,
                       "--algorithm", algorithm, "--seeds", f"1-{b.p2_seeds}",
                       "--generations", str(b.p2_generations), "--out", str(out / "part2" / "coopt"), *common)))
    land = ["--env", P2_ENV, "--size", str(P2_SIZE), "--controller", P2_CONTROLLER,
            "--generations", str(b.landscape_generations), "--population", str(b.population), "--arch", "cpu",
            "--checkpoint-every", str(b.checkpoint_every), "--chunk-size", str(LANDSCAPE_CHUNK), "--no-figures"]
    # the champions first, then the sample in chunks: a sample cut short still leaves its finished chunks
    js.append(Job("p2-champions", "part2",
                  ("landscape", *land, "--from-champions", str(out / "part2" / "coopt"),
                   "--out", str(out / "part2" / "champions"))))
    js.append(Job("p2-landscape", "part2",
                  ("landscape", *land, "--sample", str(b.landscape_sample), "--seeds", str(b.landscape_seed),
                   "--out", str(out / "part2" / "landscape"))))
    return js


# ---------------------------------------------------------------- running

def child_env() -> dict:
    env = dict(os.environ)
    env.setdefault("TVOX_CPU_THREADS", "1")
    env.setdefault("OMP_NUM_THREADS", "1")
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


TVOX = [sys.executable, "-c", "import sys; from taichi_vox.cli import main; sys.argv[0] = 'tvox'; sys.exit(main())"]
_child: subprocess.Popen | None = None


def _forward(signum, frame):
    if _child is not None and _child.poll() is None:
        _child.send_signal(signal.SIGTERM)  # tvox checkpoints after the current generation and exits
    else:
        raise SystemExit(128 + signum)


def run_job(job: Job, out: Path) -> dict:
    """Run `job` unless it finished before (same command); return its done record."""
    global _child
    jobs_dir = out / "jobs"
    jobs_dir.mkdir(parents=True, exist_ok=True)
    done, attempts = jobs_dir / f"{job.name}.done.json", jobs_dir / f"{job.name}.attempts.jsonl"
    if done.exists():
        rec = json.loads(done.read_text())
        if rec["command"] == job.command():
            print(f"[skip] {job.name}: done ({rec['wall_s']:.0f} s wall, {rec['cpu_s']:.0f} s CPU)", flush=True)
            return rec
        raise SystemExit(f"{job.name} finished with another command ({rec['command']}); use another --out")
    print(f"[run ] {job.name}: {job.command()}", flush=True)
    log = open(jobs_dir / f"{job.name}.log", "ab")
    t0 = time.time()
    _child = subprocess.Popen([*TVOX, *job.args], cwd=ROOT, env=child_env(), stdout=log, stderr=subprocess.STDOUT)
    _, status, usage = os.wait4(_child.pid, 0)
    _child.returncode = os.waitstatus_to_exitcode(status)
    wall, cpu = time.time() - t0, usage.ru_utime + usage.ru_stime
    rc, _child = _child.returncode, None
    log.close()
    with open(attempts, "a") as f:
        f.write(json.dumps({"command": job.command(), "start": t0, "wall_s": wall, "cpu_s": cpu, "rc": rc}) + "\n")
    if rc != 0:
        raise SystemExit(f"{job.name} exited with status {rc} after {wall:.0f} s (log: {jobs_dir / (job.name + '.log')})")
    tries = [json.loads(line) for line in attempts.read_text().splitlines() if line.strip()]
    tries = [t for t in tries if t["command"] == job.command()]
    rec = {"name": job.name, "part": job.part, "command": job.command(), "attempts": len(tries),
           "wall_s": sum(t["wall_s"] for t in tries), "cpu_s": sum(t["cpu_s"] for t in tries),
           "finished": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}
    done.write_text(json.dumps(rec, indent=1))
    print(f"[done] {job.name}: {wall:.0f} s wall, {cpu:.0f} s CPU", flush=True)
    return rec


def run_all(b: Budget, out: Path, parts) -> None:
    out.mkdir(parents=True, exist_ok=True)
    budget_file = out / "budget.json"
    if budget_file.exists() and json.loads(budget_file.read_text()) != asdict(b):
        raise SystemExit(f"{out} holds a study of another budget ({budget_file}); use another --out")
    budget_file.write_text(json.dumps(asdict(b), indent=1))
    signal.signal(signal.SIGTERM, _forward)
    signal.signal(signal.SIGINT, _forward)
    for job in jobs(b, out):
        if job.part in parts:
            run_job(job, out)


def measure(out: Path) -> None:
    """Every job at a tiny budget (2 seeds, 3 generations, 16 landscape bodies); prints the seconds
    per generation and seed of each (from the histories' wall_time, generation 0 apart)."""
    import numpy as np
    import pandas as pd

    b = Budget(p1_seeds=2, p1_generations=3, p2_seeds=2, p2_generations=3, landscape_sample=16,
               landscape_generations=3, checkpoint_every=50)
    run_all(b, out, ("part1", "part2"))
    for job in jobs(b, out):
        rec = json.loads((out / "jobs" / f"{job.name}.done.json").read_text())
        if job.args[0] == "evolve":
            d = out / ("part1" if job.part == "part1" else "part2/coopt") / job.name[3:]
            h = pd.read_parquet(d / "seed1" / "history.parquet")
            per_gen = float(np.median(np.diff(h["wall_time"].to_numpy()))) / 2
            print(f"{job.name:45s} {per_gen:6.2f} s/generation/seed, gen 0 at {h['wall_time'].iloc[0]:5.1f} s; "
                  f"job {rec['wall_s']:.0f} s wall {rec['cpu_s']:.0f} s CPU")
        else:
            print(f"{job.name:45s} job {rec['wall_s']:.0f} s wall {rec['cpu_s']:.0f} s CPU")


# ---------------------------------------------------------------- report

ALGO_COLORS = {"afpo": "#2F6DB5", "innovation-protection": "#D9822B", "map-elites": "#3B9A57", "ga": "#8E44AD"}
CTRL_STYLES = {"fixed": "-", "modular": "--", "global": "-"}
MAX_PNG = 300_000


def _fmt(x, d=2) -> str:
    import math
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{d}f}"


def _pfmt(p) -> str:
    import math
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "–"
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def _mwu(a, b) -> float:
    """Two-sided Mann-Whitney U P-value (scipy's exact method for small samples without ties)."""
    import numpy as np
    from scipy.stats import mannwhitneyu
    a, b = np.asarray(a, float), np.asarray(b, float)
    a, b = a[~np.isnan(a)], b[~np.isnan(b)]
    if len(a) == 0 or len(b) == 0:
        return float("nan")
    return float(mannwhitneyu(a, b, alternative="two-sided").pvalue)


def _tag(runs):
    """runs with 'controller' and 'algorithm' columns from their group label."""
    from taichi_vox.analysis.figures import algorithm_group
    r = runs.copy()
    ca = [algorithm_group(g) or (g, "afpo") for g in r["group"]]
    r["controller"], r["algorithm"] = [c for c, _ in ca], [a for _, a in ca]
    return r


def _load(path: Path):
    from taichi_vox.analysis.runs import load_runs
    if not path.exists():
        return None
    data = load_runs([path])
    if not len(data):
        return None
    data.runs = _tag(data.runs[data.runs["mode"] == "coopt"]).reset_index(drop=True)
    keep = set(data.runs["run"])
    data.history = data.history[data.history["run"].isin(keep)].merge(
        data.runs[["run", "algorithm"]], on="run", how="left").reset_index(drop=True)
    return data


def _save_png(fig, path: Path) -> Path:
    """PNG under MAX_PNG bytes (dpi lowered until it fits)."""
    import matplotlib.pyplot as plt
    path.parent.mkdir(parents=True, exist_ok=True)
    for dpi in (110, 90, 72, 60):
        fig.savefig(path, dpi=dpi, bbox_inches="tight", facecolor="white")
        if path.stat().st_size < MAX_PNG:
            break
    plt.close(fig)
    return path


def _curves(history, value):
    from taichi_vox.analysis import stats as S
    return S.mean_curves(history, by=("setting", "controller", "algorithm"), n_boot=500, seed=0, value=value)


def fig_curves(data, metrics: dict, path: Path, title: str) -> Path:
    """Rows: settings; columns: metrics; a line per controller x algorithm (mean over seeds, 95 %
    bootstrap band)."""
    import matplotlib.pyplot as plt
    from taichi_vox.analysis.runs import order_settings
    from taichi_vox.evo.settings import setting_label
    h = data.history
    settings = order_settings(h["setting"].unique())
    if len(metrics) == 1:  # one metric: the settings side by side
        fig, row = plt.subplots(1, len(settings), figsize=(5.0 * len(settings), 3.4), squeeze=False)
        axes = [[row[0][i]] for i in range(len(settings))]
    else:
        fig, axes = plt.subplots(len(settings), len(metrics), figsize=(3.6 * len(metrics), 2.9 * len(settings)),
                                 squeeze=False)
    for j, (metric, label) in enumerate(metrics.items()):
        c = _curves(h, metric)
        for i, setting in enumerate(settings):
            ax = axes[i][j]
            cs = c[c["setting"] == setting]
            for (ctrl, alg), g in cs.groupby(["controller", "algorithm"], sort=True):
                col = ALGO_COLORS.get(alg, "k")
                ax.fill_between(g["generation"], g["low"], g["high"], color=col, alpha=0.12, lw=0)
                ax.plot(g["generation"], g["mean"], color=col, ls=CTRL_STYLES.get(ctrl, "-"), lw=1.4,
                        label=f"{ctrl} / {alg}")
            ax.set_ylabel(label, fontsize=8)
            ax.grid(alpha=0.3)
            if i == len(settings) - 1 or len(metrics) == 1:
                ax.set_xlabel("generation")
            if j == 0:
                ax.set_title(setting_label(setting), fontsize=9, loc="left")
                ax.legend(fontsize=6.5, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save_png(fig, path)


def fig_final(data, path: Path, title: str) -> Path:
    """Final champion fitness per run: a box and the seeds per controller x algorithm, a panel per setting."""
    import matplotlib.pyplot as plt
    import numpy as np
    from taichi_vox.analysis.runs import order_settings
    from taichi_vox.evo.settings import setting_label
    r = data.runs
    settings = order_settings(r["setting"].unique())
    fig, axes = plt.subplots(1, len(settings), figsize=(5.2 * len(settings), 3.4), squeeze=False)
    for ax, setting in zip(axes[0], settings):
        rs = r[r["setting"] == setting]
        keys = [(c, a) for a in ALGO_COLORS for c in CTRL_STYLES if ((rs["controller"] == c) & (rs["algorithm"] == a)).any()]
        vals = [rs.loc[(rs["controller"] == c) & (rs["algorithm"] == a), "final_fitness"].to_numpy() for c, a in keys]
        ax.boxplot(vals, positions=range(len(keys)), widths=0.55, showfliers=False, medianprops={"color": "k"})
        rng = np.random.default_rng(0)
        for k, ((c, a), v) in enumerate(zip(keys, vals)):
            ax.scatter(k + rng.uniform(-0.12, 0.12, len(v)), v, s=14, color=ALGO_COLORS[a],
                       marker="o" if c != "modular" else "^", zorder=3)
        ax.set_xticks(range(len(keys)))
        ax.set_xticklabels([f"{c}\n{a.replace('innovation-protection', 'innov.-prot.')}" for c, a in keys], fontsize=7)
        ax.set_ylabel("final best fitness")
        ax.set_title(setting_label(setting), fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save_png(fig, path)


def fig_archives(data, path: Path) -> Path | None:
    """The package's archive heat map (analysis.figures.fig_archive_heatmap), as a small PNG."""
    import tempfile
    from PIL import Image
    from taichi_vox.analysis.figures import fig_archive_heatmap
    with tempfile.TemporaryDirectory() as tmp:
        fig_archive_heatmap(data, tmp)
        img = Image.open(Path(tmp) / "archive_heatmap.png").convert("RGB")
        path.parent.mkdir(parents=True, exist_ok=True)
        scale = 1.0
        while True:
            im = img if scale == 1.0 else img.resize((int(img.width * scale), int(img.height * scale)), Image.LANCZOS)
            im.save(path, optimize=True)
            if path.stat().st_size < MAX_PNG or scale < 0.3:
                break
            scale *= 0.8
    return path


def part1_tables(data) -> dict:
    """Final fitness, fixed-vs-modular tests, diversity, archive columns of Part 1 (or Part 2)."""
    import numpy as np
    import pandas as pd
    from taichi_vox.analysis import stats as S
    from taichi_vox.analysis.runs import order_settings
    r, h = data.runs, data.history
    rank = {st: k for k, st in enumerate(order_settings(r["setting"].unique()))}
    alg_rank = {a: k for k, a in enumerate(ALGO_COLORS)}
    r = r.assign(_s=r["setting"].map(rank), _a=r["algorithm"].map(alg_rank)).sort_values(
        ["_s", "_a", "controller", "seed"], kind="stable").drop(columns=["_s", "_a"])
    last = h.sort_values("generation").groupby("run").tail(1).set_index("run")
    first = h.sort_values("generation").groupby("run").head(1).set_index("run")
    col = S.diversity_collapse(h, "mean_hamming", 0.5).set_index("run")
    rows = []
    for (setting, ctrl, alg), g in r.groupby(["setting", "controller", "algorithm"], sort=False):
        f = g["final_fitness"].to_numpy(float)
        runs = g["run"].to_numpy()
        lg, fg = last.loc[runs], first.loc[runs]
        row = {"setting": setting, "controller": ctrl, "algorithm": alg, "n": len(f),
               "median": float(np.median(f)), "q25": float(np.quantile(f, 0.25)), "q75": float(np.quantile(f, 0.75)),
               "mean": float(np.mean(f)), "generations": int(lg["generation"].max()),
               "episodes": float(lg["evaluations"].median()),
               "hamming_0": float(fg["mean_hamming"].mean()), "hamming_last": float(lg["mean_hamming"].mean()),
               "distinct_0": float(fg["distinct_bodies"].mean()), "distinct_last": float(lg["distinct_bodies"].mean()),
               "entropy_last": float(lg["material_entropy"].mean()),
               "collapsed": int(col.loc[col.index.intersection(runs), "collapse_generation"].notna().sum()),
               "collapse_median": float(col.loc[col.index.intersection(runs), "collapse_generation"].median())}
        for c in ("archive_coverage", "qd_score"):
            row[c] = float(lg[c].median()) if c in lg and lg[c].notna().any() else np.nan
        rows.append(row)
    table = pd.DataFrame(rows)
    tests = []
    for (setting, alg), g in r.groupby(["setting", "algorithm"], sort=False):
        fx, md = g[g["controller"] == "fixed"], g[g["controller"] == "modular"]
        if fx.empty or md.empty:
            continue
        def per(frame, column):
            return last.loc[frame["run"], column].to_numpy(float)
        def crank(frame):
            return col.loc[col.index.intersection(frame["run"]), "collapse_rank_value"].to_numpy(float)
        t = {"setting": setting, "algorithm": alg,
             "fixed_median": float(fx["final_fitness"].median()), "modular_median": float(md["final_fitness"].median()),
             "p_ranksum": S.ranksum_test(fx["final_fitness"], md["final_fitness"])[1],
             "p_mwu": _mwu(fx["final_fitness"], md["final_fitness"]),
             "hamming_fixed": float(np.mean(per(fx, "mean_hamming"))), "hamming_modular": float(np.mean(per(md, "mean_hamming"))),
             "p_hamming": _mwu(per(fx, "mean_hamming"), per(md, "mean_hamming")),
             "p_collapse": _mwu(crank(fx), crank(md))}
        for c in ("archive_coverage", "qd_score"):
            if c in last.columns and last.loc[fx["run"], c].notna().any():
                t[f"{c}_fixed"], t[f"{c}_modular"] = float(np.median(per(fx, c))), float(np.median(per(md, c)))
                t[f"p_{c}"] = _mwu(per(fx, c), per(md, c))
        tests.append(t)
    vs = []
    for (setting, ctrl), g in r.groupby(["setting", "controller"], sort=False):
        base = g.loc[g["algorithm"] == "afpo", "final_fitness"]
        for alg in [a for a in ALGO_COLORS if a != "afpo" and (g["algorithm"] == a).any()]:
            x = g.loc[g["algorithm"] == alg, "final_fitness"]
            hx = last.loc[g.loc[g["algorithm"] == alg, "run"], "mean_hamming"].to_numpy(float)
            hb = last.loc[g.loc[g["algorithm"] == "afpo", "run"], "mean_hamming"].to_numpy(float)
            vs.append({"setting": setting, "controller": ctrl, "algorithm": alg, "median": float(x.median()),
                       "afpo_median": float(base.median()) if len(base) else np.nan, "p_mwu": _mwu(x, base),
                       "hamming": float(np.mean(hx)), "afpo_hamming": float(np.mean(hb)) if len(hb) else np.nan,
                       "p_hamming": _mwu(hx, hb)})
    return {"table": table, "tests": pd.DataFrame(tests), "vs_afpo": pd.DataFrame(vs)}


def part2_ranks(out: Path, coopt) -> dict | None:
    """Each Part 2 champion body's controller-only fitness and its percentile in the landscape sample."""
    import numpy as np
    import pandas as pd
    from taichi_vox.analysis.landscape import landscape_percentile, landscape_rank, landscape_table
    from taichi_vox.evo.landscape import body_ids, valid_mask
    from taichi_vox.evo.storage import LandscapeDir
    land, champ = out / "part2" / "landscape", out / "part2" / "champions"
    if not list((land / "chunks").glob("chunk-*.parquet")):
        return None
    lt = landscape_table(LandscapeDir(land).read(), P2_SIZE)
    res = {"landscape": lt, "complete": (land / "landscape.parquet").exists()}
    if coopt is None or not (champ / "landscape.parquet").exists():
        return res
    ct = landscape_table(LandscapeDir(champ).read(), P2_SIZE).set_index("body_id")
    rows = []
    for _, r in coopt.runs.iterrows():
        body = np.asarray(r["champion_body"], dtype=np.int64)
        bid = int(body_ids(body[None])[0])
        ok = bool(valid_mask(body[None])[0])
        f = float(ct.loc[bid, "final_fitness"]) if ok and bid in ct.index else np.nan
        rows.append({"algorithm": r["algorithm"], "seed": int(r["seed"]), "coopt_fitness": float(r["final_fitness"]),
                     "body_id": bid, "valid": ok, "voxels": int((body != 0).sum()),
                     "actuators": int(np.isin(body, (3, 4)).sum()), "landscape_fitness": f})
    cr = pd.DataFrame(rows)
    ref = lt["final_fitness"].to_numpy()
    cr["percentile"] = landscape_percentile(cr["landscape_fitness"], ref)
    cr["rank"] = np.where(cr["landscape_fitness"].notna(), landscape_rank(cr["landscape_fitness"].fillna(-np.inf), ref), -1)
    res["champions"] = cr.sort_values(["algorithm", "seed"]).reset_index(drop=True)
    return res


def fig_landscape(ranks: dict, path: Path, b: Budget) -> Path:
    import matplotlib.pyplot as plt
    import numpy as np
    lt = ranks["landscape"]
    f = np.sort(lt["final_fitness"].to_numpy())
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.6))
    ax.hist(f, bins=min(40, max(10, int(np.sqrt(len(f)) * 2))), color="#BBBBBB", edgecolor="white", label="landscape sample")
    bx.plot(f, 100 * (np.arange(1, len(f) + 1) - 0.5) / len(f), color="#555555", lw=1.2, label="landscape sample")
    cr = ranks.get("champions")
    if cr is not None:
        ymax = ax.get_ylim()[1]
        valid = cr[cr["valid"]]
        for k, alg in enumerate(a for a in ALGO_COLORS if (valid["algorithm"] == a).any()):
            g = valid[valid["algorithm"] == alg]
            col = ALGO_COLORS.get(alg, "k")
            x = g["landscape_fitness"].to_numpy()
            ax.scatter(x, np.full(len(x), ymax * (0.95 - 0.07 * k)), marker="v", s=30, color=col, label=alg, zorder=3)
            bx.scatter(x, g["percentile"], s=30, color=col, label=alg, zorder=3, edgecolor="k", lw=0.4)
    ax.set_xlabel(f"final best fitness after {b.landscape_generations} generations of controller-only AFPO")
    ax.set_ylabel("bodies")
    ax.legend(fontsize=7, frameon=False)
    bx.set_xlabel("final best fitness (controller-only)")
    bx.set_ylabel("percentile in the landscape sample")
    bx.grid(alpha=0.3)
    bx.legend(fontsize=7, frameon=False, loc="lower right")
    fig.suptitle(f"3x3 walker bodies: {len(f)} sampled bodies (seed {b.landscape_seed}) and the co-optimisation "
                 "champions' bodies, same protocol", fontsize=9)
    fig.tight_layout()
    return _save_png(fig, path)


def fig_champion_bodies(ranks: dict, path: Path) -> Path | None:
    import matplotlib.pyplot as plt
    from taichi_vox.analysis.render import draw_body
    from taichi_vox.evo.landscape import bodies_of
    cr = ranks.get("champions")
    lt = ranks["landscape"]
    if cr is None:
        return None
    algs = list(dict.fromkeys(cr["algorithm"]))
    ncol = max(int(cr.groupby("algorithm").size().max()), 5)
    fig, axes = plt.subplots(len(algs) + 1, ncol, figsize=(1.25 * ncol, 1.45 * (len(algs) + 1)), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    top = lt.sort_values(["rank", "body_id"]).head(ncol)
    for j, (_, t) in enumerate(top.iterrows()):
        draw_body(axes[0][j], bodies_of([t["body_id"]], P2_SIZE)[0])
        axes[0][j].set_title(f"sample #{t['rank']}\n{t['final_fitness']:.2f}", fontsize=6.5)
    for i, alg in enumerate(algs, start=1):
        for j, (_, c) in enumerate(cr[cr["algorithm"] == alg].iterrows()):
            draw_body(axes[i][j], bodies_of([c["body_id"]], P2_SIZE)[0])
            pct = "invalid" if not c["valid"] else f"{c['percentile']:.0f}th pct"
            axes[i][j].set_title(f"{alg[:12]} s{c['seed']}\n{pct}", fontsize=6.5)
    fig.suptitle("top of the landscape sample (row 1) and each run's champion body (rows below)", fontsize=8)
    fig.tight_layout()
    return _save_png(fig, path)


def job_times(out: Path, b: Budget) -> list[dict]:
    recs = []
    for job in jobs(b, out):
        d = out / "jobs" / f"{job.name}.done.json"
        recs.append(json.loads(d.read_text()) if d.exists() else {"name": job.name, "part": job.part,
                                                                   "command": job.command(), "missing": True})
    return recs


def write_study(b: Budget, out: Path, doc: Path, figdir: Path) -> Path:
    import numpy as np
    figdir.mkdir(parents=True, exist_ok=True)
    # the docs site serves the repository's figures/ as docs/figures/ (docs/hooks/figures.py), so a
    # document under docs/ links to them through that path
    site_figdir = ROOT / "docs" / figdir.resolve().relative_to(ROOT) if doc.resolve().is_relative_to(ROOT / "docs") \
        and figdir.resolve().is_relative_to(ROOT / "figures") else figdir
    rel = os.path.relpath(site_figdir, doc.parent)
    times = job_times(out, b)
    p1, p2 = _load(out / "part1"), _load(out / "part2" / "coopt")
    L = []  # the document's lines
    w = L.append
    cmd = "python bench/strategies_study.py run " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in asdict(b).items())
    T = {}
    for part in ("part1", "part2"):
        done = [t for t in times if t["part"] == part and not t.get("missing")]
        T[part] = (sum(t["wall_s"] for t in done), sum(t["cpu_s"] for t in done), len(done),
                   sum(1 for t in times if t["part"] == part))
    figs = {}
    if p1 is not None:
        figs["p1_fit"] = fig_curves(p1, {"best_so_far": "best fitness so far"}, figdir / "part1_fitness_over_time.png",
                                    "Part 1: champion fitness (mean over seeds, 95 % bootstrap band); "
                                    "solid fixed, dashed modular")
        figs["p1_div"] = fig_curves(p1, {"mean_hamming": "mean pairwise Hamming", "distinct_bodies": "distinct bodies",
                                         "material_entropy": "material entropy (bits/cell)"},
                                    figdir / "part1_diversity_over_time.png",
                                    "Part 1: diversity of the kept bodies (AFPO/protection: the 16 survivors; "
                                    "MAP-Elites: the archive's elites)")
        figs["p1_final"] = fig_final(p1, figdir / "part1_final_fitness.png", "Part 1: final champion fitness per seed")
        me = p1.subset(p1.runs["algorithm"] == "map-elites")
        me.runs = p1.runs[p1.runs["algorithm"] == "map-elites"].reset_index(drop=True)
        me.runs["group"] = [f"{c} (map-elites)" for c in me.runs["controller"]]
        if len(me.runs):
            figs["p1_arch"] = fig_archives(me, figdir / "part1_archive_heatmap.png")
    if p2 is not None:
        figs["p2_fit"] = fig_curves(p2, {"best_so_far": "best fitness so far", "mean_hamming": "mean pairwise Hamming"},
                                    figdir / "part2_coopt_fitness_diversity.png",
                                    "Part 2: co-optimisation on 3x3 walker bodies, global controller")
        me = p2.subset(p2.runs["algorithm"] == "map-elites")
        me.runs = p2.runs[p2.runs["algorithm"] == "map-elites"].reset_index(drop=True)
        me.runs["group"] = [f"{c} (map-elites)" for c in me.runs["controller"]]
        if len(me.runs):
            figs["p2_arch"] = fig_archives(me, figdir / "part2_archive_heatmap.png")
    ranks = part2_ranks(out, p2)
    if ranks is not None:
        figs["p2_land"] = fig_landscape(ranks, figdir / "part2_landscape_champions.png", b)
        cb = fig_champion_bodies(ranks, figdir / "part2_champion_bodies.png")
        if cb:
            figs["p2_bodies"] = cb

    def img(key, alt):
        if key in figs:
            w(f"![{alt}]({rel}/{figs[key].name})")
            w("")

    # ------------------------------------------------ header, budget, times
    w("# Search strategies against premature convergence, and the 3×3 morphology landscape (issue 21, item 6)")
    w("")
    w("Generated by `bench/strategies_study.py` from the runs under `bench/out/strategies/` (git-ignored); "
      "rerunning the command below skips finished runs and resumes unfinished ones.")
    w("")
    w("```bash")
    w(cmd)
    w("```")
    w("")
    w("Every run is a `tvox` command in a child process (listed at the end), with `TVOX_CPU_THREADS=1` "
      "and `OMP_NUM_THREADS=1`: **one core of a shared 2-vCPU machine**, on which other people's tests and "
      "benchmarks ran at the same time, so wall time exceeds CPU time and both are noisy (±20 % or worse).")
    w("")
    if b == Budget():  # the summary was written from this budget's results (the runs are seeded: a rerun repeats them)
        w("## Summary")
        w("")
        w(SUMMARY)
        w("")
    w("## Budget")
    w("")
    w("| part | what | seeds | generations | population | episodes |")
    w("|---|---|---|---|---|---|")
    evals1 = b.p1_seeds * (b.population + b.p1_generations * (b.population + 1))
    evals2 = b.p2_seeds * (b.population + b.p2_generations * (b.population + 1))
    evalsl = b.population + b.landscape_generations * (b.population + 1)
    w(f"| 1 | W5 and Climber-v0 (5×5), fixed and modular × afpo, innovation-protection, map-elites: 12 groups "
      f"| {b.p1_seeds} each | {b.p1_generations} | {b.population} | 12 × {evals1:,} |")
    w(f"| 2 | co-optimisation on 3×3 walker bodies, global controller × afpo, innovation-protection, map-elites, ga "
      f"| {b.p2_seeds} each | {b.p2_generations} | {b.population} | 4 × {evals2:,} |")
    w(f"| 2 | landscape sample: {b.landscape_sample} random valid 3×3 walker bodies (seed {b.landscape_seed}), "
      f"controller-only AFPO, global controller | one run per body | {b.landscape_generations} | {b.population} "
      f"| {b.landscape_sample} × {evalsl} |")
    w(f"| 2 | the champions' bodies, same controller-only protocol (`--from-champions`) | one run per body "
      f"| {b.landscape_generations} | {b.population} | ≤ {4 * b.p2_seeds} × {evalsl} |")
    w("")
    w("Episodes: 500 env steps on the walker world, 400 on Climber-v0 (its EvoGym limit), f64 physics, CPU backend. "
      f"The paper ran 10,000 generations; Mertan & Cheney's landscape ran 300 generations per body. These "
      f"budgets are {100 * b.p1_generations / 10000:.1f} % (Part 1), {100 * b.p2_generations / 10000:.2f} % (Part 2 "
      f"co-optimisation) and {100 * (b.landscape_generations + 1) / 300:.1f} % (landscape) of those: the runs are far "
      "from converged, and every conclusion below is about early search.")
    w("")
    w("### Measured time")
    w("")
    w("| part | jobs finished | wall s | CPU s (children) |")
    w("|---|---|---|---|")
    for part in ("part1", "part2"):
        wall, cpu, n, m = T[part]
        w(f"| {part[-1]} | {n}/{m} | {wall:,.0f} | {cpu:,.0f} |")
    w(f"| total | | {T['part1'][0] + T['part2'][0]:,.0f} | {T['part1'][1] + T['part2'][1]:,.0f} |")
    w("")
    load = _load_summary(out / "load.log")
    if load:
        w(load)
        w("")
    w(SIZING)
    w("")
    missing = [t["name"] for t in times if t.get("missing")]
    if missing:
        w(f"**Not run (cut):** {', '.join(missing)}. Sections that need them are left out.")
        w("")

    # ------------------------------------------------ part 1
    if p1 is not None:
        t1 = part1_tables(p1)
        tab, tests, vs = t1["table"], t1["tests"], t1["vs_afpo"]
        w("## Part 1: does protection or an archive remove the modular controller's disadvantage?")
        w("")
        w("W5 is the paper's walker world with its fitness R (Δx + goal − 0.01/step + 5). The EvoGym task is "
          "Climber-v0 (climbing a vertical channel, 400-step episodes), scored by its episode return. Walker-v0 "
          "was the first choice, but `tvox evolve --env Walker-v0` is the paper's world scored by R (the "
          "package treats Walker-v0 and BridgeWalker-v0 as the paper's worlds), so it would repeat W5 "
          "bit for bit (checked: a 3-generation run gave the same champions). Climber-v0 was measured at "
          "about the cost of W5 (18.5 s CPU for 2 seeds × 3 generations, against 18.5 s for W5 and 30.8 s for "
          "Carrier-v0). Final fitness is each run's best-so-far fitness at its last generation.")
        w("")
        w("### Final champion fitness")
        w("")
        w("| world | controller | algorithm | n | median | IQR | mean |")
        w("|---|---|---|---|---|---|---|")
        for _, r in tab.iterrows():
            w(f"| {r['setting']} | {r['controller']} | {r['algorithm']} | {r['n']} | {_fmt(r['median'])} "
              f"| {_fmt(r['q25'])}–{_fmt(r['q75'])} | {_fmt(r['mean'])} |")
        w("")
        w("Fixed against modular within each algorithm (two-sided; rank-sum is `analysis.stats.ranksum_test`, "
          "normal approximation; Mann-Whitney U is scipy's, exact for these sample sizes):")
        w("")
        w("| world | algorithm | fixed median | modular median | modular / fixed | P rank-sum | P Mann-Whitney |")
        w("|---|---|---|---|---|---|---|")
        for _, t in tests.iterrows():
            ratio = t["modular_median"] / t["fixed_median"] if t["fixed_median"] else np.nan
            w(f"| {t['setting']} | {t['algorithm']} | {_fmt(t['fixed_median'])} | {_fmt(t['modular_median'])} "
              f"| {_fmt(ratio)} | {_pfmt(t['p_ranksum'])} | {_pfmt(t['p_mwu'])} |")
        w("")
        w("Each strategy against AFPO with the same controller (Mann-Whitney, two-sided):")
        w("")
        w("| world | controller | algorithm | median | AFPO median | P |")
        w("|---|---|---|---|---|---|")
        for _, v in vs.iterrows():
            w(f"| {v['setting']} | {v['controller']} | {v['algorithm']} | {_fmt(v['median'])} | {_fmt(v['afpo_median'])} "
              f"| {_pfmt(v['p_mwu'])} |")
        w("")
        w(_part1_reading(tests, vs, b))
        w("")
        img("p1_fit", "Part 1 fitness over generations")
        img("p1_final", "Part 1 final fitness")
        w("### Morphological diversity over time")
        w("")
        w("The package's measures (`evo/diversity.py`), recorded every generation over the individuals a "
          "strategy keeps: for AFPO and innovation protection the 16 survivors, for MAP-Elites the archive's "
          "elites (one per filled cell, so their number grows with coverage and their diversity is not the "
          "same quantity as a population's). 'Collapse': the first generation whose mean pairwise Hamming "
          "distance is at or below half its generation-0 value (`analysis.stats.diversity_collapse`).")
        w("")
        w("| world | controller | algorithm | Hamming gen 0 → last | distinct bodies gen 0 → last | entropy last (bits) | collapsed | median collapse gen |")
        w("|---|---|---|---|---|---|---|---|")
        for _, r in tab.iterrows():
            w(f"| {r['setting']} | {r['controller']} | {r['algorithm']} | {_fmt(r['hamming_0'], 3)} → {_fmt(r['hamming_last'], 3)} "
              f"| {_fmt(r['distinct_0'], 1)} → {_fmt(r['distinct_last'], 1)} | {_fmt(r['entropy_last'], 3)} "
              f"| {r['collapsed']}/{r['n']} | {_fmt(r['collapse_median'], 0)} |")
        w("")
        w("| world | algorithm | final Hamming fixed | final Hamming modular | P (final Hamming) | P (collapse generation) |")
        w("|---|---|---|---|---|---|")
        for _, t in tests.iterrows():
            w(f"| {t['setting']} | {t['algorithm']} | {_fmt(t['hamming_fixed'], 3)} | {_fmt(t['hamming_modular'], 3)} "
              f"| {_pfmt(t['p_hamming'])} | {_pfmt(t['p_collapse'])} |")
        w("")
        w("Each strategy's final Hamming distance against AFPO's with the same controller (means over seeds, "
          "Mann-Whitney, two-sided; for MAP-Elites the archive's elites against AFPO's survivors):")
        w("")
        w("| world | controller | algorithm | final Hamming | AFPO final Hamming | P |")
        w("|---|---|---|---|---|---|")
        for _, v in vs.iterrows():
            w(f"| {v['setting']} | {v['controller']} | {v['algorithm']} | {_fmt(v['hamming'], 3)} "
              f"| {_fmt(v['afpo_hamming'], 3)} | {_pfmt(v['p_hamming'])} |")
        w("")
        w(_diversity_reading(tab, tests))
        w("")
        img("p1_div", "Part 1 diversity over generations")
        me = tests.dropna(subset=["archive_coverage_fixed"]) if "archive_coverage_fixed" in tests else tests.iloc[0:0]
        if len(me):
            w("### MAP-Elites archives")
            w("")
            w("Archive: 10 bins of actuator fraction × one bin per voxel count (5 to 25 for 5×5 bodies), "
              "`evo/strategies/map_elites.py`; 210 cells. Coverage = filled cells / cells; QD score = sum of "
              "the elites' fitness (pyribs, offset 0). Medians over seeds at the last generation.")
            w("")
            w("| world | coverage fixed | coverage modular | P | QD score fixed | QD score modular | P |")
            w("|---|---|---|---|---|---|---|")
            for _, t in me.iterrows():
                w(f"| {t['setting']} | {_fmt(t['archive_coverage_fixed'], 3)} | {_fmt(t['archive_coverage_modular'], 3)} "
                  f"| {_pfmt(t['p_archive_coverage'])} | {_fmt(t['qd_score_fixed'], 1)} | {_fmt(t['qd_score_modular'], 1)} "
                  f"| {_pfmt(t['p_qd_score'])} |")
            w("")
            img("p1_arch", "Part 1 MAP-Elites archives")

    # ------------------------------------------------ part 2
    w("## Part 2: where do co-optimisation champions rank in the landscape?")
    w("")
    if p2 is not None:
        t2 = part1_tables(p2)
        w("Co-optimisation on 3×3 walker bodies (fitness R, 500 steps) with the landscape's controller "
          "('global': one MLP over the box), each strategy:")
        w("")
        w("| algorithm | n | episodes per run | final fitness median | IQR | Hamming gen 0 → last | P vs AFPO (Mann-Whitney) |")
        w("|---|---|---|---|---|---|---|")
        pv = {r["algorithm"]: r["p_mwu"] for _, r in t2["vs_afpo"].iterrows()}
        for _, r in t2["table"].iterrows():
            w(f"| {r['algorithm']} | {r['n']} | {r['episodes']:,.0f} | {_fmt(r['median'])} | {_fmt(r['q25'])}–{_fmt(r['q75'])} "
              f"| {_fmt(r['hamming_0'], 3)} → {_fmt(r['hamming_last'], 3)} | {_pfmt(pv.get(r['algorithm']))} |")
        w("")
        w("The GA scores only its new children each generation (the survivors keep their fitness, and their "
          "share falls from 60 % to its floor of 2 over the run, EvoGym's schedule), so at equal generations "
          "it spends fewer episodes than the others (P + 1 = 17 a generation).")
        w("")
        img("p2_fit", "Part 2 co-optimisation")
    if ranks is None:
        w("The landscape sample was not run (cut).")
        w("")
    else:
        lt = ranks["landscape"]
        f = lt["final_fitness"].to_numpy()
        if not ranks["complete"]:
            w(f"**The landscape sample was cut short: {len(lt)} of its {b.landscape_sample} bodies (the finished "
              f"chunks of {LANDSCAPE_CHUNK}) are used below.**")
            w("")
        w(f"Landscape sample: {len(lt)} valid 3×3 bodies (4-connected, ≥ 3 voxels, ≥ 3 actuators; 1,305,840 "
          f"exist) drawn uniformly with seed {b.landscape_seed}, each with its own controller-only AFPO "
          f"({b.population} parents, {b.landscape_generations} generations, N(0, 0.1) weight mutations, global "
          f"controller). Final best fitness: median {_fmt(float(np.median(f)))}, 90th percentile "
          f"{_fmt(float(np.quantile(f, 0.9)))}, best {_fmt(float(f.max()))}.")
        w("")
        cr = ranks.get("champions")
        if cr is not None:
            w("Each co-optimisation run's champion body, put through the same controller-only protocol "
              "(`tvox landscape --from-champions`, the body's id seeds its run exactly as in the sample), and "
              "its percentile among the sample's bodies (mid-rank: share of sample bodies below it plus half "
              "of those equal, `analysis.landscape.landscape_percentile`); 'rank' is its place among the "
              f"{len(lt)} sample bodies (1 = best).")
            w("")
            w("| algorithm | seed | co-opt fitness | body (rows, top first) | voxels / actuators | controller-only fitness | rank | percentile |")
            w("|---|---|---|---|---|---|---|---|")
            from taichi_vox.evo.landscape import bodies_of
            for _, c in cr.iterrows():
                bstr = "/".join("".join(str(v) for v in row) for row in bodies_of([c["body_id"]], P2_SIZE)[0])
                if c["valid"]:
                    w(f"| {c['algorithm']} | {c['seed']} | {_fmt(c['coopt_fitness'])} | `{bstr}` | {c['voxels']} / {c['actuators']} "
                      f"| {_fmt(c['landscape_fitness'])} | {c['rank']} | {_fmt(c['percentile'], 0)} |")
                else:
                    w(f"| {c['algorithm']} | {c['seed']} | {_fmt(c['coopt_fitness'])} | `{bstr}` | {c['voxels']} / {c['actuators']} "
                      f"| not a landscape body (< 3 voxels or actuators) | – | – |")
            w("")
            w("| algorithm | champions in the landscape | median percentile | in the top 10 % | P (percentiles ≠ 50, Wilcoxon) |")
            w("|---|---|---|---|---|")
            from scipy.stats import wilcoxon
            def wil(x):
                x = np.asarray(x, float) - 50.0
                x = x[~np.isnan(x)]
                return float(wilcoxon(x).pvalue) if len(x) >= 2 and np.any(x != 0) else float("nan")
            for alg, g in list(cr.groupby("algorithm", sort=False)) + [("all", cr)]:
                v = g["percentile"].dropna()
                w(f"| {alg} | {len(v)}/{len(g)} | {_fmt(float(v.median()) if len(v) else np.nan, 0)} "
                  f"| {int((v >= 90).sum())} | {_pfmt(wil(v))} |")
            w("")
            w(_part2_reading(cr, lt, b))
            w("")
        img("p2_land", "Landscape distribution with the champions marked")
        img("p2_bodies", "Champion bodies")
        img("p2_arch", "Part 2 MAP-Elites archive")

    # ------------------------------------------------ what more time would change, commands
    w("## What this budget cannot show, and what a longer one would change")
    w("")
    w(_limits_text(b, T))
    w("")
    w("## Every run (commands and measured times)")
    w("")
    w("Wall and CPU seconds are summed over a job's attempts. A job with more than one attempt was stopped "
      "(SIGTERM: it checkpoints after the current generation) and resumed by rerunning the driver; resumes are "
      "exact (`tests/evo`: exact resume of each strategy), so its results equal an uninterrupted run's. The "
      "driver was stopped twice while the study ran: to replace Walker-v0 by Climber-v0 before any Walker-v0 "
      "job had started, and to run the landscape in chunks of 16 bodies after the champions.")
    w("")
    w("| job | command | wall s | CPU s | attempts |")
    w("|---|---|---|---|---|")
    for t in times:
        c = t["command"].replace(f"{ROOT}/", "")
        if t.get("missing"):
            w(f"| {t['name']} | `{c}` | not run | | |")
        else:
            w(f"| {t['name']} | `{c}` | {t['wall_s']:,.0f} | {t['cpu_s']:,.0f} | {t['attempts']} |")
    w("")
    w("`tvox` here is `python -c 'from taichi_vox.cli import main; main()'` with the repository on "
      "`PYTHONPATH` (the driver does this itself), which is the installed `tvox` entry point.")
    w("")
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text("\n".join(L))
    print(f"wrote {doc} and {len(figs)} figures in {figdir}")
    return doc


def _part1_reading(tests, vs, b: Budget) -> str:
    """Plain reading of the fixed-vs-modular tests, per world, without claims beyond the P-values."""
    out = ["**Reading.**"]
    for setting, g in tests.groupby("setting", sort=False):
        parts = []
        for _, t in g.iterrows():
            d = "fixed ahead" if t["fixed_median"] > t["modular_median"] else "modular ahead"
            sig = "P < 0.05" if t["p_mwu"] < 0.05 else "not significant"
            parts.append(f"{t['algorithm']}: {d} ({_fmt(t['fixed_median'])} vs {_fmt(t['modular_median'])}, "
                         f"P = {_pfmt(t['p_mwu'])}, {sig})")
        out.append(f"{setting}: " + "; ".join(parts) + ".")
    out.append(f"With {b.p1_seeds} seeds per group the smallest two-sided Mann-Whitney P is "
               f"{_pfmt(_min_p(b.p1_seeds))}; a non-significant difference here is no evidence that the gap is gone, only "
               "that this budget cannot resolve it.")
    return " ".join(out)


def _min_p(n: int) -> float:
    from math import comb
    return 2.0 / comb(2 * n, n)


def _diversity_reading(tab, tests) -> str:
    out = ["**Reading.**"]
    for setting, g in tab.groupby("setting", sort=False):
        bits = []
        for (ctrl, alg), r in g.set_index(["controller", "algorithm"]).iterrows():
            ratio = r["hamming_last"] / r["hamming_0"] if r["hamming_0"] else float("nan")
            bits.append(f"{ctrl}/{alg} keeps {_fmt(100 * ratio, 0)} %")
        out.append(f"{setting}: of its generation-0 mean Hamming distance, " + ", ".join(bits) + ".")
    return " ".join(out)


def _part2_reading(cr, lt, b: Budget) -> str:
    import numpy as np
    v = cr["percentile"].dropna()
    if not len(v):
        return ""
    return (f"**Reading.** Over all {len(v)} champion bodies in the landscape the median percentile is "
            f"{_fmt(float(np.median(v)), 0)} ({int((v >= 90).sum())} in the top 10 %, {int((v < 50).sum())} below the "
            f"sample's median). Percentiles are against {len(lt)} sampled bodies, so their resolution is about "
            f"{100 / len(lt):.1f} points, and both the co-optimisation ({b.p2_generations} generations) and the "
            f"controller-only runs ({b.landscape_generations} generations) are short.")


SUMMARY = """\
Written from the tables below (the default budget; 5 seeds a group, 20 generations in Part 1, 25 in Part 2).
Five seeds against five give a smallest two-sided Mann-Whitney P of 0.0079; no correction for the many tests
is applied in the tables, so single P-values near 0.05 are leads, not findings.

- **Fitness (Part 1): neither innovation protection nor MAP-Elites removes the modular controller's
  disadvantage on W5.** Fixed beats modular in every pairing of seeds under all three strategies (P = 0.0079
  each; modular/fixed medians 0.07 AFPO, 0.10 protection, 0.11 MAP-Elites). Modular's median rises under
  protection (0.41 → 0.64) and MAP-Elites (0.58), not significantly (P = 0.42, 0.69).
- **On Climber-v0 protection narrows the gap, tentatively.** Modular with protection reaches a median 0.13
  against 0.05 with AFPO (P = 0.032), and fixed vs modular under protection is no longer separated
  (0.19 vs 0.13, P = 0.056; AFPO and MAP-Elites: P = 0.0079). With 8 strategy-vs-AFPO tests, P = 0.032 does
  not survive a Bonferroni correction (0.05 / 8 = 0.006): worth rerunning with 10+ seeds.
- **MAP-Elites lowers the fixed controller's best fitness** (W5 5.10 vs 6.07, Climber 0.13 vs 0.23; P = 0.15,
  0.31): parents are drawn uniformly over the elites, so less of the budget goes to the best lineage.
- **Diversity: at 20 generations AFPO has not lost morphological diversity**, with either controller (mean
  pairwise Hamming ends at 103–115 % of generation 0, no run collapsed), and fixed and modular do not differ
  in final diversity under any strategy (P ≥ 0.31). The loss of diversity the paper ties to the learnable
  controller does not appear at this budget, so there is nothing yet for protection or an archive to remove.
- **Innovation protection lowers the survivors' diversity** (W5: final Hamming 0.205 vs AFPO's 0.355 fixed,
  0.188 vs 0.326 modular, P = 0.0079 both; Climber-v0 in the same direction, P = 0.22, 0.095; 8 of 20 runs
  collapsed to half their initial diversity, none under AFPO). A likely cause, not tested here: a body-mutated
  child of a good lineage starts at age 0 and is fitter than the age-0 random immigrant, which it then
  dominates, so the young end of the front fills with near-copies of the leading lineage instead of
  immigrants.
- **MAP-Elites' archive holds the most varied bodies** (Hamming 0.46–0.48, 53–57 distinct elites after 20
  generations, coverage 26–28 % of 210 cells, alike for fixed and modular, P ≥ 0.17), but that is what an
  archive keeps by construction, not a population that search converged less; its QD score is far higher
  with the fixed controller (P = 0.0079) because its elites are fitter.
- **Part 2: the champions' bodies rank above a random body, but mostly not at the top.** 5 of the 20
  champions are not landscape bodies (2 actuators, which co-optimisation allows). The other 15 sit at a
  median 83rd percentile of the 64-body sample (Wilcoxon against the 50th: P = 0.0041), 4 in its top 10 %,
  2 below its median; per strategy the medians are 75–86 with 3–5 bodies each, too few to tell strategies
  apart. So at this budget co-optimisation picked better-than-random bodies, and, in line with Mertan &
  Cheney, seldom the ones with the most potential: 11 of 15 lie outside the top 10 %, and the best
  co-optimised run (GA seed 5, 3.85) stands on a body at the 83rd percentile. Caveat: 10 controller-only
  generations measure how easily a body starts to move more than its potential.
- **The GA beats AFPO on 3×3 bodies** (median 2.10 vs 0.72, P = 0.0079) while scoring fewer episodes (270 vs
  441 a run); protection and MAP-Elites do not differ from AFPO (P = 0.84, 0.69).
- **Time:** 82 min wall and 45 CPU min for the whole study, over the ~55 min asked for: wall ran at about
  1.8x CPU time because the machine's load average stayed at 4-9 (median 6.5) on its 2 vCPUs.
"""


SIZING = (
    "**How the budget was sized.** Before the study, `python bench/strategies_study.py measure --out "
    "bench/out/strategies/tiny` ran every job at 2 seeds × 3 generations (landscape: 16 bodies × 3 generations), "
    "and single `tvox evolve` runs timed the candidate tasks, all with `TVOX_CPU_THREADS=1` on the loaded machine "
    "(load average 4–7). Measured: a generation of one seed (17 episodes) costs about 0.9 s wall on W5 (fixed) "
    "to 1.1 s (modular), the same order on Climber-v0 and 3×3 walker bodies (0.6–1.0 s), 1.7–2.3 s on Carrier-v0; "
    "each `tvox evolve` process spends 10–25 s starting (imports, kernel compilation, pyribs' numba for "
    "MAP-Elites); the landscape costs about 0.85 CPU s per body-generation (64 bodies × 4 generations: 216 s CPU, "
    "436 s wall at load 6). Wall time ran at 1.3–2× CPU time throughout, because the other sessions' work shared "
    "the two vCPUs. The budget above was chosen to fit about 40 CPU minutes, i.e. the ~55 minutes of wall time "
    "the study was given at that load.")


def _load_summary(path: Path) -> str:
    """One line on the machine's 1-minute load average while the study ran (sampled every 30 s)."""
    import numpy as np
    if not path.exists():
        return ""
    rows = [line.split() for line in path.read_text().splitlines() if line.strip()]
    if not rows:
        return ""
    la = np.array([float(r[1]) for r in rows])
    return (f"Machine load while the study ran ({rows[0][0]}–{rows[-1][0]} UTC, sampled every 30 s): 1-minute load "
            f"average median {np.median(la):.1f}, range {la.min():.1f}–{la.max():.1f}, on 2 vCPUs.")


def _limits_text(b: Budget, T) -> str:
    cpu_min = (T['part1'][1] + T['part2'][1]) / 60
    wall_min = (T['part1'][0] + T['part2'][0]) / 60
    return (
        f"- This study took {wall_min:.0f} min wall and {cpu_min:.0f} CPU min on one core of the shared machine. The "
        "issue asked for about 90 minutes of this machine: at this study's CPU rate, 90 minutes on one free core "
        f"hold about {90 / cpu_min:.1f}× its work, and on both vCPUs (two groups at a time, e.g. two driver processes "
        f"with `--parts part1` and `--parts part2` on separate output directories) about {180 / cpu_min:.1f}×.\n"
        f"- Seeds: {b.p1_seeds} per group. The paper used 10 (and 10,000 generations); the mini study "
        "(`docs/notes/results-mini.md`) needed 10 seeds and 60 generations to see fixed > modular at P = 1.6e-4 on W5. "
        "Doubling seeds to 10 lowers the smallest attainable Mann-Whitney P from 7.9e-3 to 1.1e-5 and would let "
        "a modest narrowing of the gap show.\n"
        f"- Generations: {b.p1_generations}. Premature convergence, and whether protection or an archive delays "
        "it, is a claim about hundreds to thousands of generations; at this budget no population has converged "
        "and the diversity curves show the first decline only.\n"
        f"- Landscape: {b.landscape_sample} of 1,305,840 bodies with {b.landscape_generations} generations each "
        "(the study: all bodies, 300 generations). A longer budget would first buy more controller generations per "
        "body (the ranking after so few generations mostly reflects how easy a body is to move at all), then more "
        "bodies (percentile resolution).")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("action", choices=("run", "report", "measure"), nargs="?", default="run")
    p.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "strategies")
    p.add_argument("--doc", type=Path, default=ROOT / "docs" / "notes" / "results-strategies.md")
    p.add_argument("--figures", type=Path, default=ROOT / "figures" / "strategies")
    p.add_argument("--parts", default="part1,part2", help="which parts to run (comma-separated)")
    for f in Budget.__dataclass_fields__.values():
        p.add_argument("--" + f.name.replace("_", "-"), type=int, default=f.default)
    a = p.parse_args(argv)
    b = Budget(**{k: getattr(a, k) for k in Budget.__dataclass_fields__})
    out = a.out.resolve()
    if a.action == "measure":
        measure(out)
        return
    if a.action == "run":
        run_all(b, out, tuple(a.parts.split(",")))
    elif (out / "budget.json").exists():  # report: the budget the runs were made with
        b = Budget(**json.loads((out / "budget.json").read_text()))
    write_study(b, out, a.doc.resolve(), a.figures.resolve())


if __name__ == "__main__":
    main()
