"""Throughput, memory and compile-time benchmark of taichi_vox against EvoGym 2.0.0.

Usage (from the repository root)::

    python bench/throughput.py                        # full CPU table (long: hours on 2 cores)
    python bench/throughput.py --quick                # batches 1,16,64 with 100-step episodes
    python bench/throughput.py --batches 1,16,64,256:100,1024:50   # B:S = batch B, S steps
    python bench/throughput.py --device cuda          # GPU section (adds 8192, 16384 for walker 5x5)

What is measured
  * env-steps/s: for every world (walker, bridge) x controller (fixed, modular) x precision
    (f64, f32) x batch, one ``taichi_vox.evaluate`` call of the whole batch, end to end (body
    packing, weight transfer, kernels, result read-back). env-steps/s = sum(res.steps) / wall
    time, i.e. only the env steps really simulated count (an unstable robot stops early).
    Every configuration is warmed up once (same batch, 1 step) so compilation is excluded;
    a short run is repeated until ``--min-time`` seconds have passed.
  * Bodies: the 5x5 example walker body plus ``--n-random`` random valid bodies of the same
    size (seeded), cycled over the batch. ``--size 7`` uses the 7x7 analogue of the example
    body (full top two rows, an empty middle column in the rest) and random 7x7 bodies.
  * Modular controller: weights from ``get_controller('modular').init_weights(batch,
    torch.Generator().manual_seed(0))`` (made before the clock starts).
  * Memory per robot instance, in a fresh subprocess: warm up with one robot, reset the peak
    RSS counter (``echo 5 > /proc/self/clear_refs``), read RSS from ``/proc/self/statm``, run
    ``taichi_vox.evaluation.simulate`` on ``--mem-batch`` robots for ``--mem-steps`` env
    steps while keeping the returned simulation (its Taichi ndarrays) alive, read RSS again and
    VmHWM from ``/proc/self/status``. Reported: peak growth (VmHWM - RSS before) / batch; the
    note gives the live growth (statm after - before) / batch. On CUDA the device memory is
    taken from ``torch.cuda.mem_get_info`` (free before - free with the simulation alive).
    Everything but the COM trace is independent of the episode length; the trace costs
    (steps+1) x 2 x (real + 8) bytes per robot (kernel copy + float64 result), which the note
    adds for a 500-step episode.
  * Compile time, in fresh subprocesses with ``TI_OFFLINE_CACHE_FILE_PATH`` pointing at a new
    temporary directory (cold: empty cache) and then at the same directory again (warm: the
    offline cache filled by the cold run): compile = wall of the first tiny evaluate (one
    robot, steps=1; includes ``ti.init``) minus the wall of an identical second call.
    The controller kind is a runtime kernel argument, so one compile serves every controller.
  * EvoGym 2.0.0 (``bench/evogym_oracle.py`` in the venv given by ``--venv`` /
    ``TVOX_EVOGYM_VENV`` / /work/evogym_venv) on the same bodies, fixed controller, with
    ``os.cpu_count()`` worker processes, env creation included (that is what an evolutionary
    run pays per evaluation). EvoGym has no modular controller here: its speed for modular is
    taken as the fixed one (the physics dominates an EvoGym step).

Output: one table on stdout, plus CSV and markdown under ``bench/out/`` (``--out-dir``):
``throughput_<device>.csv`` and ``throughput_<device>.md`` (table, targets, notes).
"""
from __future__ import annotations

import argparse
import csv
import datetime as _dt
import gc
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ORACLE = REPO / "bench" / "evogym_oracle.py"
DEFAULT_VENV = Path("/work/evogym_venv")
WORLDS = ("walker", "bridge")
CONTROLLERS = ("fixed", "modular")
PRECISIONS = ("f64", "f32")
FULL_BATCHES = "1,16,64,256,1024,4096"
GPU_LARGE_BATCHES = (8192, 16384)
EXAMPLE_BODY_5 = np.array([
    [3, 3, 3, 3, 3],
    [3, 3, 3, 3, 3],
    [3, 3, 0, 3, 3],
    [3, 3, 0, 3, 3],
    [3, 3, 0, 3, 3],
])
# targets
CPU_RATIO_TARGET = 10.0  # CPU f64, batch >= 256, fixed: >= 10x EvoGym
MODULAR_SLOWDOWN_MAX = 2.0  # fixed / modular env-steps/s at the same batch
COLD_COMPILE_MAX_S = 20.0
WARM_COMPILE_MAX_S = 3.0
GPU_TARGET_STEPS_PER_S = 2e6  # walker 5x5, batch >= 8192


def _sync(arch: str) -> None:
    # evaluate() reads its results back to host numpy, so it is already synchronous; this is
    # only a guard for the CUDA timings.
    if arch == "cuda":
        try:
            import taichi as ti

            ti.sync()
        except Exception:
            pass


# ----------------------------------------------------------------------------- bodies
def example_body(size: int) -> np.ndarray:
    if size == 5:
        return EXAMPLE_BODY_5.copy()
    body = np.full((size, size), 3, dtype=np.int64)
    body[2:, size // 2] = 0
    return body


def make_bodies(size: int, n_random: int, seed: int = 0) -> list[np.ndarray]:
    from taichi_vox.envs.bodies import body_problem

    rng = np.random.default_rng(seed)
    probs = np.array([0.15, 0.15, 0.2, 0.25, 0.25])  # empty, rigid, soft, H actuator, V actuator
    bodies = [example_body(size)]
    while len(bodies) < 1 + n_random:
        cand = rng.choice(5, size=(size, size), p=probs).astype(np.int64)
        if body_problem(cand) is None:
            bodies.append(cand)
    return bodies


def cycled(bodies: list[np.ndarray], n: int) -> list[np.ndarray]:
    return [bodies[i % len(bodies)] for i in range(n)]


def parse_batches(spec: str, default_steps: int) -> list[tuple[int, int]]:
    """'1,16,256:100' -> [(1, default), (16, default), (256, 100)]."""
    out = []
    for item in spec.split(","):
        item = item.strip()
        if not item:
            continue
        if ":" in item:
            b, s = item.split(":", 1)
            out.append((int(b), int(s)))
        else:
            out.append((int(item), default_steps))
    for b, s in out:
        if b < 1 or not 1 <= s <= 500:
            raise SystemExit(f"bad batch spec {spec!r}: batch >= 1 and 1 <= steps <= 500 needed")
    return out


# ----------------------------------------------------------------------------- proc readers
# (also used by bench/worlds_throughput.py, in both Pythons: stdlib only)
def statm_rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def status_kib(key: str) -> int | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def reset_peak_rss() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


# ----------------------------------------------------------------------------- child modes
def _weights(controller: str, n: int):
    if controller != "modular":
        return None
    import torch

    from taichi_vox.controllers import get_controller

    return get_controller("modular").init_weights(n, torch.Generator().manual_seed(0))


def child_compile(args) -> dict:
    """Runs in a fresh process whose TI_OFFLINE_CACHE_FILE_PATH the parent has set."""
    t0 = time.perf_counter()
    import taichi_vox as tv

    t_import = time.perf_counter() - t0
    bodies = make_bodies(args.size, 0)
    t1 = time.perf_counter()
    tv.evaluate(bodies, env=args.world, controller="fixed", steps=1, arch=args.arch,
                precision=args.precision_one)
    _sync(args.arch)
    first = time.perf_counter() - t1
    runs = []
    for _ in range(3):
        t2 = time.perf_counter()
        tv.evaluate(bodies, env=args.world, controller="fixed", steps=1, arch=args.arch,
                    precision=args.precision_one)
        _sync(args.arch)
        runs.append(time.perf_counter() - t2)
    run = min(runs)
    return dict(import_s=t_import, first_s=first, run_s=run, compile_s=first - run,
                cache=os.environ.get("TI_OFFLINE_CACHE_FILE_PATH", ""))


def child_memory(args) -> dict:
    import taichi_vox as tv
    from taichi_vox import evaluation

    bodies_all = make_bodies(args.size, args.n_random)
    B, S = args.mem_batch, args.mem_steps
    bodies = cycled(bodies_all, B)
    w = _weights(args.controller_one, B)
    w1 = _weights(args.controller_one, 1)
    # warm up: runtime, compile, first allocations
    tv.evaluate(bodies[:1], env=args.world, controller=args.controller_one, weights=w1, steps=1,
                arch=args.arch, precision=args.precision_one)
    _sync(args.arch)
    cuda_free0 = None
    if args.arch == "cuda":
        import torch

        torch.cuda.synchronize()
        cuda_free0 = torch.cuda.mem_get_info()[0]
    gc.collect()
    cleared = reset_peak_rss()
    rss0 = statm_rss_bytes()
    hwm0 = status_kib("VmHWM")
    simulate = getattr(evaluation, "simulate", None)
    t0 = time.perf_counter()
    if simulate is not None:
        res, sim = simulate(bodies, env=args.world, controller=args.controller_one, steps=S,
                            arch=args.arch, precision=args.precision_one, weights=w)
    else:  # pragma: no cover - older API: nothing stays alive after the call
        res, sim = tv.evaluate(bodies, env=args.world, controller=args.controller_one, steps=S,
                               arch=args.arch, precision=args.precision_one, weights=w), None
    _sync(args.arch)
    wall = time.perf_counter() - t0
    rss1 = statm_rss_bytes()
    hwm1 = status_kib("VmHWM")
    cuda_free1 = None
    if args.arch == "cuda":
        import torch

        torch.cuda.synchronize()
        cuda_free1 = torch.cuda.mem_get_info()[0]
    out = dict(batch=B, steps=S, rss0=rss0, rss1=rss1, hwm0_kib=hwm0, hwm1_kib=hwm1,
               peak_reset=cleared, kept_sim=sim is not None, wall_s=wall,
               steps_simulated=int(np.sum(res.steps)))
    if cuda_free0 is not None:
        out["cuda_used_bytes"] = int(cuda_free0 - cuda_free1)
    del sim
    return out


def run_child(mode: str, args, extra: list[str], env: dict | None = None, timeout: float = 1800):
    cmd = [sys.executable, str(Path(__file__).resolve()), "--_child", mode,
           "--size", str(args.size), "--n-random", str(args.n_random), *extra]
    full_env = dict(os.environ)
    full_env.setdefault("PYTHONPATH", "")
    full_env["PYTHONPATH"] = str(REPO) + (os.pathsep + full_env["PYTHONPATH"] if full_env["PYTHONPATH"] else "")
    if env:
        full_env.update(env)
    proc = subprocess.run(cmd, capture_output=True, text=True, env=full_env, cwd=str(REPO),
                          timeout=timeout)
    for line in reversed(proc.stdout.strip().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise RuntimeError(f"child {mode} failed (rc {proc.returncode}): {proc.stderr.strip()[-2000:]}")


# ----------------------------------------------------------------------------- measurements
@dataclass
class Row:
    section: str
    world: str = ""
    controller: str = ""
    precision: str = ""
    batch: str = ""
    steps: str = ""
    value: float = float("nan")
    unit: str = ""
    ratio: float | None = None
    note: str = ""


def measure_throughput(bodies, world, controller, precision, batch, steps, arch, min_time):
    import taichi_vox as tv

    bs = cycled(bodies, batch)
    w = _weights(controller, batch)
    # warm-up: compile (if not cached) and first allocation at this batch size
    tv.evaluate(bs, env=world, controller=controller, weights=w, steps=1, arch=arch, precision=precision)
    _sync(arch)
    total_steps, total_wall, reps = 0, 0.0, 0
    while True:
        t0 = time.perf_counter()
        res = tv.evaluate(bs, env=world, controller=controller, weights=w, steps=steps, arch=arch,
                          precision=precision)
        _sync(arch)
        total_wall += time.perf_counter() - t0
        total_steps += int(np.sum(res.steps))
        reps += 1
        if total_wall >= min_time or reps >= 20:
            break
    return total_steps / total_wall, total_steps / reps / batch, reps, total_wall


def resolve_venv_python(arg: str | None) -> Path | None:
    cand = arg or os.environ.get("TVOX_EVOGYM_VENV") or str(DEFAULT_VENV)
    p = Path(cand)
    if p.is_dir():
        p = p / "bin" / "python"
    return p if p.exists() else None


def measure_evogym(py: Path, bodies, world, steps, workers) -> dict:
    n = max(len(bodies), 4 * workers)
    bs = cycled(bodies, n)
    arr = np.empty(n, dtype=object)
    for i, b in enumerate(bs):
        arr[i] = b
    with tempfile.TemporaryDirectory(prefix="tvox_evogym_") as d:
        job, res = Path(d) / "job.npz", Path(d) / "res.npz"
        np.savez(job, bodies=arr, env=world, steps=steps)
        proc = subprocess.run([str(py), str(ORACLE), str(job), str(res), "--workers", str(workers)],
                              capture_output=True, text=True, timeout=3600)
        if proc.returncode != 0 or not res.exists():
            raise RuntimeError(f"evogym_oracle failed (rc {proc.returncode}): {proc.stderr.strip()[-1500:]}")
        r = np.load(res, allow_pickle=True)
        per_proc = float(np.sum(r["steps_simulated"]) / np.sum(r["body_wall_s"]))
        return dict(steps_per_s=float(r["env_steps_per_s"]), n=n, workers=int(r["workers"]),
                    wall=float(r["wall_s"]), per_process=per_proc,
                    mean_steps=float(np.mean(r["steps_simulated"])))


# ----------------------------------------------------------------------------- formatting
def fmt_value(row: Row) -> str:
    v = row.value
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "n/a"
    if row.unit == "env-steps/s":
        return f"{v:,.0f}"
    if row.unit == "s":
        return f"{v:.2f}"
    if row.unit.startswith("KiB"):
        return f"{v:,.1f}"
    return f"{v:g}"


def fmt_ratio(r) -> str:
    return "" if r is None or np.isnan(r) else f"{r:.2f}x"


HEADER = ["section", "world", "controller", "precision", "batch", "steps", "value", "unit",
          "ratio_vs_evogym", "note"]


def table_cells(rows):
    return [[r.section, r.world, r.controller, r.precision, str(r.batch), str(r.steps), fmt_value(r),
             r.unit, fmt_ratio(r.ratio), r.note] for r in rows]


def text_table(rows) -> str:
    cells = table_cells(rows)
    widths = [max(len(h), *(len(c[i]) for c in cells)) if cells else len(h) for i, h in enumerate(HEADER)]
    right = {4, 5, 6, 8}

    def line(vals):
        return "  ".join((v.rjust(w) if i in right else v.ljust(w)) for i, (v, w) in
                         enumerate(zip(vals, widths))).rstrip()

    out = [line(HEADER), line(["-" * w for w in widths])]
    out += [line(c) for c in cells]
    return "\n".join(out)


def md_table(rows) -> str:
    cells = table_cells(rows)
    out = ["| " + " | ".join(HEADER) + " |", "|" + "|".join("---" for _ in HEADER) + "|"]
    out += ["| " + " | ".join(c.replace("|", "/") for c in row) + " |" for row in cells]
    return "\n".join(out)


# ----------------------------------------------------------------------------- main
def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", choices=("cpu", "cuda"), default="cpu", help="taichi_vox arch (default cpu)")
    ap.add_argument("--batches", default=None,
                    help=f"comma list of batch sizes, B or B:STEPS (default {FULL_BATCHES}; "
                         "with --device cuda 8192,16384 are added for walker 5x5)")
    ap.add_argument("--steps", type=int, default=None, help="env steps per episode (default 500)")
    ap.add_argument("--quick", action="store_true", help="batches 1,16,64 with 100-step episodes")
    ap.add_argument("--size", type=int, default=5, choices=(5, 7), help="body side (default 5)")
    ap.add_argument("--n-random", type=int, default=3, help="random bodies besides the example (default 3)")
    ap.add_argument("--worlds", default=",".join(WORLDS))
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--precisions", default=",".join(PRECISIONS))
    ap.add_argument("--min-time", type=float, default=1.0,
                    help="repeat a configuration until this many seconds were timed (default 1)")
    ap.add_argument("--mem-batch", type=int, default=None, help="robots in the memory run (default 1024, quick 256)")
    ap.add_argument("--mem-steps", type=int, default=10, help="env steps in the memory run (default 10)")
    ap.add_argument("--skip", default="", help="comma list of parts to skip: compile,memory,evogym,throughput")
    ap.add_argument("--no-gpu-large", action="store_true", help="do not add batches 8192,16384 on cuda")
    ap.add_argument("--venv", default=None, help="EvoGym venv (dir or python); default $TVOX_EVOGYM_VENV "
                                                 f"or {DEFAULT_VENV}")
    ap.add_argument("--evogym-workers", type=int, default=None, help="default os.cpu_count()")
    ap.add_argument("--evogym-once", action="store_true",
                    help="measure EvoGym once per world at the start (default: also between every two "
                         "throughput rows of a world, each row's ratio against the mean of the EvoGym runs "
                         "just before and just after it -- machine speed drifts)")
    ap.add_argument("--out-dir", default=str(REPO / "bench" / "out"))
    ap.add_argument("--_child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--world", default="walker", help=argparse.SUPPRESS)
    ap.add_argument("--arch", default="cpu", help=argparse.SUPPRESS)
    ap.add_argument("--precision-one", default="f64", help=argparse.SUPPRESS)
    ap.add_argument("--controller-one", default="fixed", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.steps is None:
        args.steps = 100 if args.quick else 500
    if args.batches is None:
        args.batches = "1,16,64" if args.quick else FULL_BATCHES
    if args.mem_batch is None:
        args.mem_batch = 256 if args.quick else 1024
    return args


def _split(s):
    return [x.strip() for x in s.split(",") if x.strip()]


def cuda_available() -> tuple[bool, str]:
    try:
        import torch

        if torch.cuda.is_available():
            return True, torch.cuda.get_device_name(0)
        return False, "torch.cuda.is_available() is False"
    except Exception as exc:  # pragma: no cover
        return False, f"torch import failed: {exc}"


def main(argv=None) -> int:
    args = parse_args(argv)
    if args._child == "compile":
        print(json.dumps(child_compile(args)))
        return 0
    if args._child == "memory":
        print(json.dumps(child_memory(args)))
        return 0

    arch = args.device
    dev_name = platform.processor() or platform.machine()
    if arch == "cuda":
        ok, why = cuda_available()
        if not ok:
            print(f"NOTICE: --device cuda requested but no CUDA device is available ({why}); "
                  "GPU section skipped.")
            return 0
        dev_name = why
    skip = set(_split(args.skip))
    worlds, controllers, precisions = _split(args.worlds), _split(args.controllers), _split(args.precisions)
    batches = parse_batches(args.batches, args.steps)
    large_extra = []
    if arch == "cuda" and args.size == 5 and not args.no_gpu_large:
        have = {b for b, _ in batches}
        large_extra = [(b, args.steps) for b in GPU_LARGE_BATCHES if b not in have]
    cpu_count = os.cpu_count() or 1
    workers = args.evogym_workers or cpu_count
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    command = "python bench/throughput.py " + " ".join(sys.argv[1:] if argv is None else argv)

    def log(msg):
        print(f"[{time.perf_counter() - started:7.1f}s] {msg}", file=sys.stderr, flush=True)

    rows: list[Row] = []
    compile_res: dict = {}
    evo: dict = {}
    thr: dict = {}
    ratios: dict = {}
    notes: list[str] = []
    bodies = make_bodies(args.size, args.n_random)
    notes.append(f"bodies: {len(bodies)} distinct {args.size}x{args.size} (example + {args.n_random} random, "
                 "seed 0), cycled over the batch")

    def add(row: Row):
        rows.append(row)
        emit()

    def emit(final: bool = False):
        """Targets from what is measured so far; write CSV + markdown (and print when final)."""
        targets: list[str] = []

        def verdict(ok):
            return "PASS" if ok else "FAIL"

        if arch == "cpu":
            for world in worlds:
                big = {b: v for (w, c, p, b), v in ratios.items()
                       if w == world and c == "fixed" and p == "f64" and b >= 256}
                if world not in evo:
                    targets.append(f"CPU f64 fixed batch>=256 >= {CPU_RATIO_TARGET:g}x EvoGym [{world}]: n/a (no EvoGym baseline)")
                elif not big:
                    targets.append(f"CPU f64 fixed batch>=256 >= {CPU_RATIO_TARGET:g}x EvoGym [{world}]: n/a (no batch >= 256 measured)")
                else:
                    worst_b = min(big, key=big.get)
                    r = big[worst_b]
                    targets.append(f"CPU f64 fixed batch>=256 >= {CPU_RATIO_TARGET:g}x EvoGym [{world}]: {verdict(r >= CPU_RATIO_TARGET)}"
                                   f" (worst {r:.2f}x at batch {worst_b}; best {max(big.values()):.2f}x)")
        else:
            for prec in precisions:
                big = {b: v for (w, c, p, b), v in thr.items()
                       if w == "walker" and c == "fixed" and p == prec and b >= 8192}
                if not big:
                    targets.append(f"GPU walker 5x5 fixed {prec} batch>=8192 >= {GPU_TARGET_STEPS_PER_S:.0e} env-steps/s: n/a")
                else:
                    best_b = max(big, key=big.get)
                    targets.append(f"GPU walker 5x5 fixed {prec} batch>=8192 >= {GPU_TARGET_STEPS_PER_S:.0e} env-steps/s: "
                                   f"{verdict(big[best_b] >= GPU_TARGET_STEPS_PER_S)} (best {big[best_b]:,.0f} at batch {best_b})")
        pairs = [(k, thr[k], thr.get((k[0], "fixed", k[2], k[3]))) for k in thr if k[1] == "modular"]
        pairs = [(k, m, f) for k, m, f in pairs if f]
        if pairs:
            worst = max(pairs, key=lambda t: t[2] / t[1])
            slow = worst[2] / worst[1]
            targets.append(f"modular within {MODULAR_SLOWDOWN_MAX:g}x of fixed (same world/precision/batch): "
                           f"{verdict(slow <= MODULAR_SLOWDOWN_MAX)} (worst fixed/modular {slow:.2f} at "
                           f"{worst[0][0]} {worst[0][2]} batch {worst[0][3]})")
        for label, limit in (("cold", COLD_COMPILE_MAX_S), ("warm", WARM_COMPILE_MAX_S)):
            vals = {p: v for (lab, p), v in compile_res.items() if lab == label and not np.isnan(v)}
            if vals:
                worst_p = max(vals, key=vals.get)
                targets.append(f"{label} compile <= {limit:g} s: {verdict(vals[worst_p] <= limit)} "
                               f"(worst {vals[worst_p]:.2f} s, {worst_p})")

        all_notes = notes + [
            "env-steps/s = sum(res.steps) / wall of one end-to-end evaluate() of the batch; warm-up excluded",
            "ratio = taichi_vox env-steps/s / EvoGym env-steps/s of the same world (EvoGym at "
            f"{args.steps} steps, {workers} worker processes = os.cpu_count(); modular uses the fixed EvoGym speed)"
            + ("" if args.evogym_once else "; EvoGym is re-measured between every two rows of a world and a row's "
               "ratio uses the mean of the EvoGym runs just before and after it (the 'evogym' rows are the "
               "first of these)"),
            "compile = first tiny evaluate (1 robot, 1 step, incl. ti.init) - its run time, fresh process, "
            "TI_OFFLINE_CACHE_FILE_PATH = new temp dir (cold), same dir again (warm)",
            f"memory = (VmHWM after - statm RSS before) / batch in a fresh process after a 1-robot warm-up "
            f"(peak counter reset via /proc/self/clear_refs), {args.mem_steps}-step episode",
        ]
        try:
            load = os.getloadavg()
            load_s = f"load avg {load[0]:.2f}/{load[1]:.2f}/{load[2]:.2f}"
        except OSError:
            load_s = ""
        try:
            import taichi

            ti_v = ".".join(map(str, taichi.__version__))
        except Exception:
            ti_v = "?"
        header = (f"taichi_vox throughput ({arch}: {dev_name}; {cpu_count} CPUs; {load_s}; taichi {ti_v}; "
                  f"{_dt.datetime.now().isoformat(timespec='seconds')})\ncommand: {command}")
        if not final:
            header += "\n[PARTIAL: run still in progress or interrupted]"
        text = header + "\n\n" + text_table(rows) + "\n\nTargets:\n" + "\n".join("  " + t for t in targets) \
            + "\n\nNotes:\n" + "\n".join("  - " + n for n in all_notes)
        if final:
            print(text)
        stem = out_dir / f"throughput_{arch}"
        with open(stem.with_suffix(".csv"), "w", newline="") as f:
            wr = csv.writer(f)
            wr.writerow(HEADER)
            for r in rows:
                wr.writerow([r.section, r.world, r.controller, r.precision, r.batch, r.steps,
                             "" if r.value is None or np.isnan(r.value) else f"{r.value:.6g}", r.unit,
                             "" if r.ratio is None else f"{r.ratio:.4g}", r.note])
        md = (f"# taichi_vox throughput ({arch})\n\n{header.replace(chr(10), '  ' + chr(10))}\n\n{md_table(rows)}\n\n"
              "## Targets\n\n" + "\n".join(f"- {t}" for t in targets) + "\n\n## Notes\n\n"
              + "\n".join(f"- {n}" for n in all_notes) + "\n")
        stem.with_suffix(".md").write_text(md)
        if final:
            log(f"wrote {stem.with_suffix('.csv')} and {stem.with_suffix('.md')}")

    # --- compile (fresh processes first, before anything else loads the machine)
    if "compile" not in skip:
        for prec in precisions:
            cache = tempfile.mkdtemp(prefix="tvox_ticache_")
            try:
                for label in ("cold", "warm"):
                    log(f"compile {label} {prec} ...")
                    try:
                        r = run_child("compile", args, ["--arch", arch, "--precision-one", prec, "--world", "walker"],
                                      env={"TI_OFFLINE_CACHE_FILE_PATH": cache})
                        compile_res[(label, prec)] = r["compile_s"]
                        add(Row(f"compile {label}", "walker", "any", prec, "1", "1", r["compile_s"], "s",
                                        note=f"first call {r['first_s']:.2f} s - run {r['run_s'] * 1e3:.1f} ms; "
                                             f"import {r['import_s']:.1f} s excluded"))
                    except Exception as exc:
                        add(Row(f"compile {label}", "walker", "any", prec, "1", "1", float("nan"), "s",
                                        note=f"failed: {str(exc)[:120]}"))
            finally:
                shutil.rmtree(cache, ignore_errors=True)

    # --- EvoGym baseline
    py = None
    if "evogym" not in skip:
        py = resolve_venv_python(args.venv)
        if py is None:
            print("NOTICE: EvoGym venv not found (--venv / TVOX_EVOGYM_VENV / /work/evogym_venv); "
                  "EvoGym baseline and ratios skipped.", file=sys.stderr)
            notes.append("EvoGym baseline skipped: venv not found")
        else:
            for world in worlds:
                log(f"evogym {world} ({workers} workers) ...")
                try:
                    e = measure_evogym(py, bodies, world, args.steps, workers)
                    evo[world] = e["steps_per_s"]
                    add(Row("evogym", world, "fixed", "f64", str(e["n"]), str(args.steps), e["steps_per_s"],
                                    "env-steps/s", 1.0,
                                    note=f"{e['workers']} workers, env creation incl.; "
                                         f"{e['per_process']:.0f}/s per process; mean {e['mean_steps']:.0f} steps"))
                except Exception as exc:
                    add(Row("evogym", world, "fixed", "f64", "", str(args.steps), float("nan"), "env-steps/s",
                                    note=f"failed: {str(exc)[:120]}"))

    # --- throughput
    if "throughput" not in skip:
        import taichi_vox  # noqa: F401 -- imported before timing

        for world in worlds:
            wb = batches + (large_extra if world == "walker" else [])
            for controller in controllers:
                for prec in precisions:
                    for batch, steps in wb:
                        log(f"throughput {world} {controller} {prec} batch {batch} steps {steps} ...")
                        try:
                            sps, mean_steps, reps, wall = measure_throughput(
                                bodies, world, controller, prec, batch, steps, arch, args.min_time)
                        except Exception as exc:
                            add(Row(arch, world, controller, prec, str(batch), str(steps), float("nan"),
                                            "env-steps/s", note=f"failed: {str(exc)[:120]}"))
                            continue
                        thr[(world, controller, prec, batch)] = sps
                        ratio = None
                        base_note = ""
                        if world in evo:
                            before = evo[world]
                            base = before
                            if not args.evogym_once and py is not None:
                                try:
                                    after = measure_evogym(py, bodies, world, args.steps, workers)["steps_per_s"]
                                    evo[world] = after  # the next row's "before"
                                    base = (before + after) / 2
                                    base_note = f"; EvoGym {before:.0f} before, {after:.0f} after"
                                except Exception as exc:
                                    base_note = f"; EvoGym re-measure failed ({str(exc)[:60]})"
                            ratio = sps / base
                            ratios[(world, controller, prec, batch)] = ratio
                        note = f"{reps} rep(s), {wall:.1f} s; mean {mean_steps:.0f} steps/robot{base_note}"
                        if steps != args.steps:
                            note += f"; reduced to {steps}-step episodes"
                        if controller == "modular" and ratio is not None:
                            note += "; EvoGym modular := fixed"
                        add(Row(arch, world, controller, prec, str(batch), str(steps), sps,
                                        "env-steps/s", ratio, note))

    # --- memory
    if "memory" not in skip:
        for world in worlds:
            for prec in precisions:
                log(f"memory {world} {prec} batch {args.mem_batch} ...")
                try:
                    m = run_child("memory", args, ["--arch", arch, "--precision-one", prec, "--world", world,
                                                   "--controller-one", "fixed",
                                                   "--mem-batch", str(args.mem_batch),
                                                   "--mem-steps", str(args.mem_steps)])
                except Exception as exc:
                    add(Row("memory", world, "fixed", prec, str(args.mem_batch), str(args.mem_steps),
                                    float("nan"), "KiB/robot", note=f"failed: {str(exc)[:120]}"))
                    continue
                B = m["batch"]
                live = (m["rss1"] - m["rss0"]) / B / 1024
                peak = (m["hwm1_kib"] * 1024 - m["rss0"]) / B / 1024 if m["peak_reset"] and m["hwm1_kib"] else live
                real = 8 if prec == "f64" else 4
                trace_extra = (500 - m["steps"]) * 2 * (real + 8) / 1024
                note = (f"host peak RSS growth; live {live:.1f} KiB/robot; +{trace_extra:.1f} KiB for a "
                        f"500-step COM trace")
                if not m["peak_reset"]:
                    note += "; VmHWM reset unavailable: live value shown"
                add(Row("memory", world, "fixed", prec, str(B), str(m["steps"]), peak, "KiB/robot", note=note))
                if "cuda_used_bytes" in m:
                    add(Row("memory", world, "fixed", prec, str(B), str(m["steps"]),
                                    m["cuda_used_bytes"] / B / 1024, "KiB/robot (GPU)",
                                    note="cudaMemGetInfo: free before - free with the simulation alive"))

    emit(final=True)
    return 0

if __name__ == "__main__":
    sys.exit(main())
