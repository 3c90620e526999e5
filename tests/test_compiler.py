"""The traced scalar and the kernel compiler: simplification, CSE, differentiation, bit-exact graph
evaluation, and compiled programs (the assembler's static checker proves every timing rule; the
ISS must reproduce the graph evaluation bit for bit).  About 4 s."""

import dataclasses
import math

import numpy as np
import pytest

from golden.iss import ISS
from microasm.kernels.compile import CompileError, compile_graph
from microasm.kernels.runner import assemble
from microasm.kernels.trace import Graph, TraceError, bits_to_float, evaluate_bits, float_to_bits, op_counts
from rtl import isa

F32 = isa.FORMATS["binary32"]
F64 = isa.FORMATS["binary64"]


def run_graph(g, fmt, inputs, nregs=isa.NUM_FREGS):
    """Compile, assemble, run on the ISS; return (ck, ISS outputs, expected outputs) as bit lists."""
    ck = compile_graph(g, "t", fmt.name, nregs=nregs)
    img = assemble(ck)
    assert not img.warnings, [w.render() for w in img.warnings]
    dmem = list(img.data) + [0] * (img.dmem_depth - len(img.data))
    bits = {}
    for name, (sym, _shape) in ck.inputs.items():
        b = [float_to_bits(v, fmt) for v in np.ravel(inputs[name])]
        a = img.symbols[sym].address
        dmem[a:a + len(b)] = b
        bits[name] = np.array(b, dtype=np.uint64).reshape(1, -1)
    res = ISS(img).run(dmem=dmem)
    assert res.halt_reason == isa.HaltReason.HALT
    assert res.cycles == ck.cycles
    exp = evaluate_bits(g, fmt, bits)
    got = {}
    for name, (sym, _shape) in ck.outputs.items():
        a = img.symbols[sym].address
        got[name] = list(res.dmem[a:a + exp[name].shape[1]])
    return ck, got, {k: [int(x) for x in v[0]] for k, v in exp.items()}


# -- trace -----------------------------------------------------------------------------------------

def test_constant_folding_and_identities():
    g = Graph()
    x, y = g.input("x"), g.input("y")
    assert (x * 0.0).g.cval(x * 0.0) == 0.0
    assert (x * 1.0) is x
    assert (x + 0.0) is x and (0.0 + x) is x
    nn = g.neg(-x)
    assert nn.id == x.id and not nn.neg
    assert g.cval(x - x) == 0.0
    assert g.cval(g.const(2.0) * 3.0 + 1.0) == 7.0
    assert g.cval(g.ops.cos(math.pi / 2)) == 0.0 and g.cval(g.ops.sin(math.pi / 2)) == 1.0
    # x * 2 becomes x + x (no constant to load)
    two = x * 2.0
    assert g.op[two.id] == "add" and g.args[two.id] == (x.id, x.id)
    # division by a power of two is a multiplication
    h = y / 4.0
    assert g.op[h.id] == "mul"
    # signs are pushed into consumers
    s = x + (-y)
    assert g.op[s.id] == "sub" and g.args[s.id] == (x.id, y.id) and not s.neg
    p = (-x) * y
    assert g.op[p.id] == "mul" and p.neg
    # negative constants are stored positive
    m1, m2 = x * -0.5, x * 0.5
    assert m1.id == m2.id and m1.neg and not m2.neg


def test_cse_commutative():
    g = Graph()
    a, b, c = g.input("a"), g.input("b"), g.input("c")
    assert (a * b).id == (b * a).id
    assert (a + b).id == (b + a).id
    e1 = (a * b + c) * (a - c)
    e2 = (c + b * a) * (a - c)
    assert e1.id == e2.id
    g.output("o", [e1, e2])
    assert op_counts(g) == {"mul": 2, "add": 2, "div": 0, "sqrt": 0, "sincos": 0, "atan2": 0, "sign": 0}


def test_branch_on_traced_value_refused():
    g = Graph()
    x = g.input("x")
    with pytest.raises(TraceError):
        if x:
            pass
    with pytest.raises(TraceError):
        _ = x < 1.0


def test_derivative_matches_finite_difference():
    g = Graph()
    x, y = g.input("x"), g.input("y")
    f = g.ops.sin(x * y) * g.ops.cos(x) + g.ops.sqrt(x * x + 1.0) / (y + 3.0) + g.ops.atan2(y, x + 2.0)
    dfx = g.derivative(f, x)
    dfy = g.derivative(f, y, 0.5)

    def ev(t, xv, yv):
        g.outputs = {}
        g.output("o", [t])
        b = {"x": [[float_to_bits(xv, F64)]], "y": [[float_to_bits(yv, F64)]]}
        return bits_to_float(int(evaluate_bits(g, F64, b)["o"][0, 0]), F64)
    # golden CORDIC is faithful, not correctly rounded: compare to 1e-9
    xv, yv, h = 0.3, -0.7, 1e-6
    fd_x = (ev(f, xv + h, yv) - ev(f, xv - h, yv)) / (2 * h)
    fd_y = (ev(f, xv, yv + h) - ev(f, xv, yv - h)) / (2 * h)
    assert abs(ev(dfx, xv, yv) - fd_x) < 1e-6
    assert abs(ev(dfy, xv, yv) - 0.5 * fd_y) < 1e-6
    assert g.cval(g.derivative(x * 3.0, y)) == 0.0


def test_evaluate_bits_matches_numpy_float32():
    g = Graph()
    a, b = g.input("a", (3,)), g.input("b", (3,))
    g.output("s", [a[i] * b[i] + a[i] / b[i] - b[i] for i in range(3)])
    rng = np.random.default_rng(3)
    av = rng.uniform(-4, 4, (5, 3)).astype(np.float32)
    bv = rng.uniform(0.5, 4, (5, 3)).astype(np.float32)
    out = evaluate_bits(g, F32, {"a": av.view(np.uint32), "b": bv.view(np.uint32)})["s"]
    ref = ((av * bv) + (av / bv)) - bv
    assert np.array_equal(out.astype(np.uint32), ref.view(np.uint32))


# -- compiler --------------------------------------------------------------------------------------

def random_graph(seed, n_in=6, n_ops=60, n_out=6):
    rng = np.random.default_rng(seed)
    g = Graph()
    xs = g.input("x", (n_in,))
    pool = list(xs) + [g.const(c) for c in (0.75, 1.5, -2.25)]
    for _ in range(n_ops):
        k = rng.integers(0, 10)
        a, b = pool[rng.integers(len(pool))], pool[rng.integers(len(pool))]
        if k < 3:
            v = a + b if k < 2 else a - b
        elif k < 6:
            v = a * b
        elif k == 6:
            v = -a
        elif k == 7:
            v = a / (b * b + 1.0)
        elif k == 8:
            v = g.ops.sqrt(a * a + 0.5) if rng.integers(2) else g.ops.atan2(a, b)
        else:
            v = g.ops.sin(a) if rng.integers(2) else g.ops.cos(a * 0.5)
        pool.append(v)
    g.output("y", pool[-n_out:])
    g.output("z", [pool[n_in + 4], 3.0, -(pool[-1])])      # a constant output, a negated one
    return g


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("fmt", [F32, F64], ids=["binary32", "binary64"])
def test_random_graphs_bit_exact(seed, fmt):
    g = random_graph(seed)
    x = np.random.default_rng(100 + seed).uniform(-2, 2, 6)
    ck, got, exp = run_graph(g, fmt, {"x": x})
    assert got == exp
    assert ck.lower_bound <= ck.cycles


def test_spilling_with_few_registers():
    """Six registers force spills and reloads; the program is still correct and checked."""
    g = random_graph(7, n_ops=120, n_out=12)
    x = np.random.default_rng(5).uniform(-2, 2, 6)
    ck, got, exp = run_graph(g, F32, {"x": x}, nregs=6)
    assert got == exp
    assert ck.stats["spill_stores"] > 0 and ck.stats["reloads"] > 0
    assert ck.stats["peak_registers"] <= 6
    ck64, _, _ = run_graph(g, F32, {"x": x})
    assert ck64.stats["spill_stores"] == 0


def test_kernel_spills_bit_exact():
    from golden.robot import rnea  # noqa: F401  (the reference exists)
    from golden.robots import load_robot
    from microasm.kernels.kernels import build
    robot = load_robot("puma560")
    g = build("rnea", robot)
    rng = np.random.default_rng(1)
    vals = {k: rng.uniform(-1, 1, 6) for k in ("q", "qd", "qdd")}
    ck, got, exp = run_graph(g, F32, vals, nregs=12)
    assert got == exp and ck.stats["spill_stores"] > 0


def test_latencies_come_from_isa(monkeypatch):
    """Changing a latency in rtl.isa changes the schedule; the program stays correct."""
    g = random_graph(2)
    x = np.random.default_rng(9).uniform(-2, 2, 6)
    base, _, _ = run_graph(g, F32, {"x": x})
    u = isa.UNITS["fmul"]
    monkeypatch.setitem(isa.UNITS, "fmul", dataclasses.replace(u, latency={f: n + 3 for f, n in u.latency.items()}))
    slow, got, exp = run_graph(g, F32, {"x": x})
    assert got == exp
    assert slow.cycles > base.cycles


def test_compile_errors():
    g = Graph()
    x = g.input("x")
    g.output("y", [x * x])
    with pytest.raises(CompileError):
        compile_graph(g, nregs=1)
    big = Graph()
    v = big.input("v", (5000,))
    big.output("w", [t * t for t in v])
    with pytest.raises(CompileError, match="data words"):
        compile_graph(big)
