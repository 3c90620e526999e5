"""Test stimulus for the FPU units: seeded random operands mixed with the boundary patterns where
floating-point hardware bugs live, and the golden-model reference for every engine function.

Used by ``tests/test_fpu_*.py`` and ``benchmarks/bench_fpu.py``: golden-model side, not part of the hardware.
"""

import numpy as np

from rtl import isa

__all__ = ["special_values", "operands", "reference", "nan_mask", "result_kind", "compare"]


def special_values(fmt):
    """Boundary encodings of ``fmt`` (both signs): zeros, subnormals, normals near the ends of the
    range, around 1, infinities, quiet and signalling NaNs."""
    fb, eb = fmt.frac_bits, fmt.exp_bits
    fm = (1 << fb) - 1
    em = (1 << eb) - 1
    bias = fmt.bias
    mags = [
        0, 1, 2, 3, fm, fm - 1, 1 << (fb - 1), (1 << (fb - 1)) + 1,        # zero, subnormals
        1 << fb, (1 << fb) + 1, (2 << fb) - 1, 2 << fb,                    # smallest normals
        (em - 1) << fb | fm, (em - 1) << fb | (fm - 1), (em - 1) << fb,    # largest normals
        bias << fb, bias << fb | 1, bias << fb | fm, (bias - 1) << fb | fm,  # around 1
        (bias + 1) << fb, (bias + fb) << fb, (bias + fb + 1) << fb | 1,
        (bias + 31) << fb, (bias + 31) << fb | 1, (bias + 30) << fb | fm,  # int32 range limits
        (bias - fb) << fb, (bias - fb - 1) << fb | fm,
        em << fb,                                                          # infinity
        em << fb | (1 << (fb - 1)), em << fb | fm, em << fb | 1,           # qNaN, qNaN, sNaN
        em << fb | (fm >> 1),                                              # sNaN
    ]
    vals = mags + [v | fmt.sign_bit for v in mags]
    return np.array(vals, dtype=np.uint64)


def _random_floats(rng, fmt, n):
    """Random encodings: a quarter uniform bits, the rest with exponents concentrated near the
    ends of the range and near the bias, fractions with long runs of ones or zeros."""
    fb, eb = fmt.frac_bits, fmt.exp_bits
    em = (1 << eb) - 1
    out = rng.integers(0, 1 << 63, size=n, dtype=np.uint64, endpoint=False) * np.uint64(2) + \
        rng.integers(0, 2, size=n, dtype=np.uint64)
    out &= np.uint64(fmt.mask)
    kind = rng.integers(0, 4, size=n)
    sign = rng.integers(0, 2, size=n, dtype=np.uint64) << np.uint64(fmt.width - 1)
    # exponents: near 0, near the top, near the bias, anywhere
    e_choice = rng.integers(0, 4, size=n)
    e = np.select([e_choice == 0, e_choice == 1, e_choice == 2],
                  [rng.integers(0, 3, size=n), rng.integers(em - 3, em + 1, size=n),
                   rng.integers(fmt.bias - fb - 3, fmt.bias + fb + 4, size=n)],
                  rng.integers(0, em + 1, size=n)).astype(np.uint64)
    # fractions: runs of ones from the top / bottom, sparse bits, uniform
    f_choice = rng.integers(0, 4, size=n)
    k = rng.integers(0, fb + 1, size=n).astype(np.uint64)
    fm = np.uint64((1 << fb) - 1)
    one = np.uint64(1)
    low_ones = np.where(k >= 64, fm, (one << k) - one) & fm
    high_ones = fm & ~low_ones
    sparse = (one << rng.integers(0, fb, size=n).astype(np.uint64)) | \
        (one << rng.integers(0, fb, size=n).astype(np.uint64))
    uni = out & fm
    f = np.select([f_choice == 0, f_choice == 1, f_choice == 2], [low_ones, high_ones, sparse], uni)
    f = np.where(rng.integers(0, 2, size=n) == 1, f ^ (rng.integers(0, 2, size=n, dtype=np.uint64)), f) & fm
    shaped = sign | (e << np.uint64(fb)) | f
    return np.where(kind == 0, out, shaped).astype(np.uint64)


def operands(fmt, n, arity, seed, source=None):
    """``n`` rows of ``arity`` operands of ``fmt`` (or int32 when ``source == "i32"``; binary32 when
    ``source == "f32"`` in a binary64 build).  The first rows hold every pair of boundary values
    (capped at n/4); the rest are random."""
    rng = np.random.default_rng(seed)
    src = isa.BINARY32 if source == "f32" else fmt
    if source == "i32":
        sp = np.array([0, 1, 2, 3, 0x7FFFFFFF, 0x80000000, 0x80000001, 0xFFFFFFFF, 0xFFFFFFFE, 0x00FFFFFF,
                       0x01000000, 0x01000001, 0x00FFFFFF, 0xFF000000, 0xFEFFFFFF, 0x40000000, 0xC0000001],
                      dtype=np.uint64)
        rnd = rng.integers(0, 1 << 32, size=n, dtype=np.uint64)
        shift = rng.integers(0, 32, size=n).astype(np.uint64)
        rnd = np.where(rng.integers(0, 2, size=n) == 1, rnd >> shift, rnd)
        rnd = np.where(rng.integers(0, 2, size=n) == 1, (-rnd.astype(np.int64)).astype(np.uint64) &
                       np.uint64(0xFFFFFFFF), rnd)
    else:
        sp = special_values(src)
        rnd = None
    cols = []
    for _ in range(arity):
        r = _random_floats(rng, src, n) if rnd is None else rng.permutation(rnd)
        cols.append(r)
    ops = np.stack(cols, axis=1)
    if arity == 1:
        m = min(len(sp), n)
        ops[:m, 0] = sp[:m]
    else:
        grid = np.array([(x, y) for x in sp for y in sp], dtype=np.uint64)
        m = min(len(grid), n // 4)
        pick = rng.permutation(len(grid))[:m]
        ops[:m] = grid[pick]
    return ops


def result_kind(function):
    """"f32", "f64", "i32" or "bool": the kind of a function's result."""
    if function.endswith(("_eq", "_lt", "_le", "_eq_signaling", "_lt_quiet", "_le_quiet")):
        return "bool"
    if "_to_" in function:
        return function.split("_to_")[1]
    return function[:3]


def nan_mask(kind, x):
    x = np.asarray(x, dtype=np.uint64)
    if kind == "f32":
        return ((x >> np.uint64(23)) & np.uint64(0xFF) == 0xFF) & (x & np.uint64(0x7FFFFF) != 0)
    if kind == "f64":
        return ((x >> np.uint64(52)) & np.uint64(0x7FF) == 0x7FF) & (x & np.uint64((1 << 52) - 1) != 0)
    return np.zeros(x.shape, dtype=bool)


def reference(function, fmt, rm, ftz, ops):
    """The golden model (golden.softfloat_vec.by_name) for an engine function name."""
    from golden import softfloat_vec as sv
    return sv.by_name(function, fmt, rm, ftz, ops)


def compare(function, got, got_flags, want, want_flags, nan_any=True):
    """Boolean mask of matching cases: bit-exact results (a NaN matches any NaN when ``nan_any``;
    RAP's canonical NaN otherwise must be exact) and identical flags."""
    got = np.asarray(got, dtype=np.uint64)
    want = np.asarray(want, dtype=np.uint64)
    kind = result_kind(function)
    same = got == want
    if nan_any:
        same |= nan_mask(kind, got) & nan_mask(kind, want)
    return same & (np.asarray(got_flags, dtype=np.uint8) == np.asarray(want_flags, dtype=np.uint8))
