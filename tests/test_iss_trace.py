"""The ISS's compiled straight-line traces (golden/iss_trace.py) against its interpreter and the
exact floating-point model: every fast path on random and special operands (subnormals, zeros,
infinities, NaNs, the edges of the normal range, halfway cases), and whole random straight-line
programs (every FP slot operation, every rounding field, every session rounding mode, loads and
stores, same-cycle writes and abandoned divisions) compared on the full architectural state."""

import random
import struct

import pytest

from golden import iss_trace
from golden import softfloat as sf
from golden.iss import ISS
from microasm.image import Image
from rtl import isa
from rtl.isa import AOp, Flag, MemOp, MOp, RoundingMode, SeqOp, XOp

FORMATS = (isa.BINARY32, isa.BINARY64)
FAST_OPS = ("add", "sub", "mul", "div", "sqrt")


def _exact(fmt, name):
    o = sf.ops(fmt)
    if name == "sqrt":
        return lambda a, b, rm, ftz: o.sqrt(a, rm, ftz)
    return getattr(o, name)


def _edges(fmt):
    """Bit patterns at the edges: zeros, the subnormal/normal boundary, the largest finite,
    infinities, NaNs (quiet and signalling, both signs), one and its neighbours."""
    F, E = fmt.frac_bits, fmt.exp_bits
    S, INF = fmt.sign_bit, ((1 << E) - 1) << F
    one = fmt.bias << F
    pos = [0, 1, 2, (1 << F) - 1, 1 << F, (1 << F) + 1, (2 << F) - 1, 2 << F, one - 1, one, one + 1,
           INF - 1, INF - 2, INF, INF | (1 << (F - 1)), INF | 1, (fmt.bias + F) << F, (fmt.bias - F) << F]
    return pos + [p | S for p in pos]


def _operands(fmt, rng, n):
    """Random operand patterns: uniform bits, values of moderate exponent (many roundings), pairs
    close in magnitude (cancellation) and the edges."""
    F, W = fmt.frac_bits, fmt.width
    edges = _edges(fmt)
    out = []
    for _ in range(n):
        kind = rng.randrange(4)
        if kind == 0:
            out.append(rng.getrandbits(W))
        elif kind == 1:
            e = fmt.bias + rng.randint(-40, 40)
            out.append((rng.getrandbits(1) << (W - 1)) | (e << F) | rng.getrandbits(F))
        elif kind == 2:
            e = rng.choice([1, 2, 3, (1 << fmt.exp_bits) - 2, (1 << fmt.exp_bits) - 3])
            out.append((rng.getrandbits(1) << (W - 1)) | (e << F) | rng.getrandbits(F))
        else:
            out.append(rng.choice(edges))
    return out


def _pairs(fmt, rng, n):
    xs, ys = _operands(fmt, rng, n), _operands(fmt, rng, n)
    pairs = list(zip(xs, ys))
    for a, b in list(pairs[: n // 4]):              # near-cancellation and near-exact quotients
        pairs.append((a, a ^ fmt.sign_bit ^ rng.getrandbits(3)))
        pairs.append((a, b & ~((1 << fmt.frac_bits) - 1) | (fmt.bias << fmt.frac_bits)))
    edges = _edges(fmt)
    pairs += [(a, b) for a in edges for b in edges]
    return pairs


@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f.name)
@pytest.mark.parametrize("name", FAST_OPS)
def test_fast_path_matches_the_exact_model(fmt, name):
    """Result bits and flags of the trace's operation == golden.softfloat (RNE, IEEE subnormals);
    a NaN operand or result is the interpreter's (Bail)."""
    rng = random.Random(hash((fmt.name, name)) & 0xFFFF)
    exact = _exact(fmt, name)
    fast = iss_trace.op_function(fmt, name, exact)
    checked = bailed = 0
    for a, b in _pairs(fmt, rng, 20000):
        want = exact(a, b, RoundingMode.RNE, False)
        try:
            got = fast(a, b)
        except iss_trace.Bail:
            bailed += 1
            assert sf.is_nan(fmt, a) or sf.is_nan(fmt, b) or sf.is_nan(fmt, want[0]), (hex(a), hex(b))
            continue
        checked += 1
        assert got == want, (name, hex(a), hex(b), got, want)
    assert checked > 0.4 * (checked + bailed)          # sqrt: a negative operand gives a NaN


@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f.name)
def test_fast_path_halfway_cases(fmt):
    """Products and sums that land exactly on, and next to, a halfway point of the format, and
    results next to the smallest normal (where tininess is decided after rounding)."""
    rng = random.Random(7)
    F = fmt.frac_bits
    one = fmt.bias << F
    cases = []
    for _ in range(3000):
        m = rng.getrandbits(F)
        a = one | m
        cases.append(("add", a, (fmt.bias - F - 1) << F))                    # a + half an ulp
        cases.append(("add", a, ((fmt.bias - F - 1) << F) | rng.getrandbits(3)))
        cases.append(("sub", a, (fmt.bias - F - 1) << F))
        cases.append(("mul", a, one | (1 << (F - 1))))                       # a * 1.5
        tiny = (1 << F) | rng.getrandbits(F)                                 # near the smallest normal
        cases.append(("mul", tiny, one - rng.getrandbits(2)))
        cases.append(("div", tiny, one + rng.getrandbits(2)))
        cases.append(("sub", tiny, rng.getrandbits(F)))
    fns = {n: (_exact(fmt, n), iss_trace.op_function(fmt, n, _exact(fmt, n))) for n in ("add", "sub", "mul", "div")}
    for name, a, b in cases:
        exact, fast = fns[name]
        assert fast(a, b) == exact(a, b, RoundingMode.RNE, False), (name, hex(a), hex(b))


@pytest.mark.parametrize("rm", list(RoundingMode))
def test_other_rounding_modes_use_the_exact_model(rm):
    fmt = isa.BINARY32
    rng = random.Random(int(rm))
    for name in FAST_OPS:
        exact = _exact(fmt, name)
        op = iss_trace.op_function(fmt, name, exact, rm)
        for a, b in _pairs(fmt, rng, 500):
            want = exact(a, b, rm, False)
            try:
                assert op(a, b) == want
            except iss_trace.Bail:
                assert sf.is_nan(fmt, want[0])


# ------------------------------------------------------------------------------------------------
# whole programs: the compiled trace against the interpreter
# ------------------------------------------------------------------------------------------------

NREG = 12          # a few registers, so values flow between operations
NDATA = 64


def _slot_ops(fmt):
    a_ops = [op for op in AOp if op != AOp.NOP and (fmt.width == 64 or op not in (AOp.FTOD, AOp.DTOF))]
    return a_ops, [op for op in XOp if op != XOp.NOP]


_CORDIC_XOPS = {op for op in XOp if op != XOp.NOP and isa.MNEMONICS[op.name.lower()].unit == "cordic"}


def _random_word(rng, fmt, a_ops, x_ops, last, cordic_ok=True):
    """One random microinstruction; ``cordic_ok`` False leaves CORDIC operations out of the x slot
    (the unit's issue interval has not passed since the last one)."""
    reg = lambda: rng.randrange(NREG)           # noqa: E731
    if not cordic_ok:
        x_ops = [op for op in x_ops if op not in _CORDIC_XOPS]
    f = {}
    if rng.random() < 0.7:
        f.update(a_op=rng.choice(a_ops), a_d=reg(), a_s1=reg(), a_s2=reg(), a_rm=rng.randrange(5))
    if rng.random() < 0.7:
        f.update(m_op=MOp.MUL, m_d=reg(), m_s1=reg(), m_s2=reg(), m_rm=rng.randrange(5))
    if x_ops and rng.random() < 0.25:
        f.update(x_op=rng.choice(x_ops), x_d=reg(), x_d2=reg(), x_s1=reg(), x_s2=reg(), x_rm=rng.randrange(5))
    if rng.random() < 0.5:
        f.update(mem_op=rng.choice([MemOp.LD, MemOp.ST]), mem_r=reg(), mem_ar=0, mem_mode=rng.choice([0, 2]),
                 mem_off=rng.randrange(2 * NDATA))
    if last:
        f["sq_op"] = SeqOp.HALT
    return isa.encode(f)


def _finite_data(fmt, rng, n):
    """Operands a trace keeps as floats (no NaN): normal values near one, zeros, subnormals."""
    out = []
    for _ in range(n):
        e = fmt.bias + rng.randint(-3, 3) if rng.random() < 0.9 else rng.choice([0, 1])
        out.append((rng.getrandbits(1) << (fmt.width - 1)) | (e << fmt.frac_bits) | rng.getrandbits(fmt.frac_bits))
    return out


def _program(seed, fmt, special):
    rng = random.Random(seed)
    a_ops, x_ops = _slot_ops(fmt)
    if not special:               # keep to operations that keep finite values finite, mostly
        a_ops = [AOp.ADD, AOp.SUB, AOp.MIN, AOp.MAX, AOp.ABS, AOp.NEG, AOp.CPSGN, AOp.MOV, AOp.CLT, AOp.CEQ]
        x_ops = [XOp.SIN, XOp.COS, XOp.SINCOS, XOp.ATAN2]
    n = rng.randint(5, 120)
    interval = isa.issue_interval("cordic", fmt.name)
    ucode, last_cordic = [], -interval
    for i in range(n):        # straight line: instruction i issues in cycle i + fill
        ucode.append(_random_word(rng, fmt, a_ops, x_ops, i == n - 1, cordic_ok=i - last_cordic >= interval))
        if isa.decode(ucode[-1])["x_op"] in _CORDIC_XOPS:
            last_cordic = i
    data = _operands(fmt, rng, NDATA) if special else _finite_data(fmt, rng, NDATA)
    return Image(format=fmt.name, ucode=ucode, data=data), rng


# the quick tier runs the first quarter of the seeds, the slow tier the rest
SEED_TIERS = [pytest.param(range(0, 15), id="quick"), pytest.param(range(15, 60), id="rest", marks=pytest.mark.slow)]


@pytest.mark.parametrize("seeds", SEED_TIERS)
@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f.name)
@pytest.mark.parametrize("special", [False, True], ids=["finite", "special"])
def test_random_straight_line_programs(fmt, special, seeds):
    """Every random program, in every rounding mode, twice in a row (the second run resumes from
    the first's registers, as a session does): trace == interpreter on the whole state."""
    traced = runs = 0
    for seed in seeds:
        img, rng = _program(seed, fmt, special)
        for rm in RoundingMode:
            ref, fast = ISS(img, trace_after=None), ISS(img, trace_after=1)
            r1, f1 = ref.run(rounding=rm), fast.run(rounding=rm)
            assert f1.state() == r1.state() and f1.issued == r1.issued, (seed, rm)
            r2, f2 = ref.run(rounding=rm, resume=r1, dmem=r1.dmem), fast.run(rounding=rm, resume=f1, dmem=f1.dmem)
            assert f2.state() == r2.state() and f2.issued == r2.issued, (seed, rm)
            traced += fast.traced_runs
            runs += 2
    assert traced > (0.5 if not special else 0.05) * runs, (traced, runs)


def test_trace_falls_back_for_control_flow_cycle_limits_and_ftz():
    fmt = isa.BINARY32
    img, _ = _program(3, fmt, False)
    fast = ISS(img, trace_after=1)
    for kw in ({"ftz": True}, {"cycle_limit": 4}, {"cycle_limit": 4, "ftz": True}):
        assert fast.run(**kw).state() == ISS(img, trace_after=None).run(**kw).state()
    assert fast.traced_runs == 0
    branchy = Image(format=fmt.name, ucode=[isa.encode({"sq_op": SeqOp.BR, "sq_cond": 0, "sq_target": 2}),
                                            0, isa.encode({"sq_op": SeqOp.HALT})])
    fast = ISS(branchy, trace_after=1)
    assert fast.run().state() == ISS(branchy, trace_after=None).run().state() and fast.traced_runs == 0


def test_nan_in_memory_falls_back_to_the_interpreter():
    fmt = isa.BINARY32
    ld = isa.encode({"mem_op": MemOp.LD, "mem_r": 1, "mem_off": 0})
    add = isa.encode({"a_op": AOp.ADD, "a_d": 2, "a_s1": 1, "a_s2": 1, "sq_op": SeqOp.HALT})
    nop = isa.NOP_WORD
    img = Image(format=fmt.name, ucode=[ld, nop, nop, nop, add], data=[0x7FA00000])
    fast = ISS(img, trace_after=1)
    r = fast.run()
    assert r.state() == ISS(img, trace_after=None).run().state()
    assert fast.traced_runs == 0 and r.flags & Flag.NV
    img.data[0] = struct.unpack("<I", struct.pack("<f", 1.5))[0]
    fast = ISS(img, trace_after=1)
    assert fast.run().state() == ISS(img, trace_after=None).run().state() and fast.traced_runs == 1
