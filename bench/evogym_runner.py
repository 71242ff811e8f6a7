"""What the EvoGym oracles that run one job row per child process share
(``bench/evogym_world_oracle.py``, ``bench/evogym_task_oracle.py``): the JOB.npz format (reading
and writing), the child that runs one row, the scheduler that runs the rows K at a time with a
timeout and turns a Python exception, a crash or a timeout into that row's ``status`` /
``message``, and the common columns of RESULT.npz.

Runs in the EvoGym venv next to those scripts (importable because a script's own folder is on
``sys.path``): the module imports only the standard library and numpy, never taichi_vox; only
:func:`run_rows` imports gymnasium and evogym (before forking, so that every child starts warm).

JOB.npz (plain arrays, no pickles: the two sides run different numpy versions)
  * ``tasks`` (N,) str gymnasium ids; ``bodies`` (N, Hmax, Wmax) int with ``body_shapes`` (N, 2):
    body i is the top-left ``h x w`` block (row 0 = top, EvoGym's matrix convention);
  * ``steps`` (N,) int; ``actions`` (N, Smax, Amax) float (first n_actuators columns and first
    ``steps`` rows used, in EvoGym's actuator order);
  * ``seeds`` (N,) int (optional, default 0);
  * optional ``conn_counts`` (N,) int (-1: None = full connectivity; k >= 0: k connections) and
    ``connections`` (2, sum k) int (row i's block in row order, EvoGym's format); optional
    ``labels`` (N,) str;
  * any further per-row columns a script asks :func:`load_job` for (e.g. ``perturb_dx``).
"""
from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import tempfile
import time
import traceback
from typing import Callable

import numpy as np

STATUSES = ("ok", "error", "crash", "timeout")


# ----------------------------------------------------------------------------- job I/O
def write_job(path: str, rows: list[dict], **columns) -> None:
    """Write a JOB.npz from dicts with keys task, body (h, w), steps, actions (steps, n_act) and
    optional seed, connections ((2, k) or None), label; `columns`: further per-row arrays a
    script's oracle reads (stored under their names)."""
    N = len(rows)
    H = max(np.asarray(r["body"]).shape[0] for r in rows)
    W = max(np.asarray(r["body"]).shape[1] for r in rows)
    S = max(int(r["steps"]) for r in rows)
    A = max(max(np.asarray(r["actions"]).shape[1] for r in rows), 1)
    bodies = np.zeros((N, H, W), dtype=np.int64)
    actions = np.ones((N, S, A))
    conns, counts = [], []
    for i, r in enumerate(rows):
        b = np.asarray(r["body"], dtype=np.int64)
        bodies[i, :b.shape[0], :b.shape[1]] = b
        a = np.asarray(r["actions"], dtype=np.float64)
        actions[i, :a.shape[0], :a.shape[1]] = a
        c = r.get("connections")
        if c is None:
            counts.append(-1)
        else:
            c = np.asarray(c, dtype=np.int64).reshape(2, -1)
            counts.append(c.shape[1])
            conns.append(c)
    np.savez(path, tasks=np.array([r["task"] for r in rows]), bodies=bodies,
             body_shapes=np.array([np.asarray(r["body"]).shape for r in rows], dtype=np.int64),
             steps=np.array([int(r["steps"]) for r in rows], dtype=np.int64), actions=actions,
             seeds=np.array([int(r.get("seed", 0)) for r in rows], dtype=np.int64),
             labels=np.array([str(r.get("label", "")) for r in rows]),
             conn_counts=np.array(counts, dtype=np.int64),
             connections=np.concatenate(conns, axis=1) if conns else np.zeros((2, 0), dtype=np.int64), **columns)


def load_job(path: str, **optional: tuple[type, object]) -> list[dict]:
    """The rows of a JOB.npz as dicts (index, task, body, connections, steps, actions, seed, label).

    ``optional``: further per-row columns, ``name=(float or int, default)``: read (broadcast to N
    rows) when the job has them, else ``default`` for every row."""
    job = np.load(path, allow_pickle=False)
    tasks = [str(t) for t in job["tasks"]]
    N = len(tasks)
    bodies = np.asarray(job["bodies"])
    shapes = np.asarray(job["body_shapes"]) if "body_shapes" in job.files else np.tile(bodies.shape[1:], (N, 1))
    steps = np.broadcast_to(np.asarray(job["steps"], dtype=np.int64), (N,))
    actions = np.asarray(job["actions"], dtype=np.float64)
    seeds = np.broadcast_to(np.asarray(job["seeds"], dtype=np.int64), (N,)) if "seeds" in job.files \
        else np.zeros(N, dtype=np.int64)
    labels = [str(x) for x in job["labels"]] if "labels" in job.files else [""] * N
    extra = {}
    for key, (kind, default) in optional.items():
        dtype = np.float64 if kind is float else np.int64
        extra[key] = (kind, np.broadcast_to(np.asarray(job[key], dtype=dtype), (N,)) if key in job.files
                      else np.full(N, default, dtype=dtype))
    if bodies.shape[0] != N or actions.shape[0] != N or shapes.shape != (N, 2):
        raise ValueError(f"job rows disagree: {N} tasks, bodies {bodies.shape}, shapes {shapes.shape}, "
                         f"actions {actions.shape}")
    if actions.shape[1] < steps.max():
        raise ValueError(f"actions hold {actions.shape[1]} steps, the job asks for {steps.max()}")
    conns = [None] * N
    if "conn_counts" in job.files:
        counts = np.asarray(job["conn_counts"], dtype=np.int64)
        flat = np.asarray(job["connections"], dtype=np.int64).reshape(2, -1)
        off = 0
        for i, k in enumerate(counts):
            if k >= 0:
                conns[i] = flat[:, off:off + k].copy()
                off += k
        if off != flat.shape[1]:
            raise ValueError(f"conn_counts sum to {off}, connections has {flat.shape[1]} columns")
    rows = []
    for i in range(N):
        h, w = (int(v) for v in shapes[i])
        row = dict(index=i, task=tasks[i], body=np.asarray(bodies[i, :h, :w], dtype=np.int64),
                   connections=conns[i], steps=int(steps[i]), actions=actions[i, :int(steps[i])],
                   seed=int(seeds[i]), label=labels[i])
        row.update({key: kind(col[i]) for key, (kind, col) in extra.items()})
        rows.append(row)
    return rows


# ----------------------------------------------------------------------------- one row per child
def _child(rollout_row: Callable[[dict], dict], row: dict, out_path: str, log_path: str) -> None:
    """Child process body: silence stdout (EvoGym's C++ side prints), log stderr, write the row's
    result (``rollout_row(row)`` plus status, message, row_wall_s) to ``out_path``."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(log, 2)
    t0 = time.perf_counter()
    try:
        rec = rollout_row(row)
        rec.update(status="ok", message="")
    except Exception as exc:  # reported per row, not fatal
        rec = dict(status="error", message=f"{type(exc).__name__}: {exc}")
        traceback.print_exc()
    rec["row_wall_s"] = time.perf_counter() - t0
    tmp = out_path + ".tmp.npz"
    np.savez(tmp, **rec)
    os.replace(tmp, out_path)
    sys.stderr.flush()
    os._exit(0)  # skip interpreter teardown (EvoGym objects' destructors)


def signal_name(code: int) -> str:
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


def _finished(p, elapsed: float, timeout: float, out: str, log: str) -> dict:
    """The record of a child that has ended (or is killed now, past ``timeout``)."""
    if p.is_alive():
        p.kill()
        p.join()
        rec = dict(status="timeout", message=f"killed after {timeout:g} s", row_wall_s=elapsed)
    else:
        p.join()
        if os.path.exists(out):
            with np.load(out, allow_pickle=False) as z:
                rec = {k: z[k] for k in z.files}
            rec["status"], rec["message"] = str(rec["status"]), str(rec["message"])
        else:
            why = signal_name(p.exitcode) if p.exitcode < 0 else f"exit code {p.exitcode}"
            tail = ""
            if os.path.exists(log):
                with open(log, errors="replace") as f:
                    tail = " | ".join(f.read().strip().splitlines()[-3:])
            rec = dict(status="crash", message=f"child died ({why}) without a result"
                       + (f"; stderr: {tail}" if tail else ""), row_wall_s=elapsed)
    rec["exitcode"] = p.exitcode if p.exitcode is not None else -9
    return rec


def run_rows(rows: list[dict], rollout_row: Callable[[dict], dict], workers: int, timeout: float, *,
             tag: str, label_width: int, describe_ok: Callable[[dict], str], quiet: bool = False,
             tmp_prefix: str = "evogym_oracle_") -> tuple[list[dict], float]:
    """Run ``rollout_row(row)`` for every row, each in its own forked child, at most ``workers``
    at a time, each killed after ``timeout`` s. Returns (one record per row, wall seconds).

    Every finished row is reported on stderr (only those not "ok" when ``quiet``) as
    ``[tag] row i task label status seconds  what``, ``what`` being ``describe_ok(rec)`` for an
    ok row and the message otherwise."""
    import gymnasium  # noqa: F401  (imported before forking: children start warm)
    import evogym.envs  # noqa: F401

    ctx = mp.get_context("fork")
    N = len(rows)
    recs: list[dict | None] = [None] * N
    pending, running = list(range(N)), {}
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=tmp_prefix) as tmp:
        while pending or running:
            while pending and len(running) < workers:
                i = pending.pop(0)
                out, log = os.path.join(tmp, f"row{i}.npz"), os.path.join(tmp, f"row{i}.log")
                p = ctx.Process(target=_child, args=(rollout_row, rows[i], out, log), daemon=True)
                p.start()
                running[i] = (p, time.perf_counter(), out, log)
            time.sleep(0.01)
            for i in list(running):
                p, t0, out, log = running[i]
                elapsed = time.perf_counter() - t0
                if p.is_alive() and elapsed <= timeout:
                    continue
                rec = recs[i] = _finished(p, elapsed, timeout, out, log)
                del running[i]
                if not quiet or rec["status"] != "ok":
                    r = rows[i]
                    extra = describe_ok(rec) if rec["status"] == "ok" else rec["message"]
                    print(f"[{tag}] row {i:3d} {r['task']:22s} {r['label']:{label_width}s} {rec['status']:7s} "
                          f"{float(rec['row_wall_s']):6.2f} s  {extra}", file=sys.stderr, flush=True)
    return recs, time.perf_counter() - t_start


# ----------------------------------------------------------------------------- result I/O
def result_columns(recs: list[dict], wall: float, workers: int, timeout: float) -> dict:
    """RESULT.npz's columns every such oracle writes: ``status``, ``message``, ``exitcode``,
    ``row_wall_s`` (N,) and the scalars ``wall_s``, ``workers``, ``timeout_s``, ``evogym_version``."""
    out = dict(
        status=np.array([r["status"] for r in recs]), message=np.array([r["message"] for r in recs]),
        exitcode=np.array([int(r["exitcode"]) for r in recs], dtype=np.int64),
        row_wall_s=np.array([float(r["row_wall_s"]) for r in recs]),
        wall_s=np.float64(wall), workers=np.int64(workers), timeout_s=np.float64(timeout),
    )
    try:
        import importlib.metadata as md
        out["evogym_version"] = np.array(md.version("evogym"))
    except Exception:
        out["evogym_version"] = np.array("unknown")
    return out


def add_per_row(out: dict, recs: list[dict], keys) -> None:
    """``out[f"{key}_{i}"] = recs[i][key]`` for every key and every row that finished ok."""
    for i, r in enumerate(recs):
        if r["status"] == "ok":
            for key in keys:
                out[f"{key}_{i}"] = r[key]


def write_result(path: str, out: dict) -> None:
    """Write RESULT.npz (compressed) atomically: a reader never sees a half-written file."""
    tmp = path + ".tmp.npz"
    np.savez_compressed(tmp, **out)
    os.replace(tmp, path)


def status_counts(status: np.ndarray) -> dict[str, int]:
    return {s: int((status == s).sum()) for s in STATUSES}


def add_job_arguments(ap, *, optional: bool = False) -> None:
    """JOB, RESULT (``nargs="?"`` when ``optional``), --workers, --timeout, --quiet."""
    nargs = "?" if optional else None
    ap.add_argument("job", nargs=nargs, help="input .npz (tasks, bodies, body_shapes, steps, actions, seeds, ...)")
    ap.add_argument("result", nargs=nargs, help="output .npz")
    ap.add_argument("--workers", type=int, default=1, help="child processes at a time (default 1)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per rollout before the child is "
                    "killed (default 120)")
    ap.add_argument("--quiet", action="store_true", help="report only rows that did not finish ok")


def oracle_main(argv, doc: str, tag: str, load_rows: Callable[[str], list[dict]],
                run_job: Callable[..., dict], add_arguments: Callable | None = None,
                run_options: Callable | None = None) -> int:
    """The command line every such oracle shares: JOB RESULT --workers --timeout --quiet (plus
    what ``add_arguments(ap)`` adds), ``run_job(rows, workers, timeout, quiet, **run_options(args))``,
    RESULT written atomically, a one-line status summary; exit code 0 only if every row is ok."""
    import argparse

    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    add_job_arguments(ap)
    if add_arguments is not None:
        add_arguments(ap)
    args = ap.parse_args(argv)
    rows = load_rows(args.job)
    out = run_job(rows, max(1, min(args.workers, len(rows))), args.timeout, args.quiet,
                  **(run_options(args) if run_options is not None else {}))
    write_result(args.result, out)
    counts = status_counts(out["status"])
    print(f"[{tag}] {len(rows)} rows: " + ", ".join(f"{k} {v}" for k, v in counts.items())
          + f"; {float(out['wall_s']):.1f} s", file=sys.stderr)
    return 0 if counts["ok"] == len(rows) else 1
