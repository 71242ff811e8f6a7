#!/usr/bin/env bash
# Short, prepared GPU check of taichi_vox (at most ~5.5 minutes on one H100/H200).
#
#   bash bench/gpu_check.sh            # from the repository root
#
# Stages (each time-boxed; a stage is skipped when the overall budget is used up):
#   0. environment: nvidia-smi, versions; `pip install -e .` (no dependency downloads: torch,
#      taichi, numpy ... must already be installed; falls back to PYTHONPATH=repo root)
#   1. CUDA smoke test: walker + bridge, fixed + modular, 8 robots x 100 steps, f64 on CPU and
#      CUDA (same steps / goal / unstable flags, fitness difference reported) and f32 on CUDA
#      (finite results)
#   2. GPU target table: walker 5x5 fixed, batches 64 (100 steps), 8192 and 16384 (500 steps),
#      f32 and f64 -- the >= 2e6 env-steps/s target
#   3. GPU section: both worlds, fixed + modular, f64 + f32 at batch 1024 (500 steps) and
#      4096 (100 steps), with CUDA compile times (cold/warm) and memory per robot
#   4. python -m pytest -q tests/kernels -x (CPU kernel tests; the conftest pins Taichi to CPU)
#
# Results go to $OUT when it is set, else bench/out/gpu/. Environment knobs:
#   TVOX_GPU_BUDGET_S  overall budget in seconds (default 330)
#   TVOX_GPU_TESTS=0   skip stage 4
set -u
cd "$(dirname "$0")/.."
ROOT=$(pwd)
OUTDIR=${OUT:-$ROOT/bench/out/gpu}
mkdir -p "$OUTDIR"
BUDGET=${TVOX_GPU_BUDGET_S:-330}
PY=${PYTHON:-python}
LOG="$OUTDIR/gpu_check.log"
: > "$LOG"
STATUS=0
START=$SECONDS

say() { echo "== $* (t=$((SECONDS - START)) s)" | tee -a "$LOG"; }

# run_stage NAME MAX_SECONDS CMD...: time-boxed by the smaller of MAX_SECONDS and what is left
run_stage() {
  local name=$1 max=$2
  shift 2
  local left=$((BUDGET - (SECONDS - START)))
  if [ "$left" -lt 20 ]; then
    say "SKIP $name: budget used up"
    return 0
  fi
  local limit=$max
  [ "$left" -lt "$limit" ] && limit=$left
  say "START $name (limit ${limit} s)"
  timeout --signal=INT --kill-after=10 "$limit" "$@" 2>&1 | tee -a "$LOG" "$OUTDIR/$name.txt"
  local rc=${PIPESTATUS[0]}
  if [ "$rc" -eq 124 ] || [ "$rc" -eq 130 ] || [ "$rc" -eq 137 ]; then
    say "TIMEOUT $name after ${limit} s (partial results kept)"
    STATUS=1
  elif [ "$rc" -ne 0 ]; then
    say "FAIL $name (rc $rc)"
    STATUS=1
  else
    say "OK $name"
  fi
}

# ---------------------------------------------------------------- 0. environment
say "environment"
if command -v nvidia-smi > /dev/null; then nvidia-smi > "$OUTDIR/nvidia_smi.txt" 2>&1; else echo "nvidia-smi not available" > "$OUTDIR/nvidia_smi.txt"; fi
head -15 "$OUTDIR/nvidia_smi.txt" | tee -a "$LOG"
if ! "$PY" -c "import taichi_vox" > /dev/null 2>&1; then
  "$PY" -m pip install --no-deps --no-build-isolation -q -e . >> "$LOG" 2>&1 \
    || say "pip install -e . failed; using PYTHONPATH=$ROOT"
fi
export PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}"
"$PY" - <<'EOF' 2>&1 | grep -v '^\[Taichi\]' | tee -a "$LOG" "$OUTDIR/versions.txt"
import platform, os
import numpy, taichi, torch
import taichi_vox
print("python", platform.python_version(), "| numpy", numpy.__version__,
      "| taichi", ".".join(map(str, taichi.__version__)), "| torch", torch.__version__,
      "| taichi_vox", taichi_vox.__version__, "| cpus", os.cpu_count())
print("torch.cuda.is_available():", torch.cuda.is_available(),
      torch.cuda.get_device_name(0) if torch.cuda.is_available() else "")
EOF
if [ "${PIPESTATUS[0]}" -ne 0 ]; then
  say "FAIL: cannot import numpy/taichi/torch/taichi_vox"
  exit 1
fi

# ---------------------------------------------------------------- 1. CUDA smoke test
cat > "$OUTDIR/cuda_smoke.py" <<'EOF'
"""CPU f64 vs CUDA f64 on the same bodies; CUDA f32 must give finite results."""
import sys
import time

import numpy as np
import torch

sys.path.insert(0, "bench")
import throughput as T  # noqa: E402  (bodies and weights of the benchmark)
import taichi_vox as tv  # noqa: E402
from taichi_vox.controllers import get_controller  # noqa: E402

if not torch.cuda.is_available():
    print("NOTICE: no CUDA device; smoke test skipped")
    sys.exit(0)
bodies = T.cycled(T.make_bodies(5, 3), 8)
w = get_controller("modular").init_weights(8, torch.Generator().manual_seed(0))
cases = [(world, ctrl) for world in ("walker", "bridge") for ctrl in ("fixed", "modular")]


def run(arch, precision):
    out, t0 = {}, time.perf_counter()
    for world, ctrl in cases:
        out[world, ctrl] = tv.evaluate(bodies, env=world, controller=ctrl, steps=100, arch=arch,
                                       precision=precision, weights=w if ctrl == "modular" else None)
    return out, time.perf_counter() - t0


# all CPU runs first, then CUDA: every arch switch re-initialises Taichi
cpu, t_cpu = run("cpu", "f64")
g64, t_g64 = run("cuda", "f64")
g32, t_g32 = run("cuda", "f32")
print(f"wall (incl. compile/cache load): cpu f64 {t_cpu:.1f}s  cuda f64 {t_g64:.1f}s  cuda f32 {t_g32:.1f}s")
bad = 0
for key in cases:
    c, g, h = cpu[key], g64[key], g32[key]
    same = (np.array_equal(c.steps, g.steps) and np.array_equal(c.reached_goal, g.reached_goal)
            and np.array_equal(c.unstable, g.unstable))
    d64 = float(np.max(np.abs(c.fitness - g.fitness)))
    d32 = float(np.max(np.abs(c.fitness - h.fitness)))
    finite = bool(np.all(np.isfinite(g.fitness)) and np.all(np.isfinite(h.fitness)))
    ok = same and finite and d64 < 1e-3
    bad += not ok
    print(f"{key[0]:6s} {key[1]:7s} flags equal {same}  max|dfit| cpu-f64 vs cuda-f64 {d64:.2e}, "
          f"vs cuda-f32 {d32:.2e}  finite {finite}  {'OK' if ok else 'MISMATCH'}", flush=True)
print("smoke:", "PASS" if bad == 0 else f"FAIL ({bad} case(s))")
sys.exit(1 if bad else 0)
EOF
run_stage cuda_smoke 70 "$PY" "$OUTDIR/cuda_smoke.py"

# ---------------------------------------------------------------- 2. GPU target (walker 5x5, large batches)
run_stage gpu_target 90 "$PY" bench/throughput.py --device cuda --worlds walker --controllers fixed \
  --batches 64:100 --skip compile,memory,evogym --min-time 0.5 --out-dir "$OUTDIR/target"

# ---------------------------------------------------------------- 3. GPU section (both worlds)
run_stage gpu_table 130 "$PY" bench/throughput.py --device cuda --batches 1024,4096:100 --no-gpu-large \
  --skip evogym --mem-batch 4096 --min-time 0.5 --out-dir "$OUTDIR/table"

# ---------------------------------------------------------------- 4. kernel tests (CPU)
if [ "${TVOX_GPU_TESTS:-1}" != "0" ]; then
  run_stage pytest_kernels 60 "$PY" -m pytest -q tests/kernels -x -p no:cacheprovider
fi

say "done, status $STATUS; results in $OUTDIR"
exit $STATUS
