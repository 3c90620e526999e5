"""Pipeline depth is a build parameter: each pipelined unit reads its latency from rtl/isa.py and
places its registers at its cut points (rtl.fpu.common.Pipeline).  Every latency from the minimum
(2: the output register alone) to one beyond all cut points gives the same bit-exact results, exactly
L-1 cycles after issue, one operation per cycle."""

import dataclasses

import pytest

from golden import stimulus
from rtl import isa
from rtl.fpu import engines
from rtl.fpu.add import FPAdd
from rtl.fpu.common import Pipeline
from rtl.fpu.convert import FPConvert
from rtl.fpu.divsqrt import ROUND_CUTS, FPDivSqrt, cuts_for, round_cuts_for, steps_for
from rtl.fpu.mul import FPMul
from tests.test_fpu_units import _check_output, _expected, _ops, simulate_any

UNITS = {"add": (FPAdd, "fadd", "f32_add", "f64_sub"), "mul": (FPMul, "fmul", "f32_mul", "f64_mul"),
         "convert": (FPConvert, "fcvt", "i32_to_f32", "f64_to_f32")}


def _latencies(cls):
    """Minimum, the ISA's, one in the middle and one beyond every cut point."""
    top = 2 + len(cls.CUTS) + 1
    return sorted({2, 2 + len(cls.CUTS) // 2, top})


# the quick tier builds each unit at its minimum latency (every cut point collapsed); the slow tier
# at the others
CASES = [pytest.param(u, f, lat, marks=() if lat == 2 else pytest.mark.slow)
         for u, (cls, *_rest) in UNITS.items() for f in ("binary32", "binary64") for lat in _latencies(cls)]


@pytest.mark.parametrize("unit,fmt,lat", CASES)
def test_unit_follows_isa_latency(monkeypatch, unit, fmt, lat):
    cls, uname, fn32, fn64 = UNITS[unit]
    spec = isa.UNITS[uname]
    monkeypatch.setitem(isa.UNITS, uname, dataclasses.replace(spec, latency={**spec.latency, fmt: lat}))
    dut = cls(fmt)
    assert dut.latency == lat
    entries = _ops(unit, fmt)
    issue = list(range(1, len(entries))) + [len(entries) + 2]        # back to back, then a gap
    schedule = {c: (engines.FUNCTIONS[e[0]].op, *e[1:]) for c, e in zip(issue, entries)}
    trace = simulate_any(dut, schedule, issue[-1] + lat + 3)
    out_cycles = {c + lat - 1: e for c, e in zip(issue, entries)}
    assert [c for c, r in enumerate(trace) if r["o_valid"]] == sorted(out_cycles)
    for cyc, entry in out_cycles.items():
        info, exp = _expected(entry, fmt)
        _check_output(trace[cyc], info, exp, entry)
    # a random sample (subnormals, overflow, all rounding modes and fast mode among them)
    info = engines.FUNCTIONS[fn32 if fmt == "binary32" else fn64]
    source = "i32" if info.name.startswith("i32_to_") else None
    ops = stimulus.operands(isa.FORMATS[info.build], 64, info.arity, seed=lat, source=source)
    for rm, ftz in ((isa.RoundingMode.RNE, False), (isa.RoundingMode.RDN, True)):
        rows = engines._rows(info, rm, ftz, ops)
        got, got_flags = engines._finish(info, engines.run_rows_amaranth(unit, fmt, rows))
        want, want_flags = stimulus.reference(info.name, isa.FORMATS[info.build], rm, ftz, ops)
        assert stimulus.compare(info.name, got, got_flags, want, want_flags, nan_any=False).all()


def test_pipeline_places_registers_by_priority():
    from amaranth.hdl import Module, Signal
    m = Module()
    m._MustUse__silence = True       # only the register placement is checked, nothing is built
    pipe = Pipeline(m, "X", 4, ("b", "c", "a"))
    x = Signal(4)
    assert pipe.cut("a", x=x) is x and pipe.stage == 0     # third in priority: no register at L=4
    y = pipe.cut("b", x=x)
    assert y is not x and y.name == "s1_x" and pipe.stage == 1
    z = pipe.cut("c", x=y)
    assert z.name == "s2_x" and pipe.stage == 2
    assert pipe.delay(x, 0, "late").name == "s2_late"
    assert pipe.finish(x=z) is z
    with pytest.raises(ValueError, match="latency 1 is below the minimum 2"):
        Pipeline(m, "X", 1, ("a",))


@pytest.mark.parametrize("cls", [FPAdd, FPMul, FPConvert])
def test_unit_rejects_latency_below_two(monkeypatch, cls):
    spec = isa.UNITS[cls.UNIT]
    monkeypatch.setitem(isa.UNITS, cls.UNIT, dataclasses.replace(spec, latency={**spec.latency, "binary32": 1}))
    with pytest.raises(ValueError, match="latency of at least 2, not 1"):
        cls("binary32")


@pytest.mark.parametrize("fmt,lat", [("binary32", 18),
                                     *(pytest.param("binary32", lat, marks=pytest.mark.slow) for lat in (13, 20)),
                                     *(pytest.param("binary64", lat, marks=pytest.mark.slow) for lat in (20, 33, 35))])
def test_divsqrt_places_round_registers_from_latency(monkeypatch, fmt, lat):
    """Cycles the latency leaves after the recurrence become registers inside the rounding, and
    one beyond the rounding's cut points the issue cycle's register between the leading-zero
    counts and the normalising shifts (cut ``lz``)."""
    spec = isa.UNITS["fdiv"]
    monkeypatch.setitem(isa.UNITS, "fdiv", dataclasses.replace(
        spec, latency={**spec.latency, fmt: lat}, interval={**spec.interval, fmt: lat}))
    dut = FPDivSqrt(fmt)
    assert dut.steps == steps_for(fmt, lat)
    assert dut.round_cuts == round_cuts_for(fmt, lat) == min(len(ROUND_CUTS), lat - 3 - dut.cycles) > 0
    assert dut.lz_cut == (lat - 3 - dut.cycles > len(ROUND_CUTS)) == ("lz" in cuts_for(fmt, lat))
    entries = _ops("divsqrt", fmt)
    issue = [1 + k * lat for k in range(len(entries))]
    schedule = {c: (engines.FUNCTIONS[e[0]].op, *e[1:]) for c, e in zip(issue, entries)}
    trace = simulate_any(dut, schedule, issue[-1] + lat + 2)
    out_cycles = {c + lat - 1: e for c, e in zip(issue, entries)}
    assert [c for c, r in enumerate(trace) if r["o_valid"]] == sorted(out_cycles)
    for cyc, entry in out_cycles.items():
        info, exp = _expected(entry, fmt)
        _check_output(trace[cyc], info, exp, entry)
    for fn in ("div", "sqrt"):
        info = engines.FUNCTIONS[("f32_" if fmt == "binary32" else "f64_") + fn]
        ops = stimulus.operands(isa.FORMATS[fmt], 48, info.arity, seed=lat)
        rows = engines._rows(info, isa.RoundingMode.RUP, False, ops)
        got, got_flags = engines._finish(info, engines.run_rows_amaranth("divsqrt", fmt, rows))
        want, want_flags = stimulus.reference(info.name, isa.FORMATS[fmt], isa.RoundingMode.RUP, False, ops)
        assert stimulus.compare(info.name, got, got_flags, want, want_flags, nan_any=False).all()
