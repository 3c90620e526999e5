"""The example programs: results against independent NumPy float32 computations in the same
operation order (bit for bit), and exact cycle counts derived from the ISA's latencies."""

import numpy as np
import pytest

from golden.iss import ISS
from microasm.assembler import assemble_file
from rtl import isa

from .conftest import EXAMPLES

F32 = np.float32
L = {u: isa.latency(u, "binary32") for u in isa.UNITS}
FILL, BP = isa.PIPELINE_FILL, isa.BRANCH_PENALTY


def bits(a):
    return [int(x) for x in np.asarray(a, dtype=F32).ravel().view(np.uint32)]


def floats(words):
    return np.array(words, dtype=np.uint32).view(F32)


def load(name):
    img = assemble_file(EXAMPLES / name)
    return img, ISS(img)


def put(img, dmem, name, values):
    s = img.symbols[name]
    v = bits(values)
    assert len(v) == s.size
    dmem[s.address:s.address + len(v)] = v


def get(img, res, name):
    s = img.symbols[name]
    return floats(res.dmem[s.address:s.address + s.size])


@pytest.mark.parametrize("seed", range(3))
def test_dot64(seed):
    img, iss = load("dot64.uasm")
    rng = np.random.default_rng(seed)
    a, b = rng.standard_normal(64).astype(F32), rng.standard_normal(64).astype(F32)
    dmem = list(img.data)
    put(img, dmem, "vec_a", a)
    put(img, dmem, "vec_b", b)
    res = iss.run(dmem=dmem)
    s = [F32(0)] * 4
    for i in range(64):
        s[i % 4] = F32(s[i % 4] + F32(a[i] * b[i]))
    expect = F32(F32(s[0] + s[1]) + F32(s[2] + s[3]))
    assert bits(get(img, res, "result")) == bits([expect])
    # 5 set-up microinstructions, a body of 8 run 16 times, and the epilogue: the last product
    # (issued in its 2nd microinstruction) is added into s3 after the multiplier latency, the two
    # levels of the reduction tree each wait one adder latency, and the store waits for the last.
    body, trips = 8, 16
    epilogue = 2 + L["fmul"] + 3 * L["fadd"]
    assert len(img.ucode) == 5 + body + epilogue
    assert res.cycles == FILL + 5 + body * trips + epilogue
    assert res.halt_reason == isa.HaltReason.HALT and res.flags & ~isa.Flag.NX == 0


@pytest.mark.parametrize("seed", range(3))
def test_matmul4(seed):
    img, iss = load("matmul4.uasm")
    rng = np.random.default_rng(seed)
    A, B = rng.standard_normal((4, 4)).astype(F32), rng.standard_normal((4, 4)).astype(F32)
    dmem = list(img.data)
    put(img, dmem, "mat_a", A)
    put(img, dmem, "mat_b", B)
    res = iss.run(dmem=dmem)
    C = np.zeros((4, 4), F32)
    for i in range(4):
        for j in range(4):
            p = [F32(A[i, k] * B[k, j]) for k in range(4)]
            C[i, j] = F32(F32(p[0] + p[1]) + F32(p[2] + p[3]))
    assert bits(get(img, res, "mat_c")) == bits(C)
    # set-up: 2 + 16 loads of B; a row: first product after the load latency, 16 products at one
    # per cycle, then the last product's latency and two adder levels before its store; 4 stores.
    row = L["load"] + 15 + L["fmul"] + 2 * L["fadd"] + 1
    assert res.cycles == FILL + 18 + 4 * row + 1


@pytest.mark.parametrize("seed", range(3))
def test_matvec6(seed):
    img, iss = load("matvec6.uasm")
    rng = np.random.default_rng(seed)
    M, x = rng.standard_normal((6, 6)).astype(F32), rng.standard_normal(6).astype(F32)
    dmem = list(img.data)
    put(img, dmem, "mat_m", M)
    put(img, dmem, "vec_x", x)
    res = iss.run(dmem=dmem)
    y = []
    for i in range(6):
        p = [F32(M[i, k] * x[k]) for k in range(6)]
        y.append(F32(F32(F32(p[0] + p[1]) + F32(p[2] + p[3])) + F32(p[4] + p[5])))
    assert bits(get(img, res, "vec_y")) == bits(y)
    # a row: p2 + p3 can start once the 4th element is loaded and multiplied; then three adder
    # levels (u1, v, y) and the store.  The program also runs in binary64 (tests/test_bridge.py), so
    # it waits for the longer multiplier latency of the two formats.
    mul = max(isa.latency("fmul", f) for f in isa.FORMATS)
    row = 4 + L["load"] + mul + 3 * L["fadd"]
    assert res.cycles == FILL + 8 + 6 * row + 1


def test_matvec6_builtin_data():
    img, iss = load("matvec6.uasm")
    res = iss.run()
    M = np.array(floats(img.data[0:36])).reshape(6, 6)
    x = floats(img.data[36:42])
    assert np.allclose(get(img, res, "vec_y"), M.astype(np.float64) @ x.astype(np.float64), rtol=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_vecwalk(seed):
    img, iss = load("vecwalk.uasm")
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(32).astype(F32)
    dmem = list(img.data)
    put(img, dmem, "vec_x", x)
    res = iss.run(dmem=dmem)
    y = np.array([F32(F32(v * F32(1.5)) + F32(-2.0)) for v in x], F32)
    assert bits(get(img, res, "vec_y")) == bits(y)
    assert bits(get(img, res, "vec_z")) == bits(np.maximum(y, F32(0)))
    n = 32
    walk = L["load"] + L["fmul"] + L["fadd"] + 1            # ld, mul after the load, add, store
    clamp = L["load"] + L["fcmp"] + 1
    assert res.cycles == FILL + 5 + n * walk + (n - 1) * BP + 1 + n * clamp + 1
    assert res.aregs[4] == 0 and res.zflag


def test_norm3():
    img, iss = load("norm3.uasm")
    rng = np.random.default_rng(7)
    v = rng.standard_normal((4, 3)).astype(F32)
    dmem = list(img.data)
    put(img, dmem, "vecs", v)
    res = iss.run(dmem=dmem)
    expect = [np.sqrt(F32(F32(F32(a * a) + F32(b * b)) + F32(c * c)), dtype=F32) for a, b, c in v]
    assert bits(get(img, res, "norms")) == bits(expect)
    # subroutine: 3 loads, products, two adds, sqrt, store + ret; called 4 times from a loop whose
    # body ends in the isa.LOOP_TAIL plain instructions the loop-end rule asks for
    sub = 1 + L["load"] + L["fmul"] + 2 * L["fadd"] + L["fdiv"] + 1
    per_call = 1 + BP + sub + BP + isa.LOOP_TAIL
    assert res.cycles == FILL + 4 + 4 * per_call + 1
    assert bits(get(img, iss.run(), "norms"))[:3] == bits([5.0, 3.0, 7.0])
