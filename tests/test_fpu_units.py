"""Unit-level checks of the FPU: constructors, the latency contract (exact latency, back-to-back
issue, mixed operations in flight), divide/sqrt busy/issue-interval/abandon behaviour, Verilator
lint of every unit's Verilog, the engine interface, and docs/fpu.md against rtl/isa.py.

Cost: ~25 s (Amaranth simulations of a few dozen cycles per unit, 12 lint runs).
"""

from pathlib import Path

import numpy as np
import pytest
from amaranth.sim import Simulator

from golden import stimulus
from rtl import isa
from rtl.fpu import engines
from rtl.fpu.add import FPAdd
from rtl.fpu.compare import FPCompare
from rtl.fpu.convert import FPConvert
from rtl.fpu.divsqrt import FPDivSqrt
from rtl.fpu.mul import FPMul
from rtl.fpu.sign import FPSign

UNITS = {"add": (FPAdd, "fadd"), "mul": (FPMul, "fmul"), "divsqrt": (FPDivSqrt, "fdiv"),
         "convert": (FPConvert, "fcvt"), "compare": (FPCompare, "fcmp"), "sign": (FPSign, "fsgn")}
FMTS = ["binary32", "binary64"]
# issue 10 (timing closure on LFE5U-85F-8, docs/fpga.md): the fewest stages that meet 100 MHz
# (binary32) / 80 MHz (binary64); binary32 / binary64
BOUNDS = {"fadd": (7, 7), "fmul": (7, 8), "fcvt": (5, 5), "fcmp": (2, 2), "fsgn": (2, 2)}
DOCS = Path(__file__).resolve().parents[1] / "docs" / "fpu.md"


# ------------------------------------------------------------------------------ constructors

@pytest.mark.parametrize("unit", UNITS)
@pytest.mark.parametrize("bad", ["binary16", 32, None, isa.Format("binary32", "f32", 32, 8, 22)])
def test_constructor_rejects_bad_format(unit, bad):
    cls = UNITS[unit][0]
    with pytest.raises(TypeError) as exc:
        cls(bad)
    assert str(exc.value) == (f"{cls.__name__}: fmt must be rtl.isa.BINARY32 or rtl.isa.BINARY64 "
                              f"(or 'binary32'/'binary64'), not {bad!r}")


@pytest.mark.parametrize("unit", UNITS)
@pytest.mark.parametrize("fmt", FMTS)
def test_constructor_accepts_format_and_name(unit, fmt):
    cls, uname = UNITS[unit]
    for f in (fmt, isa.FORMATS[fmt]):
        u = cls(f)
        u._MustUse__silence = True        # constructed for its interface only, never elaborated
        assert u.fmt is isa.FORMATS[fmt]
        assert u.latency == isa.latency(uname, fmt)
        assert len(u.o_result) == isa.FORMATS[fmt].width and len(u.o_flags) == 5
        assert len(u.i_rm) == 2 and len(u.i_ftz) == 1


def test_latency_bounds():
    for uname, bounds in BOUNDS.items():
        for fmt, bound in zip(("binary32", "binary64"), bounds):
            assert isa.latency(uname, fmt) <= bound
            assert isa.issue_interval(uname, fmt) == 1
    assert isa.latency("fdiv", "binary32") <= 19 and isa.latency("fdiv", "binary64") <= 35


def test_latency_within_the_cut_points():
    """No unit is built deeper than its cut points (beyond them a latency only adds delay
    registers)."""
    from rtl.fpu.docs import deepest
    for uname in ("fadd", "fmul", "fcvt", "fdiv"):
        for fmt in FMTS:
            assert 2 <= isa.latency(uname, fmt) <= deepest(uname, fmt)


# ------------------------------------------------------------------------------ simulation helper

def _golden(function, fmt, rm, ftz, a, b):
    ops = np.array([[a, b]], dtype=np.uint64)
    r, f = stimulus.reference(function, fmt, isa.RoundingMode(rm), bool(ftz), ops)
    return int(r[0]), int(f[0])


# operations issued back to back per unit: (function, a, b, rm, ftz) for the binary32 / binary64 build
def _ops(unit, fmt):
    one = 0x3F800000 if fmt == "binary32" else 0x3FF0000000000000
    three = 0x40400000 if fmt == "binary32" else 0x4008000000000000
    tenth = 0x3DCCCCCD if fmt == "binary32" else 0x3FB999999999999A
    big = 0x7F7FFFFF if fmt == "binary32" else 0x7FEFFFFFFFFFFFFF
    sub = 0x00000003 if fmt == "binary32" else 0x0000000000000003
    nan = 0x7F800001 if fmt == "binary32" else 0x7FF0000000000001
    s = "f32" if fmt == "binary32" else "f64"
    if unit == "add":
        return [(f"{s}_add", one, tenth, 0, 0), (f"{s}_sub", one, three, 1, 0), (f"{s}_add", big, big, 0, 0),
                (f"{s}_sub", sub, 0, 2, 1), (f"{s}_add", nan, one, 3, 0), (f"{s}_add", tenth, three, 3, 0)]
    if unit == "mul":
        return [(f"{s}_mul", tenth, three, r, 0) for r in range(4)] + [(f"{s}_mul", big, three, 1, 0),
                                                                       (f"{s}_mul", sub, tenth, 0, 0)]
    if unit == "convert":
        ops = [(f"{s}_to_i32", three, 0, 0, 0), (f"i32_to_{s}", 0xFFFFFFFD, 0, 0, 0),
               (f"{s}_to_i32", tenth, 0, 3, 0), (f"i32_to_{s}", 0x7FFFFFFF, 0, 2, 0), (f"{s}_to_i32", nan, 0, 0, 0)]
        if fmt == "binary64":
            ops += [("f64_to_f32", tenth, 0, 0, 0), ("f32_to_f64", 0x3DCCCCCD, 0, 0, 0), ("f64_to_f32", big, 0, 1, 0)]
        return ops
    if unit == "compare":
        return [(f"{s}_lt", one, three, 0, 0), (f"{s}_min", three, one, 0, 0), (f"{s}_eq", nan, nan, 0, 0),
                (f"{s}_max", nan, tenth, 0, 0), (f"{s}_le_quiet", three, three, 0, 0), (f"{s}_lt", three, one, 0, 0)]
    if unit == "sign":
        return [(f"{s}_abs", one | (1 << (isa.FORMATS[fmt].width - 1)), 0, 0, 0), (f"{s}_neg", three, 0, 0, 0),
                (f"{s}_copysign", tenth, nan | (1 << (isa.FORMATS[fmt].width - 1)), 0, 0), (f"{s}_mov", nan, 0, 0, 0)]
    if unit == "divsqrt":
        return [(f"{s}_div", one, three, 0, 0), (f"{s}_sqrt", three, 0, 3, 0), (f"{s}_div", one, 0, 0, 0),
                (f"{s}_div", sub, big, 2, 0)]
    raise KeyError(unit)


def _expected(entry, fmt):
    fn, a, b, rm, ftz = entry
    info = engines.FUNCTIONS[fn]
    return info, _golden(fn, isa.FORMATS[info.build], rm, ftz, a, b)


def _trace_for(unit, fmt, schedule, cycles):
    if unit == "sign":
        # wrap the combinational unit so that the testbench has a clock domain to tick
        dut = engines._wrapped("sign", fmt)
    else:
        dut = UNITS[unit][0](fmt)
    return simulate_any(dut, schedule, cycles)


def simulate_any(dut, schedule, cycles):
    trace = []
    outs = [n for n in ("o_valid", "o_result", "o_flags", "o_fcc", "o_busy") if n in dut.signature.members]

    async def bench(ctx):
        for c in range(cycles):
            if c in schedule:
                op, a, b, rm, ftz = schedule[c]
                for port, v in (("i_op", op), ("i_a", a), ("i_b", b), ("i_rm", rm), ("i_ftz", ftz)):
                    ctx.set(getattr(dut, port), v)
                ctx.set(dut.i_valid, 1)
            else:
                ctx.set(dut.i_valid, 0)
                ctx.set(dut.i_a, 0x5A5A5A5A)
            trace.append({n: ctx.get(getattr(dut, n)) for n in outs})
            await ctx.tick()

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    return trace


def _check_output(rec, info, expected, what):
    bits, flags = expected
    if info.fcc:
        assert rec["o_fcc"] == bits and rec["o_flags"] == flags, (what, rec, expected)
    else:
        assert (rec["o_result"], rec["o_flags"]) == (bits, flags), (what, hex(rec["o_result"]), rec, hex(bits))


@pytest.mark.parametrize("unit", ["add", "mul", "convert", "compare", "sign"])
@pytest.mark.parametrize("fmt", FMTS)
def test_pipelined_latency_and_back_to_back(unit, fmt):
    """Mixed operations issued in consecutive cycles (with a gap) come out exactly L-1 cycles after
    their issue cycle, in order, and o_valid is low in every other cycle."""
    lat = isa.latency(UNITS[unit][1], fmt)
    entries = _ops(unit, fmt)
    issue = list(range(1, 1 + len(entries) - 1)) + [len(entries) + 2]    # back to back, then a gap
    schedule = {}
    for c, (fn, a, b, rm, ftz) in zip(issue, entries):
        schedule[c] = (engines.FUNCTIONS[fn].op, a, b, rm, ftz)
    trace = _trace_for(unit, fmt, schedule, issue[-1] + lat + 4)
    out_cycles = {c + lat - 1: e for c, e in zip(issue, entries)}
    for cyc, rec in enumerate(trace):
        if cyc in out_cycles:
            assert rec["o_valid"] == 1, f"cycle {cyc}: o_valid low"
            info, exp = _expected(out_cycles[cyc], fmt)
            _check_output(rec, info, exp, out_cycles[cyc])
        else:
            assert rec["o_valid"] == 0, f"cycle {cyc}: o_valid high"


@pytest.mark.parametrize("fmt", FMTS)
def test_divsqrt_latency_busy_interval(fmt):
    lat = isa.latency("fdiv", fmt)
    interval = isa.issue_interval("fdiv", fmt)
    entries = _ops("divsqrt", fmt)
    issue = [2 + k * interval for k in range(len(entries))]      # as fast as the interval allows
    schedule = {c: (engines.FUNCTIONS[e[0]].op, *e[1:]) for c, e in zip(issue, entries)}
    trace = _trace_for("divsqrt", fmt, schedule, issue[-1] + lat + 3)
    out_cycles = {c + lat - 1: e for c, e in zip(issue, entries)}
    for cyc, rec in enumerate(trace):
        busy_expected = any(c < cyc <= c + lat - 1 for c in issue)
        assert rec["o_busy"] == busy_expected, f"cycle {cyc}: o_busy {rec['o_busy']}"
        if cyc in out_cycles:
            assert rec["o_valid"] == 1, f"cycle {cyc}: o_valid low"
            info, exp = _expected(out_cycles[cyc], fmt)
            _check_output(rec, info, exp, out_cycles[cyc])
        else:
            assert rec["o_valid"] == 0, f"cycle {cyc}: o_valid high"
    for c in issue[1:]:
        assert trace[c]["o_busy"] == 0       # the next issue cycle sees o_busy low


@pytest.mark.parametrize("fmt", FMTS)
def test_divsqrt_issue_while_busy_abandons(fmt):
    """An operation presented while o_busy is high abandons the one in flight: only the new
    result appears, L-1 cycles after its own issue."""
    lat = isa.latency("fdiv", fmt)
    first, second = _ops("divsqrt", fmt)[0], _ops("divsqrt", fmt)[1]
    schedule = {1: (engines.FUNCTIONS[first[0]].op, *first[1:]), 6: (engines.FUNCTIONS[second[0]].op, *second[1:])}
    trace = _trace_for("divsqrt", fmt, schedule, 6 + lat + 3)
    valid = [c for c, r in enumerate(trace) if r["o_valid"]]
    assert valid == [6 + lat - 1]
    info, exp = _expected(second, fmt)
    _check_output(trace[6 + lat - 1], info, exp, second)
    assert all(trace[c]["o_busy"] for c in range(2, 6 + lat))
    assert not trace[6 + lat]["o_busy"]


@pytest.mark.parametrize("fmt", FMTS)
def test_divsqrt_issue_in_result_cycle(fmt):
    """The documented corner of the abandon rule: an operation presented in the result cycle
    t+L-1 of the one in flight still lets that result out, then runs normally."""
    lat = isa.latency("fdiv", fmt)
    first, second = _ops("divsqrt", fmt)[2], _ops("divsqrt", fmt)[3]
    schedule = {1: (engines.FUNCTIONS[first[0]].op, *first[1:]), lat: (engines.FUNCTIONS[second[0]].op, *second[1:])}
    trace = _trace_for("divsqrt", fmt, schedule, 2 * lat + 2)
    assert [c for c, r in enumerate(trace) if r["o_valid"]] == [lat, 2 * lat - 1]
    for cyc, entry in ((lat, first), (2 * lat - 1, second)):
        info, exp = _expected(entry, fmt)
        _check_output(trace[cyc], info, exp, entry)


# ------------------------------------------------------------------------------ lint

@pytest.mark.parametrize("unit", UNITS)
@pytest.mark.parametrize("fmt", FMTS)
def test_verilator_lint(unit, fmt):
    from rtl.sim.verilator import LINT_WAIVERS, lint, to_verilog
    lint(to_verilog(UNITS[unit][0](fmt), name=f"fpu_{unit}"), f"fpu_{unit}", waivers=LINT_WAIVERS)


# ------------------------------------------------------------------------------ engines

def test_engine_interface_errors():
    ops = np.zeros((2, 2), dtype=np.uint64)
    # TestFloat's fused multiply-add: no RAP unit computes it (CORDIC functions are engine functions)
    with pytest.raises(NotImplementedError, match="'f32_mulAdd' is not an operation of the RTL FPU units"):
        engines.run_verilator("f32_mulAdd", isa.BINARY32, isa.RoundingMode.RNE, False, ops)
    with pytest.raises(NotImplementedError, match="is a binary32 operation, not binary64"):
        engines.run_verilator("f32_add", isa.BINARY64, isa.RoundingMode.RNE, False, ops)
    with pytest.raises(ValueError, match="operands must have shape"):
        engines.run_verilator("f32_add", isa.BINARY32, isa.RoundingMode.RNE, False, ops[:, :1])


def test_engines_agree_on_a_sample():
    fmt = isa.BINARY64
    ops = stimulus.operands(fmt, 60, 2, seed=5)
    for rm in (isa.RoundingMode.RNE, isa.RoundingMode.RUP):
        v = engines.ENGINES["verilator"]("f64_mul", fmt, rm, True, ops)
        a = engines.ENGINES["amaranth"]("f64_mul", fmt, rm, True, ops)
        assert (v[0] == a[0]).all() and (v[1] == a[1]).all()
    v = engines.ENGINES["verilator"]("f64_to_f32", fmt, "rmin", False, ops[:, :1])
    g = stimulus.reference("f64_to_f32", fmt, isa.RoundingMode.RDN, False, ops[:, :1])
    assert (v[0] == g[0]).all() and (v[1] == g[1]).all()
    assert v[0].dtype == np.uint64 and v[1].dtype == np.uint8


# ------------------------------------------------------------------------------ docs

def test_docs_latency_table_matches_isa():
    from rtl.fpu.docs import latency_table
    text = DOCS.read_text()
    assert latency_table() in text, "docs/fpu.md latency table is stale: run python -m rtl.fpu.docs"


@pytest.mark.parametrize("fmt,lat", [("binary32", 10), ("binary64", 17),
                                     pytest.param("binary64", 10, marks=pytest.mark.slow)])
def test_divsqrt_follows_isa_latency(monkeypatch, fmt, lat):
    """FPDivSqrt derives its digits per cycle from isa.latency: a shorter latency in rtl/isa.py
    (e.g. 17 for binary64, which would beat the 1986 RAP's ~22-cycle divide) needs no RTL change."""
    import dataclasses

    from rtl.fpu.divsqrt import steps_for
    unit = isa.UNITS["fdiv"]
    patched = dataclasses.replace(unit, latency={**unit.latency, fmt: lat}, interval={**unit.interval, fmt: lat})
    monkeypatch.setitem(isa.UNITS, "fdiv", patched)
    dut = FPDivSqrt(fmt)
    assert dut.latency == lat and dut.steps == steps_for(fmt, lat) and dut.cycles <= lat - 3
    entries = _ops("divsqrt", fmt)
    issue = [1 + k * lat for k in range(len(entries))]
    schedule = {c: (engines.FUNCTIONS[e[0]].op, *e[1:]) for c, e in zip(issue, entries)}
    trace = simulate_any(dut, schedule, issue[-1] + lat + 2)
    out_cycles = {c + lat - 1: e for c, e in zip(issue, entries)}
    assert [c for c, r in enumerate(trace) if r["o_valid"]] == sorted(out_cycles)
    for cyc, entry in out_cycles.items():
        info, exp = _expected(entry, fmt)
        _check_output(trace[cyc], info, exp, entry)
    # and a random sample through the simulator at this latency
    info = engines.FUNCTIONS[("f32" if fmt == "binary32" else "f64") + "_div"]
    ops = stimulus.operands(isa.FORMATS[fmt], 40, 2, seed=lat)
    rows = engines._rows(info, isa.RoundingMode.RUP, False, ops)
    got = engines.run_rows_amaranth("divsqrt", fmt, rows)
    want = stimulus.reference(info.name, isa.FORMATS[fmt], isa.RoundingMode.RUP, False, ops)
    assert (got[:, 0] == want[0]).all() and (got[:, 1] == want[1]).all()


def test_divsqrt_rejects_impossible_latency(monkeypatch):
    import dataclasses
    unit = isa.UNITS["fdiv"]
    monkeypatch.setitem(isa.UNITS, "fdiv", dataclasses.replace(unit, latency={**unit.latency, "binary64": 8}))
    with pytest.raises(ValueError, match=r"cannot meet latency 8: it would need 6 radix-4 digits per cycle"):
        FPDivSqrt("binary64")
