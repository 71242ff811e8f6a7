"""The host's logarithm from IEEE basic operations (taichi_vox/portable_math.py): accurate, and
the same bits whichever SIMD code numpy would pick on this CPU."""
import os
import subprocess
import sys

import mpmath
import numpy as np

from taichi_vox import portable_math


def test_log_within_two_ulp_and_special_values():
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(0, 2, 3000), 10.0 ** rng.uniform(-300, 300, 3000), np.arange(2.0, 200.0)])
    got = portable_math.log(x)
    mpmath.mp.prec = 120
    exact = np.array([float(mpmath.log(mpmath.mpf(float(v)))) for v in x])
    ulps = np.abs(got - exact) / np.spacing(np.abs(exact))
    assert ulps.max() <= 2.0, x[np.argmax(ulps)]
    special = portable_math.log(np.array([0.0, 1.0, -1.0, np.inf, np.nan]))
    assert special[0] == -np.inf and special[1] == 0.0 and np.isnan(special[2]) and special[3] == np.inf
    assert np.isnan(special[4])
    assert portable_math.log2(np.array([8.0, 0.5]))[0] == 3.0


_PROBE = """
import numpy as np, hashlib
from taichi_vox import portable_math
x = np.random.default_rng(0).random(20000) * 50
print(hashlib.sha256(portable_math.log(x).tobytes() + np.log(x).tobytes()[:0]).hexdigest())
print(hashlib.sha256(np.log(x).tobytes()).hexdigest())
"""


def test_same_bits_whatever_simd_numpy_dispatches():
    """numpy's own log changes its last bits with the SIMD level it may use (measured on a
    Zen 5); the portable one must not."""
    outputs = []
    for disabled in ("", "X86_V4 AVX512_ICL AVX512_SPR", "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"):
        env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=disabled)
        res = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True)
        outputs.append(res.stdout.split())
    assert len({o[0] for o in outputs}) == 1
