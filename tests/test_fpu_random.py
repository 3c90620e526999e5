"""Seeded random differential tests: RTL (Verilator) against the golden model
(golden.softfloat_vec), for every unit, format and operation, all four rounding modes, in IEEE
mode and in fast (flush-to-zero) mode.

Operands (rtl.fpu.stimulus.operands): every pair of boundary encodings (zeros, subnormals,
extreme normals, values around 1 and the int32 limits, infinities, quiet and signalling NaNs,
both signs), then random encodings biased towards extreme exponents and fraction runs.  The
comparison is exact, NaNs included (both sides return the canonical NaN).

Cost: ~25 s on one core with the Verilator builds cached (N_IEEE cases per rounding mode in IEEE
mode and N_FTZ in fast mode, per operation; the normal tier runs a quarter of them, the slow tier
the other three quarters with other seeds).
"""

import zlib

import numpy as np
import pytest

from golden import stimulus
from rtl import isa
from rtl.fpu import engines

N_IEEE = 20000
N_FTZ = 10000
N_DIV = 20000         # divide/sqrt are iterative (16-30 cycles a case)

# the IEEE operations (the CORDIC unit's RTL-against-golden run is tests/test_cordic_rtl.py's)
FUNCS = [name for name, info in engines.FUNCTIONS.items()
         if info.unit != "cordic" and not name.endswith(("minimum_number", "maximum_number"))]


def _source(name):
    if name.startswith("i32_to_"):
        return "i32"
    if name == "f32_to_f64":
        return "f32"
    return None


def run_differential(name, n_ieee, n_ftz, seed):
    info = engines.FUNCTIONS[name]
    fmt = isa.FORMATS[info.build]
    rms = list(isa.RoundingMode) if info.rounds else [isa.RoundingMode.RNE, isa.RoundingMode.RDN]
    blocks = []
    for ftz, n in ((False, n_ieee), (True, n_ftz)):
        for rm in rms:
            ops = stimulus.operands(fmt, n, info.arity, seed=seed + 17 * int(rm) + 1000 * ftz,
                                    source=_source(name))
            blocks.append((rm, ftz, ops))
    rows = np.concatenate([engines._rows(info, rm, ftz, ops) for rm, ftz, ops in blocks])
    got, got_flags = engines._finish(info, engines.run_rows_verilator(info.unit, info.build, rows))
    start = 0
    failures = []
    for rm, ftz, ops in blocks:
        n = len(ops)
        g, gf = got[start:start + n], got_flags[start:start + n]
        start += n
        want, want_flags = stimulus.reference(name, fmt, rm, ftz, ops)
        ok = stimulus.compare(name, g, gf, want, want_flags, nan_any=False)
        for i in np.nonzero(~ok)[0][:5]:
            failures.append(f"{name} rm={rm.name} ftz={ftz} {' '.join(f'{int(v):x}' for v in ops[i])}: "
                            f"golden {int(want[i]):x}/{int(want_flags[i]):02x}, rtl {int(g[i]):x}/{int(gf[i]):02x}")
    return failures


QUICK = 4             # the normal tier runs 1/QUICK of the cases, the slow tier the rest (other seeds)
TIERS = [pytest.param(0, id="quick"), pytest.param(1, id="rest", marks=pytest.mark.slow)]


def _share(n, tier):
    return n // QUICK if tier == 0 else n - n // QUICK


@pytest.mark.parametrize("tier", TIERS)
@pytest.mark.parametrize("name", FUNCS)
def test_random_vs_golden(name, tier):
    info = engines.FUNCTIONS[name]
    n = N_DIV if info.unit == "divsqrt" else N_IEEE
    failures = run_differential(name, _share(n, tier), _share(min(n, N_FTZ), tier),
                                seed=zlib.crc32(name.encode()) + 7919 * tier)
    assert not failures, "\n".join(failures)


def test_ftz_specials_all_modes():
    """Fast mode on the boundary grid alone (every pair), every arithmetic function and mode."""
    failures = []
    for name in ("f32_add", "f32_mul", "f32_div", "f64_add", "f64_mul", "f64_div", "f64_to_f32",
                 "f32_to_i32", "f32_sqrt", "f64_sqrt", "f32_min", "f64_max", "f32_lt", "f64_le_quiet"):
        info = engines.FUNCTIONS[name]
        fmt = isa.FORMATS[info.build]
        sp = stimulus.special_values(fmt)
        if info.arity == 2:
            ops = np.array([(x, y) for x in sp for y in sp], dtype=np.uint64)
        else:
            ops = sp[:, None]
        for rm in isa.RoundingMode:
            got, gf = engines.run_verilator(name, fmt, rm, True, ops)
            want, wf = stimulus.reference(name, fmt, rm, True, ops)
            ok = stimulus.compare(name, got, gf, want, wf, nan_any=False)
            failures += [f"{name} {rm.name} {ops[i]}" for i in np.nonzero(~ok)[0][:3]]
    assert not failures, "\n".join(failures)


def test_ftz_flushes_subnormal_results():
    """A product that IEEE rounding delivers as a subnormal becomes a signed zero with UF|NX in
    fast mode, and subnormal operands read as zero (no flag)."""
    fmt = isa.BINARY32
    tiny = 0x00800000          # 2**-126
    half = 0x3F000000          # 0.5
    ops = np.array([[tiny, half], [tiny | 0x80000000, half], [0x00000001, 0x3F800000],
                    [0x00400000, 0x00000000]], dtype=np.uint64)
    got, flags = engines.run_verilator("f32_mul", fmt, isa.RoundingMode.RNE, True, ops)
    assert [hex(int(v)) for v in got] == ["0x0", "0x80000000", "0x0", "0x0"]
    assert [int(f) for f in flags] == [3, 3, 0, 0]
    got, flags = engines.run_verilator("f32_mul", fmt, isa.RoundingMode.RNE, False, ops)
    assert [hex(int(v)) for v in got] == ["0x400000", "0x80400000", "0x1", "0x0"]
    assert [int(f) for f in flags] == [0, 0, 0, 0]
