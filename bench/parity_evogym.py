"""Parity of taichi_vox against EvoGym 2.0.0 on random bodies (fixed and modular controllers).

Run with the project's Python::

    python bench/parity_evogym.py [--venv DIR] [--bodies-per-world N] [--steps S]
                                  [--controller fixed|modular|both] [--record-traces] [--quick]

EvoGym runs in a separate venv (Python 3.10, ``evogym==2.0.0``) through
``bench/evogym_oracle.py``; the venv is created when missing (``--venv``, default: env var
``TVOX_EVOGYM_VENV`` or ``bench/_venv_evogym``). taichi_vox runs one batched ``tv.evaluate``
per world on the CPU in f64.

Per world it prints (and writes to ``bench/out/parity_evogym.{csv,md}``, plus per-body
details in ``bench/out/parity_evogym_bodies.csv``):
  * max COM error over the first 50 env steps, over all bodies (target <= 1e-6);
  * Spearman rho of the research fitness (target >= 0.95);
  * agreement of the unstable and goal flags (target >= 95 %);
  * median |delta fitness|.
Bodies whose COM traces separate by more than 1e-9 are listed with the first such step.

``--controller modular`` (or ``both``; the default is ``fixed``) gives every body random
research modular-MLP weights (``get_controller('modular').init_weights``, seed
``MODULAR_SEED`` + world) and runs taichi_vox's in-kernel network against the oracle's own
numpy implementation of the same network, driving EvoGym. Targets there: max COM error over
the first 50 steps <= 1e-6, median |delta fitness| <= 0.05, flag agreement >= 95 %; the
Spearman rho is reported only (random networks barely move the robots, so ranks are noise).
It also compares the network inputs and chosen multipliers of the first 10 decisions
(``record_decisions``) to tell an observation mismatch from a physics one. Results go to
``bench/out/parity_evogym_modular.{csv,md}`` and ``parity_evogym_modular_bodies.csv``.

``--record-traces`` also writes ``tests/data/evogym_trace_{walker,bridge}.npz``: one body per
world, seeded random multipliers in [0.6, 1.6], EvoGym's COM and all robot points after each
of the first 20 env steps (the reference for tests/kernels/test_evogym_trace.py).
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from taichi_vox.envs.bodies import is_connected  # noqa: E402

ORACLE = HERE / "evogym_oracle.py"
OUT_DIR = HERE / "out"
DATA_DIR = ROOT / "tests" / "data"
EVOGYM_VERSION = "2.0.0"
VENV_PYTHON = "3.10.13"

SEED = 20240401
COM_WINDOW = 50
DIVERGENCE_TOL = 1e-9
TARGET_COM = 1e-6
TARGET_RHO = 0.95
TARGET_FLAGS = 95.0
TARGET_DFIT = 0.05  # modular controller: median |delta fitness|
MODULAR_SEED = 20240501
DECISION_PERIOD = 5
N_RECORD_DECISIONS = -(-COM_WINDOW // DECISION_PERIOD)  # decisions inside the COM window
CONTROLLERS = ("fixed", "modular")

EXAMPLE_BODY = np.array(
    [[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]], dtype=np.int64
)
# mixed body for the bridge trace: rigid (1), soft (2), horizontal (3) and vertical (4) actuators
BRIDGE_TRACE_BODY = np.array(
    [[1, 2, 3, 4, 1], [3, 3, 1, 2, 4], [4, 0, 2, 0, 3], [2, 0, 4, 0, 1], [3, 0, 1, 0, 4]], dtype=np.int64
)
TRACE_STEPS = 20
TRACE_SEED = 7


# ----------------------------------------------------------------------------- venv
def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def venv_ok(venv: Path) -> bool:
    py = venv_python(venv)
    if not py.exists():
        return False
    check = ("import importlib.metadata as m, gymnasium, evogym.envs; "
             f"assert m.version('evogym') == '{EVOGYM_VERSION}', m.version('evogym')")
    return subprocess.run([str(py), "-c", check], capture_output=True).returncode == 0


def ensure_venv(venv: Path) -> Path:
    """Return the venv's python, creating the venv with evogym==2.0.0 when it is missing."""
    if venv_ok(venv):
        return venv_python(venv)
    print(f"[parity] creating EvoGym venv at {venv} (Python {VENV_PYTHON}, evogym=={EVOGYM_VERSION})",
          flush=True)
    env = dict(os.environ, PYENV_VERSION=VENV_PYTHON)
    if not venv_python(venv).exists():
        subprocess.run(["python3.10", "-m", "venv", str(venv)], check=True, env=env)
    subprocess.run([str(venv_python(venv)), "-m", "pip", "install", "-q", f"evogym=={EVOGYM_VERSION}"],
                   check=True)
    if not venv_ok(venv):
        raise RuntimeError(f"venv {venv} still cannot import evogym=={EVOGYM_VERSION}")
    return venv_python(venv)


# ----------------------------------------------------------------------------- bodies
def _shift_bottom_left(body: np.ndarray) -> np.ndarray:
    rows = np.nonzero(body.any(axis=1))[0]
    cols = np.nonzero(body.any(axis=0))[0]
    trimmed = body[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    out = np.zeros_like(body)
    h, w = trimmed.shape
    out[body.shape[0] - h:, :w] = trimmed
    return out


def random_body(rng: np.random.Generator, side: int, dense: bool) -> np.ndarray:
    """A valid body: grown as one 4-connected blob, >= 20 % filled, >= 2 actuators."""
    n_cells = side * side
    while True:
        frac = rng.uniform(0.75, 1.0) if dense else rng.uniform(0.25, 0.5)
        target = max(math.ceil(0.2 * n_cells), int(round(frac * n_cells)))
        filled = np.zeros((side, side), dtype=bool)
        r, c = rng.integers(side, size=2)
        filled[r, c] = True
        while filled.sum() < target:
            frontier = [(rr, cc) for rr, cc in zip(*np.nonzero(~filled))
                        if any(0 <= rr + dr < side and 0 <= cc + dc < side and filled[rr + dr, cc + dc]
                               for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)))]
            rr, cc = frontier[rng.integers(len(frontier))]
            filled[rr, cc] = True
        weights = rng.dirichlet(np.ones(4))
        body = np.where(filled, rng.choice([1, 2, 3, 4], size=(side, side), p=weights), 0)
        body = _shift_bottom_left(body.astype(np.int64))
        if is_connected(body) and np.isin(body, (3, 4)).sum() >= 2:
            return body


def make_bodies(n: int, seed: int) -> tuple[list[np.ndarray], list[str]]:
    """n bodies: the spec's example, three asymmetric columns that go unstable on Walker (so the
    flag comparison tests something), then random {5x5, 7x7} x {sparse, dense}.

    A symmetric column (all-V 7x2) is left out on purpose: its middle corner stays within an ulp
    of a ground-cell corner, and which cell contains it flips with the last bit, so EvoGym
    disagrees with itself under a 1e-15 perturbation from step 7 (spec section 9)."""
    rng = np.random.default_rng(seed)
    kinds = [(5, False), (5, True), (7, False), (7, True)]
    unstable = [np.array([[4, 4]] * 6 + [[1, 4]]), np.array([[2, 4]] * 7), np.array([[4, 4, 0]] * 6 + [[4, 4, 4]])]
    bodies = [EXAMPLE_BODY.copy()] + [u.astype(np.int64) for u in unstable]
    labels = ["example5", "column7x2a", "column7x2b", "column7x3"]
    k = 0
    while len(bodies) < n:
        side, dense = kinds[k % 4]
        bodies.append(random_body(rng, side, dense))
        labels.append(f"{'dense' if dense else 'sparse'}{side}")
        k += 1
    return bodies, labels


# ----------------------------------------------------------------------------- oracle
def run_oracle(py: Path, bodies, env: str, steps: int, actions=None, workers: int = 1,
               record_points: int = 0, weights=None, record_decisions: int = 0) -> dict:
    arr = np.empty(len(bodies), dtype=object)
    for i, b in enumerate(bodies):
        arr[i] = np.asarray(b, dtype=np.int64)
    with tempfile.TemporaryDirectory(prefix="tvox_oracle_") as tmp:
        job, res = Path(tmp) / "job.npz", Path(tmp) / "result.npz"
        payload = dict(bodies=arr, env=env, steps=steps)
        if actions is not None:
            payload["actions"] = actions
        if weights is not None:
            payload["weights"] = np.asarray(weights, dtype=np.float64)
        np.savez(job, **payload)
        cmd = [str(py), str(ORACLE), str(job), str(res), "--workers", str(workers)]
        if record_points:
            cmd += ["--record-points", str(record_points)]
        if record_decisions:
            cmd += ["--record-decisions", str(record_decisions)]
        proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"evogym_oracle failed ({proc.returncode}):\n{proc.stderr}")
        print("[parity]", proc.stderr.strip().splitlines()[-1], flush=True)
        with np.load(res) as r:
            return {k: r[k] for k in r.files}


# ----------------------------------------------------------------------------- comparison
def com_divergence(a: np.ndarray, b: np.ndarray, window: int, tol: float):
    """(max |a-b| over rows 1..window, first row with |a-b| > tol or None, |a-b| there).

    A row where exactly one trace has ended (NaN) counts as an infinite difference.
    """
    n = min(window, a.shape[0] - 1)
    da = a[1:n + 1]
    db = b[1:n + 1]
    nan_a, nan_b = np.isnan(da).any(axis=1), np.isnan(db).any(axis=1)
    diff = np.where((nan_a | nan_b)[:, None], 0.0, np.abs(da - db)).max(axis=1)
    diff[nan_a != nan_b] = np.inf
    full = np.abs(a[1:] - b[1:])
    full_nan = np.isnan(a[1:]).any(axis=1) != np.isnan(b[1:]).any(axis=1)
    full = np.where(np.isnan(full), 0.0, full).max(axis=1)
    full[full_nan] = np.inf
    over = np.nonzero(full > tol)[0]
    first = int(over[0]) + 1 if len(over) else None
    return float(diff.max()) if len(diff) else 0.0, first, (float(full[first - 1]) if first else 0.0)


def compare_world(world: str, bodies, labels, evo: dict, tvr) -> tuple[dict, list[dict]]:
    from scipy.stats import spearmanr

    N = len(bodies)
    rows = []
    for i in range(N):
        err50, first, mag = com_divergence(evo["com"][i], tvr.com[i], COM_WINDOW, DIVERGENCE_TOL)
        rows.append(dict(
            world=world, index=i, kind=labels[i], shape="x".join(map(str, bodies[i].shape)),
            n_actuators=int(evo["n_actuators"][i]), cells="".join(map(str, bodies[i].ravel())),
            com_err_50=err50, first_step_over_1e9=first if first is not None else "", err_at_first=mag,
            evo_fitness=float(evo["fitness"][i]), tv_fitness=float(tvr.fitness[i]),
            evo_steps=int(evo["steps_simulated"][i]), tv_steps=int(tvr.steps[i]),
            evo_unstable=bool(evo["unstable"][i]), tv_unstable=bool(tvr.unstable[i]),
            evo_goal=bool(evo["reached_goal"][i]), tv_goal=bool(tvr.reached_goal[i]),
        ))
    ef, tf = evo["fitness"], tvr.fitness
    rho = float(spearmanr(ef, tf).statistic) if N > 2 and np.ptp(ef) > 0 and np.ptp(tf) > 0 else float("nan")
    summary = dict(
        world=world, n_bodies=N,
        com_err_50=max(r["com_err_50"] for r in rows),
        spearman_rho=rho,
        unstable_agree=100.0 * float(np.mean(evo["unstable"] == tvr.unstable)),
        goal_agree=100.0 * float(np.mean(evo["reached_goal"] == tvr.reached_goal)),
        median_abs_dfit=float(np.median(np.abs(ef - tf))),
        n_unstable_evo=int(evo["unstable"].sum()), n_goal_evo=int(evo["reached_goal"].sum()),
        evo_steps_per_s=float(evo["env_steps_per_s"]),
    )
    return summary, rows


def verdicts(s: dict, controller: str = "fixed") -> dict:
    if controller == "modular":
        return {
            "com_err_50": s["com_err_50"] <= TARGET_COM,
            "median_abs_dfit": s["median_abs_dfit"] <= TARGET_DFIT,
            "unstable_agree": s["unstable_agree"] >= TARGET_FLAGS,
            "goal_agree": s["goal_agree"] >= TARGET_FLAGS,
        }
    return {
        "com_err_50": s["com_err_50"] <= TARGET_COM,
        "spearman_rho": s["spearman_rho"] >= TARGET_RHO,
        "unstable_agree": s["unstable_agree"] >= TARGET_FLAGS,
        "goal_agree": s["goal_agree"] >= TARGET_FLAGS,
    }


def table_rows(s: dict, steps: int, controller: str = "fixed") -> list[tuple[str, str, str, str]]:
    v = verdicts(s, controller)
    pf = lambda k: "PASS" if v[k] else "FAIL"  # noqa: E731
    if controller == "modular":
        return [
            (f"max COM error, first {min(COM_WINDOW, steps)} steps", f"{s['com_err_50']:.3e}",
             f"<= {TARGET_COM:g}", pf("com_err_50")),
            ("median abs(delta fitness)", f"{s['median_abs_dfit']:.3e}", f"<= {TARGET_DFIT:g}",
             pf("median_abs_dfit")),
            ("Spearman rho of fitness", f"{s['spearman_rho']:.4f}", "(report)", "-"),
            ("unstable flag agreement", f"{s['unstable_agree']:.1f} % ({s['n_unstable_evo']} in EvoGym)",
             f">= {TARGET_FLAGS:g} %", pf("unstable_agree")),
            ("goal flag agreement", f"{s['goal_agree']:.1f} % ({s['n_goal_evo']} in EvoGym)",
             f">= {TARGET_FLAGS:g} %", pf("goal_agree")),
            (f"max |d obs|, decision 0 / first {s['n_dec']} ({s['obs_rows']} rows)",
             f"{s['obs_err_d0']:.3e} / {s['obs_err']:.3e}",
             "(diagnostic)", "-"),
            (f"max |d multiplier|, first {s['n_dec']} decisions", f"{s['act_err']:.3e}", "(diagnostic)", "-"),
            ("EvoGym multipliers: min / max / std", f"{s['act_min']:.4f} / {s['act_max']:.4f} / {s['act_std']:.4f}",
             "(report)", "-"),
        ]
    return [
        (f"max COM error, first {min(COM_WINDOW, steps)} steps", f"{s['com_err_50']:.3e}",
         f"<= {TARGET_COM:g}", pf("com_err_50")),
        ("Spearman rho of fitness", f"{s['spearman_rho']:.4f}", f">= {TARGET_RHO}", pf("spearman_rho")),
        ("unstable flag agreement", f"{s['unstable_agree']:.1f} % ({s['n_unstable_evo']} in EvoGym)",
         f">= {TARGET_FLAGS:g} %", pf("unstable_agree")),
        ("goal flag agreement", f"{s['goal_agree']:.1f} % ({s['n_goal_evo']} in EvoGym)",
         f">= {TARGET_FLAGS:g} %", pf("goal_agree")),
        ("median abs(delta fitness)", f"{s['median_abs_dfit']:.3e}", "-", "-"),
    ]


def markdown(summaries: list[dict], steps: int, meta: str, controller: str = "fixed") -> str:
    lines = [f"# taichi_vox vs EvoGym {EVOGYM_VERSION} parity ({controller} controller, {steps} env steps)",
             "", meta, ""]
    for s in summaries:
        lines += [f"## {s['world']} ({s['n_bodies']} bodies)", "",
                  "| metric | value | target | result |", "|---|---|---|---|"]
        lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in table_rows(s, steps, controller)]
        lines.append("")
    return "\n".join(lines)


def print_table(s: dict, steps: int, controller: str = "fixed") -> None:
    print(f"\n== {s['world']}: {s['n_bodies']} bodies, {controller} controller, {steps} env steps ==")
    rows = table_rows(s, steps, controller)
    w = [max(len(r[j]) for r in rows) for j in range(4)]
    for r in rows:
        print("  " + "  ".join(r[j].ljust(w[j]) for j in range(4)))


def report_divergence(rows: list[dict]) -> None:
    bad = [r for r in rows if r["first_step_over_1e9"] != ""]
    if not bad:
        print("  every COM trace agrees to <= 1e-9 over the whole episode")
        return
    bad.sort(key=lambda r: r["first_step_over_1e9"])
    print(f"  {len(bad)} of {len(rows)} bodies separate by > 1e-9 (first step, |dCOM| there, "
          f"max over first {COM_WINDOW}):")
    for r in bad:
        print(f"    body {r['index']:2d} {r['kind']:8s} {r['shape']} act={r['n_actuators']:2d}: step "
              f"{r['first_step_over_1e9']:3d}  {r['err_at_first']:.2e}  (first-{COM_WINDOW} max "
              f"{r['com_err_50']:.2e}; fitness evo {r['evo_fitness']:+.4f} tv {r['tv_fitness']:+.4f}; "
              f"steps {r['evo_steps']}/{r['tv_steps']}; unstable {r['evo_unstable']}/{r['tv_unstable']})")


# ----------------------------------------------------------------------------- modular
FEATURE_NAMES = ("empty", "rigid", "soft", "H", "V", "volume", "vx", "vy")


def nan_absdiff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| elementwise; 0 where both are NaN (padding), inf where exactly one is."""
    na, nb = np.isnan(a), np.isnan(b)
    d = np.abs(np.where(na | nb, 0.0, a - b))
    d[na != nb] = np.inf
    return d


def _feature_name(k: int) -> str:
    if k == 72:
        return "time signal"
    block, f = divmod(k, 8)
    dr, dc = divmod(block, 3)
    return f"neighbour ({dr - 1:+d},{dc - 1:+d}) {FEATURE_NAMES[f]}"


def compare_decisions(evo: dict, tvd, rows: list[dict], tol: float = DIVERGENCE_TOL) -> dict:
    """Compare the network inputs and multipliers of the first decisions; annotates ``rows``."""
    eo, ea = evo["decision_obs"], evo["decision_actions"]
    to, ta = np.asarray(tvd.observations, dtype=np.float64), np.asarray(tvd.actions, dtype=np.float64)
    K = min(eo.shape[1], to.shape[1])
    A = min(eo.shape[2], to.shape[2])
    for name, a, b in (("oracle", eo, to), ("taichi_vox", to, eo)):
        if a.shape[2] > A and not np.isnan(a[:, :K, A:]).all():
            raise RuntimeError(f"{name} records more actuator rows than the other side")
    if eo.shape[3] != to.shape[3]:
        raise RuntimeError(f"observation widths differ: oracle {eo.shape[3]}, taichi_vox {to.shape[3]}")
    d_obs = nan_absdiff(eo[:, :K, :A], to[:, :K, :A])  # (N, K, A, 73)
    d_act = nan_absdiff(ea[:, :K, :A], ta[:, :K, :A])  # (N, K, A)
    per_dec_obs = d_obs.max(axis=(2, 3)) if d_obs.size else np.zeros((len(rows), K))
    per_dec_act = d_act.max(axis=2) if d_act.size else np.zeros((len(rows), K))
    for i, r in enumerate(rows):
        over = np.nonzero(per_dec_obs[i] > tol)[0]
        r["obs_err_d0"] = float(per_dec_obs[i, 0]) if K else 0.0
        r["obs_err"] = float(per_dec_obs[i].max()) if K else 0.0
        r["act_err"] = float(per_dec_act[i].max()) if K else 0.0
        r["first_decision_obs_over_1e9"] = int(over[0]) if len(over) else ""
        if len(over):
            k = int(over[0])
            a, f = np.unravel_index(int(np.argmax(d_obs[i, k])), d_obs[i, k].shape)
            r["obs_worst"] = (f"decision {k} actuator {a} {_feature_name(int(f))}: "
                              f"evo {eo[i, k, a, f]:.6g} tv {to[i, k, a, f]:.6g}")
        else:
            r["obs_worst"] = ""
    both = ~np.isnan(eo[:, :K, :A, 0]) & ~np.isnan(to[:, :K, :A, 0])
    if K and both[:, 0].sum() != int(evo["n_actuators"].sum()):
        raise RuntimeError(f"decision 0 compares {int(both[:, 0].sum())} actuator rows, "
                           f"expected {int(evo['n_actuators'].sum())}")
    return dict(n_dec=K, obs_rows=int(both.sum()), act_min=float(np.nanmin(ea)), act_max=float(np.nanmax(ea)),
                act_std=float(np.nanstd(ea)), obs_err_d0=float(per_dec_obs[:, 0].max()) if K else 0.0,
                obs_err=float(per_dec_obs.max()) if K else 0.0,
                act_err=float(per_dec_act.max()) if K else 0.0)


def report_decisions(rows: list[dict]) -> None:
    """Per diverging body: is the first difference in the inputs or in the physics?"""
    for r in rows:
        k = r["first_decision_obs_over_1e9"]
        step = r["first_step_over_1e9"]
        if k == "" and step == "":
            continue
        obs_step = DECISION_PERIOD * k if k != "" else None  # env step whose state feeds decision k
        if step != "" and (obs_step is None or step <= obs_step):
            verdict = (f"physics first: COM differs after step {step}, inputs agree"
                       + (f" until decision {k}" if k != "" else f" over the first {N_RECORD_DECISIONS} decisions"))
        else:
            verdict = f"inputs first: decision {k} (state after step {obs_step}) -- {r['obs_worst']}"
        print(f"    body {r['index']:2d}: {verdict}")


def modular_weights(n: int, world_index: int):
    import torch
    from taichi_vox.controllers import get_controller

    spec = get_controller("modular")
    return spec.init_weights(n, torch.Generator().manual_seed(MODULAR_SEED + world_index))


# ----------------------------------------------------------------------------- traces
def record_traces(py: Path) -> None:
    DATA_DIR.mkdir(parents=True, exist_ok=True)
    for world, body in (("walker", EXAMPLE_BODY), ("bridge", BRIDGE_TRACE_BODY)):
        assert is_connected(body)
        n_act = int(np.isin(body, (3, 4)).sum())
        rng = np.random.default_rng(TRACE_SEED + (0 if world == "walker" else 1))
        actions = rng.uniform(0.6, 1.6, size=(1, TRACE_STEPS, n_act))
        evo = run_oracle(py, [body], world, TRACE_STEPS, actions=actions, record_points=TRACE_STEPS)
        if int(evo["steps_simulated"][0]) != TRACE_STEPS:
            raise RuntimeError(f"{world} trace episode ended after {evo['steps_simulated'][0]} steps")
        path = DATA_DIR / f"evogym_trace_{world}.npz"
        np.savez_compressed(
            path, body=body, env=world, steps=TRACE_STEPS, seed=TRACE_SEED, actions=actions[0],
            com=evo["com"][0], points=evo["points"][0], evogym_version=EVOGYM_VERSION,
        )
        print(f"[parity] wrote {path.relative_to(ROOT)} ({path.stat().st_size / 1024:.1f} kB)")


# ----------------------------------------------------------------------------- main
def run_controller(controller: str, tv, py: Path, n: int, steps: int, workers: int, venv: str) -> bool:
    summaries, all_rows = [], []
    for wi, world in enumerate(("walker", "bridge")):
        bodies, labels = make_bodies(n, SEED + wi)
        print(f"\n[parity] {world}: {n} bodies, {steps} steps, {controller} controller; EvoGym with "
              f"{workers} worker(s) ...", flush=True)
        if controller == "fixed":
            evo = run_oracle(py, bodies, world, steps, workers=workers)
            t0 = time.perf_counter()
            tvr = tv.evaluate(bodies, env=world, controller="fixed", steps=steps, arch="cpu", precision="f64",
                              record_com=True)
            print(f"[parity] taichi_vox: {n} bodies in {time.perf_counter() - t0:.1f} s (compile included)",
                  flush=True)
            s, rows = compare_world(world, bodies, labels, evo, tvr)
        else:
            W = modular_weights(n, wi)
            evo = run_oracle(py, bodies, world, steps, workers=workers, weights=W.numpy(),
                             record_decisions=N_RECORD_DECISIONS)
            t0 = time.perf_counter()
            tvr = tv.evaluate(bodies, env=world, controller="modular", weights=W, steps=steps, arch="cpu",
                              precision="f64", record_com=True)
            print(f"[parity] taichi_vox: {n} bodies in {time.perf_counter() - t0:.1f} s (compile included)",
                  flush=True)
            rec_steps = min(steps, COM_WINDOW)
            tvd = tv.evaluate(bodies, env=world, controller="modular", weights=W, steps=rec_steps, arch="cpu",
                              precision="f64", record_com=True, record_decisions=True)
            s, rows = compare_world(world, bodies, labels, evo, tvr)
            s.update(compare_decisions(evo, tvd, rows))
            rerun = float(np.nanmax(np.abs(tvd.com - tvr.com[:, :rec_steps + 1])))
            if rerun != 0.0:
                print(f"[parity] WARNING: taichi_vox record_decisions run differs from the plain run "
                      f"by {rerun:.3e} in COM over the first {rec_steps} steps")
        summaries.append(s)
        all_rows += rows
        print_table(s, steps, controller)
        report_divergence(rows)
        if controller == "modular":
            report_decisions(rows)

    OUT_DIR.mkdir(parents=True, exist_ok=True)
    stem = "parity_evogym" if controller == "fixed" else f"parity_evogym_{controller}"
    meta = (f"bodies per world: {n} (seed {SEED}+world; example body + 5x5/7x7 sparse/dense), "
            f"taichi_vox arch=cpu f64; EvoGym {EVOGYM_VERSION} via {Path(venv)}")
    if controller == "modular":
        meta += (f"; modular weights: get_controller('modular').init_weights(n, "
                 f"torch.Generator().manual_seed({MODULAR_SEED}+world)), float64")
    with open(OUT_DIR / f"{stem}.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["world", "metric", "value", "target", "result"])
        for s in summaries:
            for r in table_rows(s, steps, controller):
                wr.writerow([s["world"], *r])
    (OUT_DIR / f"{stem}.md").write_text(markdown(summaries, steps, meta, controller) + "\n")
    with open(OUT_DIR / f"{stem}_bodies.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(all_rows[0]))
        wr.writeheader()
        wr.writerows(all_rows)
    print(f"\n[parity] wrote {(OUT_DIR / f'{stem}.md').relative_to(ROOT)}, {stem}.csv, {stem}_bodies.csv")
    ok = all(all(verdicts(s, controller).values()) for s in summaries)
    print(f"[parity] {controller} controller:", "PASS" if ok else "FAIL")
    return ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--venv", default=os.environ.get("TVOX_EVOGYM_VENV", str(HERE / "_venv_evogym")),
                    help="venv with evogym==2.0.0 (created when missing)")
    ap.add_argument("--bodies-per-world", type=int, default=None, help="bodies per world (default 32)")
    ap.add_argument("--steps", type=int, default=None, help="env steps per episode (default 500)")
    ap.add_argument("--controller", choices=("fixed", "modular", "both"), default="fixed",
                    help="controller to check (default fixed; modular: random research MLP weights)")
    ap.add_argument("--record-traces", action="store_true",
                    help="also write tests/data/evogym_trace_{walker,bridge}.npz")
    ap.add_argument("--quick", action="store_true", help="8 bodies per world, 100 steps (smoke run)")
    args = ap.parse_args(argv)
    n = args.bodies_per_world or (8 if args.quick else 32)
    steps = args.steps or (100 if args.quick else 500)
    if not 1 <= steps <= 500:
        ap.error("--steps must be in 1..500")

    import taichi_vox as tv

    py = ensure_venv(Path(args.venv))
    if args.record_traces:
        record_traces(py)

    workers = os.cpu_count() or 1
    controllers = CONTROLLERS if args.controller == "both" else (args.controller,)
    results = [run_controller(c, tv, py, n, steps, workers, args.venv) for c in controllers]
    ok = all(results)
    print("[parity] overall:", "PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
