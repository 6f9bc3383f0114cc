"""Small numeric helpers shared by the core modules."""

from __future__ import annotations

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Map angles [rad] to (-π, π]."""
    a = np.asarray(a)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    # np.mod maps +π to -π; the paper's convention (and ours) keeps +π.
    return np.where(w == -np.pi, np.pi, w)


# ------------------------------------------------- host-independent sin, cos, atan2
# The C library's sin, cos and atan2 and numpy's SIMD loops give results that depend on
# the CPU: numpy's arctan2 runs other code on AVX-512 hosts than on AVX2 hosts, and
# glibc picks FMA or SSE2 builds of sin, cos and atan2 by the CPU's features. A last-bit
# difference grows through contacts into another trajectory, so the step, the baseline
# and the metrics compute these three functions here, from additions, multiplications
# and divisions only (IEEE 754 rounds each the same way everywhere): fdlibm's kernels
# (Sun Microsystems, 1993; the polynomials of musl and FreeBSD's libm), with at most
# about one unit in the last place of error for |a| < 1e6 rad. The compiled kernels
# (``_numba_kernels.sin_cos`` and ``atan2``) repeat the same operations in the same order
# with the same constants, so both paths agree bit for bit (tests/core/test_math.py).

INVPIO2 = 6.36619772367581382433e-01  # 2/π
PIO2_1 = 1.57079632673412561417e00  # the first 33 bits of π/2 (n · PIO2_1 is exact)
PIO2_2 = 6.07710050630396597660e-11  # the next 33 bits
PIO2_2T = 2.02226624879595063154e-21  # π/2 − PIO2_1 − PIO2_2
S1, S2, S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
S4, S5, S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
C1, C2, C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
C4, C5, C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
# atan on [0, 1]: three intervals, the last two shifted by atan(1/2) and atan(1) (hi + lo).
ATAN_HALF_HI, ATAN_HALF_LO = 4.63647609000806093515e-01, 2.26987774529616870924e-17
ATAN_ONE_HI, ATAN_ONE_LO = 7.85398163397448278999e-01, 3.06161699786838301793e-17
PIO2_HI, PIO2_LO = 1.57079632679489655800e00, 6.12323399573676603587e-17
PI_HI, PI_LO = 3.1415926535897931160e00, 1.2246467991473531772e-16
AT0, AT1, AT2, AT3 = 3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01, -1.11111104054623557880e-01
AT4, AT5, AT6, AT7 = 9.09088713343650656196e-02, -7.69187620504482999495e-02, 6.66107313738753120669e-02, -5.83357013379057348645e-02
AT8, AT9, AT10 = 4.97687799461593236017e-02, -3.65315727442169155270e-02, 1.62858201153657823623e-02


def sin_cos(a) -> tuple[np.ndarray, np.ndarray]:
    """sin(a) and cos(a), the same bits on every host (a in rad, any shape).

    | step | operations |
    |---|---|
    | reduction | n = ⌊a·2/π + ½⌋, r = a − n·π/2 in two parts (y0, y1), Cody-Waite with 99 bits of π/2 |
    | kernels | fdlibm's degree-13 sine and degree-14 cosine polynomials of (y0, y1) |
    | quadrant | n mod 4 picks ±sin or ±cos of r |
    """
    a = np.asarray(a, dtype=np.float64)
    fn = np.floor(a * INVPIO2 + 0.5)
    t = a - fn * PIO2_1
    w = fn * PIO2_2
    r = t - w
    w = fn * PIO2_2T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    z = y0 * y0
    v = z * y0
    rs = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))
    ks = y0 - ((z * (0.5 * y1 - v * rs) - y1) - v * S1)
    rc = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    kc = w + (((1.0 - w) - hz) + (z * rc - y0 * y1))
    q = fn - 4.0 * np.floor(fn * 0.25)  # 0, 1, 2, 3
    odd = (q == 1.0) | (q == 3.0)
    s = np.where(odd, kc, ks)
    c = np.where(odd, ks, kc)
    s = np.where(q >= 2.0, -s, s)
    c = np.where((q == 1.0) | (q == 2.0), -c, c)
    return s[()], c[()]  # a scalar in, numpy scalars out


def sin(a) -> np.ndarray:
    """sin(a) of :func:`sin_cos` (a in rad)."""
    return sin_cos(a)[0]


def cos(a) -> np.ndarray:
    """cos(a) of :func:`sin_cos` (a in rad)."""
    return sin_cos(a)[1]


def atan2(y, x) -> np.ndarray:
    """atan2(y, x) [rad] in [−π, π], the same bits on every host (signed zeros as numpy's).

    | step | operations |
    |---|---|
    | octant | a = min(|x|, |y|) / max(|x|, |y|) in [0, 1] (0 when both are 0) |
    | atan(a) | fdlibm's degree-22 polynomial on [0, 7/16), shifted by atan(½) on [7/16, 11/16) and by atan(1) above |
    | unfold | π/2 − atan(a) where |y| > |x|, π − that where x < 0 (or x = −0), the sign of y |
    """
    y = np.asarray(y, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    ax, ay = np.abs(x), np.abs(y)
    swap = ay > ax
    num = np.where(swap, ax, ay)
    den = np.where(swap, ay, ax)
    a = num / np.where(den == 0.0, 1.0, den)
    mid = a >= 0.4375
    top = a >= 0.6875
    u = np.where(top, (a - 1.0) / (a + 1.0), np.where(mid, (2.0 * a - 1.0) / (2.0 + a), a))
    z = u * u
    w = z * z
    s1 = z * (AT0 + w * (AT2 + w * (AT4 + w * (AT6 + w * (AT8 + w * AT10)))))
    s2 = w * (AT1 + w * (AT3 + w * (AT5 + w * (AT7 + w * AT9))))
    hi = np.where(top, ATAN_ONE_HI, ATAN_HALF_HI)
    lo = np.where(top, ATAN_ONE_LO, ATAN_HALF_LO)
    r = np.where(mid, hi - ((u * (s1 + s2) - lo) - u), u - u * (s1 + s2))
    r = np.where(swap, PIO2_HI - (r - PIO2_LO), r)
    r = np.where(np.signbit(x), PI_HI - (r - PI_LO), r)
    return np.copysign(r, y)[()]
