"""The host-independent sin, cos and atan2 of :mod:`formation_env.core._math`.

They replace numpy's SIMD loops and the C library, whose last bits follow the CPU
(AVX2 or AVX-512, FMA or not). The digests below were taken once; the same test
runs again with numpy's wider dispatch off and numba compiled for a generic CPU
(``make test-portable``), so a result that depends on the host fails there.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from formation_env.core import _math

numba = pytest.importorskip("numba")
from formation_env.core import _numba_kernels as kern  # noqa: E402


def _angles() -> np.ndarray:
    rng = np.random.default_rng(20261224)
    special = [0.0, -0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2, math.pi / 4, 1e-300,
               -5e-324, 2.0 * math.pi, 1e5, -1e5, 0.4375, 0.6875]
    return np.concatenate([special, rng.uniform(-4, 4, 20000), rng.uniform(-1e4, 1e4, 2000),
                           rng.normal(0, 1e-4, 2000)])


def _pairs() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    y = rng.normal(0, 1, 24000)
    x = rng.normal(0, 1, 24000)
    x[:1000] = 0.0
    y[1000:2000] = 0.0
    x[2000:3000] = y[2000:3000]          # the octant borders
    x[3000:4000] = -y[3000:4000]
    x[4000:5000] = 2.0 * y[4000:5000]    # a = 1/2 (the first shift)
    y[5000:6000] *= 1e-12                # nearly on an axis
    zeros = [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (1.0, 0.0), (-1.0, -0.0)]
    y[-6:], x[-6:] = zip(*zeros)
    return y, x


@numba.njit
def _compiled(a, y, x):
    s, c, t = np.empty_like(a), np.empty_like(a), np.empty_like(y)
    for i in range(a.size):
        s[i], c[i] = kern.sin_cos(a[i])
    for i in range(y.size):
        t[i] = kern.atan2(y[i], x[i])
    return s, c, t


def _digest(*arrays) -> str:
    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)).hexdigest()[:16]


# Taken once (x86-64, AVX-512); every host must give the very same bits.
SIN_COS_DIGEST = "bd47bbad4b1e2cbf"
ATAN2_DIGEST = "5364e7aa1340150c"


def test_the_results_do_not_depend_on_the_host():
    a = _angles()
    y, x = _pairs()
    assert _digest(*_math.sin_cos(a)) == SIN_COS_DIGEST
    assert _digest(_math.atan2(y, x)) == ATAN2_DIGEST


def test_the_compiled_kernels_give_the_numpy_bits():
    a = _angles()
    y, x = _pairs()
    s, c, t = _compiled(a, y, x)
    s0, c0 = _math.sin_cos(a)
    assert np.array_equal(s, s0) and np.array_equal(c, c0)
    assert np.array_equal(t, _math.atan2(y, x))
    assert np.array_equal(np.signbit(t), np.signbit(_math.atan2(y, x)))


def _ulps(got, ref):
    ref = np.asarray(ref)
    return np.abs(got - ref) / np.spacing(np.abs(ref)).clip(np.finfo(float).tiny)


def test_within_two_units_in_the_last_place_of_the_c_library():
    a = _angles()
    s, c = _math.sin_cos(a)
    assert _ulps(s, [math.sin(v) for v in a]).max() <= 1.0
    assert _ulps(c, [math.cos(v) for v in a]).max() <= 1.0
    y, x = _pairs()
    assert _ulps(_math.atan2(y, x), [math.atan2(u, v) for u, v in zip(y, x)]).max() <= 2.0


def test_signed_zeros_and_axes_as_numpy():
    y = np.array([0.0, -0.0, 0.0, -0.0, 1.0, -1.0, 0.0, -0.0, 2.0])
    x = np.array([0.0, 0.0, -0.0, -0.0, 0.0, 0.0, -3.0, -3.0, 2.0])
    got = _math.atan2(y, x)
    want = np.arctan2(y, x)
    assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))
    s, c = _math.sin_cos(np.array([0.0, -0.0]))
    assert np.array_equal(np.signbit(s), [False, True]) and np.all(c == 1.0)


def test_scalars_in_scalars_out_and_not_finite_input_gives_nan():
    s, c = _math.sin_cos(0.5)
    assert np.ndim(s) == 0 and isinstance(float(s), float)
    assert float(_math.cos(0.0)) == 1.0 and float(_math.atan2(1.0, 1.0)) == math.pi / 4
    with np.errstate(invalid="ignore"):  # inf − inf in the reduction
        s, c = _math.sin_cos(np.array([np.nan, np.inf]))
        assert np.isnan(s).all() and np.isnan(c).all()
        assert np.isnan(_math.atan2(np.nan, 1.0))


def test_the_step_modules_call_no_host_dependent_function():
    """No numpy transcendental, C-library trig or matrix product left in the simulated maths."""
    import re
    from pathlib import Path

    root = Path(_math.__file__).resolve().parents[2]
    files = [*(root / "formation_env" / "core").glob("*.py"), root / "formation_env" / "variants.py",
             root / "baselines" / "potential_field.py", root / "baselines" / "_numba_policy.py"]
    banned = re.compile(r"np\.(sin|cos|tan|arctan2?|arcsin|arccos|exp|log|power|hypot|tanh|dot|matmul)\("
                        r"|math\.(sin|cos|tan|atan2?|exp|log|hypot|pow)\(|\w @ \w|\*\* ?3")
    found = []
    for f in files:
        if f.name == "_math.py":
            continue
        for n, line in enumerate(f.read_text().splitlines(), 1):
            code = line.split("#")[0]
            if banned.search(code) and not code.strip().startswith(('"', "|", "'")):
                found.append(f"{f.name}:{n}: {line.strip()}")
    # math.hypot in a validation and np.cos in the outline for drawing; the sparse rigidity
    # check's rank (a yes/no answer, not a number of the step)
    allowed = ("geometry.py:", "formations.py: a = (r.T @ r).tocsc()")
    assert [x for x in found if not x.startswith(allowed[0])
            and not (x.startswith("formations.py:") and x.endswith(allowed[1].split(": ")[1]))] == []


def test_a_portable_run_has_really_switched_the_host_features_off():
    """Under ``make test-portable`` numpy must report the named features off and numba target
    a generic CPU; in an ordinary run there is nothing to check."""
    import os

    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_features__ as features
    off = os.environ.get("NPY_DISABLE_CPU_FEATURES", "").replace(",", " ").split()
    assert [f for f in off if features.get(f)] == []
    if os.environ.get("NUMBA_CPU_NAME"):
        from numba.core import config

        assert config.CPU_NAME == os.environ["NUMBA_CPU_NAME"]
