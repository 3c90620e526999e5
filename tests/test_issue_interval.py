"""The issue-interval rule for every unit (``rtl.isa.issue_rules``), exercised on a folded CORDIC
(issue interval 2, set by patching the ISA table as ``rtl/isa.py``'s ``CORDIC_INTERVAL`` would):
the assembler's checker rejects a too-early issue, the ISS refuses one, the kernel scheduler
spaces the CORDIC operations (compiled kernels assemble and run bit-exact), and the RTL core with
the folded CORDIC equals the ISS."""

import dataclasses

import numpy as np
import pytest

from golden.iss import ISS, IssueFault
from golden.robots import load_robot
from microasm import engines
from microasm.assembler import assemble_text
from microasm.errors import SourceError
from microasm.kernels.kernels import compile_kernel, sample_inputs
from microasm.kernels.runner import assemble, expected_bits, run_compiled
from rtl import isa

FMT = "binary32"


def set_interval(monkeypatch, unit, n, fmt=FMT):
    spec = isa.UNITS[unit]
    monkeypatch.setitem(isa.UNITS, unit, dataclasses.replace(spec, interval={**spec.interval, fmt: n}))


@pytest.fixture
def folded(monkeypatch):
    set_interval(monkeypatch, "cordic", 2)
    return 2


def program(gap, n=4):
    """Loads, then ``n`` CORDIC operations ``gap`` cycles apart, the results stored."""
    ops = ["sin f10, f1", "cos f11, f2", "sincos f12, f13, f3", "atan2 f14, f1, f2"][:n]
    lines = [".data", "x: .float 0.5, -1.25, 2.0", "out: .space 5", ".text",
             "        ld f1, [x]", "        ld f2, [x + 1]", "        ld f3, [x + 2]"]
    for k, op in enumerate(ops):
        lines.append("        " + op)
        if k < len(ops) - 1:
            lines += ["        nop"] * (gap - 1)
    lines += ["        nop"] * (isa.latency("cordic", FMT) - 1)
    lines += [f"        st f{10 + k}, [out + {k}]" for k in range(5)] + ["        halt"]
    return "\n".join(lines) + "\n"


def test_the_rule_lists_every_unit_with_an_interval_above_1(folded):
    rules = isa.issue_rules(FMT)
    assert rules == {u: spec.interval[FMT] for u, spec in isa.UNITS.items() if spec.interval[FMT] > 1}
    assert rules["cordic"] == folded and rules["fdiv"] == isa.latency("fdiv", FMT)


def test_default_cordic_is_fully_pipelined():
    assert isa.issue_interval("cordic", FMT) == 1 and "cordic" not in isa.issue_rules(FMT)
    assemble_text(program(1), "p.uasm")          # back to back is legal


def test_checker_rejects_a_too_early_cordic_issue(folded):
    with pytest.raises(SourceError) as exc:
        assemble_text(program(folded - 1), "p.uasm")
    errs = exc.value.diagnostics
    assert errs and all("the cordic unit is busy for 1 more cycle" in d.text for d in errs)
    assert len(errs) == 3 and errs[0].line == 9              # each of the three later operations
    assemble_text(program(folded), "p.uasm")                 # the interval apart: legal


def test_the_rule_holds_for_any_unit(monkeypatch):
    """Not only the x slot: a multiplier with interval 3 (a patched ISA) is checked the same way."""
    set_interval(monkeypatch, "fmul", 3)
    text = "        mul f1, f2, f3\n        nop\n        mul f4, f2, f3\n        halt\n"
    with pytest.raises(SourceError) as exc:
        assemble_text(text, "p.uasm")
    (err,) = exc.value.diagnostics
    assert err.line == 3 and err.col == 9 and "the fmul unit is busy for 1 more cycle" in err.text
    with pytest.raises(IssueFault, match="fmul issued at pc=2"):
        ISS(assemble_text(text, "p.uasm", check=False)).run()
    assemble_text(text.replace("nop", "nop\n        nop", 1), "p.uasm")


def test_checker_follows_the_interval_around_a_loop(folded):
    text = "        loop 3, end\nend:    sin f2, f1\n        halt\n"
    with pytest.raises(SourceError, match="the cordic unit is busy"):
        assemble_text(text, "p.uasm")
    assemble_text("        loop 3, end\n        sin f2, f1\nend:    nop\n        halt\n", "p.uasm")


def test_iss_refuses_a_too_early_issue_and_agrees_when_spaced(monkeypatch, folded):
    early = assemble_text(program(folded - 1), "p.uasm", check=False)
    with pytest.raises(IssueFault, match=f"cordic issued at pc=4 in cycle {isa.PIPELINE_FILL + 4}, 1 cycle"):
        ISS(early).run()
    spaced = assemble_text(program(folded), "p.uasm")
    got = ISS(spaced).run()
    set_interval(monkeypatch, "cordic", 1)
    want = ISS(spaced).run()              # the folding changes nothing but the issue rule
    assert got.state() == want.state() and got.halt_reason == isa.HaltReason.HALT


def test_traced_iss_keeps_the_interval(folded):
    """The ISS's compiled trace takes programs with a folded unit: on a spaced program it equals
    the interpreter; an early issue it leaves to the interpreter, which raises the IssueFault."""
    spaced = assemble_text(program(folded), "p.uasm")
    fast, ref = ISS(spaced, trace_after=1), ISS(spaced, trace_after=None)
    for _ in range(2):
        got, want = fast.run(), ref.run()
        assert got.state() == want.state() and got.cycles == want.cycles
    assert fast.traced_runs >= 1
    early = ISS(assemble_text(program(folded - 1), "p.uasm", check=False), trace_after=1)
    for _ in range(2):
        with pytest.raises(IssueFault, match="cordic issued at pc=4"):
            early.run()
    assert early.traced_runs == 0


def test_engines_refuse_an_early_issue_in_one_line(folded):
    """A program from outside the assembler's checker (an image) that issues the folded unit too
    early: the iss engine stops with one UsageError line, not a traceback."""
    from microasm.errors import UsageError
    early = assemble_text(program(folded - 1), "p.uasm", check=False)
    with pytest.raises(UsageError) as info:
        engines.run_image(early, "iss", rounding=isa.RoundingMode.RNE, ftz=False, cycle_limit=0)
    assert str(info.value) == (f"cordic issued at pc=4 in cycle {isa.PIPELINE_FILL + 4}, 1 cycle(s) before its "
                               f"issue interval {folded} has passed; the result is undefined on the hardware "
                               "(the assembler's checker rejects such a program)")


def test_random_programs_keep_the_interval(folded):
    """The random-program generator spaces CORDIC operations: its programs assemble (the checker
    accepts them) and run on the ISS without an IssueFault."""
    from microasm import randprog
    cordic = {o.op for o in isa.OPS if o.unit == "cordic"}
    issued = 0
    for seed in range(12):
        _text, img = randprog.generate_image(seed)
        issued += sum(isa.decode(w)["x_op"] in cordic for w in img.ucode)
        assert ISS(img).run().halt_reason is not None
    assert issued > 12


@pytest.mark.parametrize("kernel", ["fk", "jacobian"])
def test_scheduler_spaces_cordic_operations(folded, kernel):
    robot = load_robot("puma560")
    ck = compile_kernel(kernel, robot, FMT)
    img = assemble(ck)                    # the checker proves the spacing under interval 2
    cordic = {o.op for o in isa.OPS if o.unit == "cordic"}
    at = [t for t, w in enumerate(img.ucode) if isa.decode(w)["x_op"] in cordic]   # straight line: t = cycle
    assert len(at) > 1 and min(b - a for a, b in zip(at, at[1:])) >= folded
    assert ck.bounds["xfn"] >= (len(at) - 1) * folded + 1
    v = sample_inputs(kernel, robot, np.random.default_rng(5))
    outs, res = run_compiled(ck, v, image=img)
    assert res.halt_reason == isa.HaltReason.HALT and res.cycles == ck.cycles
    exp = expected_bits(ck, v)
    assert all(list(outs[k]) == list(exp[k]) for k in outs)


@pytest.mark.slow
def test_rtl_core_with_folded_cordic_equals_the_iss(folded):
    from rtl.cordic import Cordic
    unit = Cordic(FMT)
    unit._MustUse__silence = True                 # built for its parameters only
    assert unit.interval == folded and unit.stages * folded == unit.P.N // unit.P.fold_step
    text = program(folded)                        # its length follows the CORDIC latency
    n = len(assemble_text(text, "p.uasm").ucode)
    image = assemble_text(text, "p.uasm", ucode_depth=max(64, 1 << (n - 1).bit_length()), dmem_depth=16)
    ref = ISS(image).run()
    (out,) = engines.run_batch_amaranth([engines.HarnessJob(image)])
    assert out.state() == ref.state()
