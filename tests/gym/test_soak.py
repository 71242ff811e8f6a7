"""Load held over long use (bench/soak.py's loops at CI size): a 256-environment VoxelVectorEnv
stepped with resets keeps its resident memory flat after warm-up, make/close cycles leak neither
memory nor file handles, and a long `tvox evolve` keeps its memory flat across generations.

CI size, chosen from the throughput measured here (1,630 env steps/s for 256 Walker environments
on 2 shared CPU cores): 1,000 vector steps (256,000 env steps, 4,864 resets), 1,000 make/close
cycles and 30 generations; the issue's 1e6 vector steps (2.56e8 env steps, about 44 h at that
rate) is `python bench/soak.py --steps 1000000`. The make/close and evolve loops grew by 136 KiB per
cycle and 1.1 MiB per generation until the simulation's vector ndarrays were freed when dropped
(`kernels.runtime.vector_ndarray`: Taichi 1.7.4 never frees them itself, taichi-dev/taichi#8763).
"""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import soak  # noqa: E402

pytestmark = pytest.mark.slow

MAX_GROWTH = 0.05


def test_vector_env_memory_stays_flat_over_many_steps_and_resets():
    s = soak.vector_soak(steps=1000, envs=256, episode_steps=50, warmup=100, sample_every=100)
    print("\n" + s.table())
    assert s.resets >= 256 * 19  # every environment went through its episodes' resets
    assert s.growth < MAX_GROWTH, s.table()
    assert s.fd_change <= 0, s.table()


@pytest.fixture(scope="module")
def cycles():
    s = soak.make_close_cycles(1000, envs=4, warmup=100)
    print("\n" + s.table())
    return s


def test_make_close_cycles_leak_no_file_handles(cycles):
    assert cycles.fd_change <= 0, cycles.table()


def test_make_close_cycles_leak_no_memory(cycles):
    assert cycles.growth < MAX_GROWTH, cycles.table()


def test_long_evolve_keeps_memory_flat(tmp_path):
    s = soak.evolve_soak(generations=30, warmup=5, size=3, steps=20, seeds="1-2", out=str(tmp_path))
    print("\n" + s.table())
    assert len(s.after_warmup) >= 20  # sampled at (nearly) every generation
    assert s.growth < MAX_GROWTH, s.table()
