"""The static checker's loop- and return-stack depth follows calls (issue 11, bug 8).

Each program is generated from ``rtl.isa.LOOP_DEPTH`` / ``CALL_DEPTH`` and, assembled without the
checker, run on the ISS: the checker rejects exactly the programs that fault at run time, on the
line that faults.  Well under a second."""

import pytest

from golden.iss import ISS
from microasm.assembler import assemble_text
from microasm.errors import SourceError
from rtl import isa


def _nest(depth, body, label="e"):
    """``depth`` nested loops (2 passes each) around ``body`` (lines), each end padded by nops so
    that no sequencer operation is in the last ``isa.LOOP_TAIL`` microinstructions of a body."""
    head = [f"        loop 2, {label}{k}" for k in range(depth)]
    tail = []
    for k in reversed(range(depth)):
        tail += ["        nop"] * (isa.LOOP_TAIL - 1) + [f"{label}{k}:    nop"]
    return head + body + tail


def loop_program(caller_depth, callee_loops):
    """A call from inside ``caller_depth`` nested loops into a routine with ``callee_loops`` loops."""
    main = _nest(caller_depth, ["        call sub"]) + ["        halt"]
    sub = ["sub:    nop"] + _nest(callee_loops, ["        nop"], "s") + ["        ret"]
    return "\n".join([".text", *main, *sub, ""])


def call_program(calls):
    """A chain of ``calls`` nested calls: main calls r1, r1 calls r2, ..."""
    lines = [".text", "        call r1", "        halt"]
    for k in range(1, calls):
        lines += [f"r{k}:     call r{k + 1}", "        ret"]
    lines += [f"r{calls}:     nop", "        ret", ""]
    return "\n".join(lines)


def _errors(text):
    try:
        assemble_text(text, "prog.uasm")
    except SourceError as e:
        return [d for d in e.diagnostics if d.severity == "error"]
    return []


def _line_of(text, needle):
    return next(n for n, line in enumerate(text.splitlines(), 1) if needle in line)


def _run(text):
    return ISS(assemble_text(text, "prog.uasm", check=False)).run(cycle_limit=100_000)


@pytest.mark.parametrize("caller_depth,callee_loops", [
    (isa.LOOP_DEPTH, 1),                     # the case: 4 deep, a call, a loop in the routine
    (isa.LOOP_DEPTH - 1, 2),
    (1, isa.LOOP_DEPTH),
])
def test_loop_depth_through_a_call_rejected(caller_depth, callee_loops):
    text = loop_program(caller_depth, callee_loops)
    res = _run(text)
    assert res.halt_reason == isa.HaltReason.LOOP_OVERFLOW
    errs = _errors(text)
    assert len(errs) == 1, errs
    assert "loop stack overflow" in errs[0].text and f"holds {isa.LOOP_DEPTH}" in errs[0].text
    assert "through the call at prog.uasm:" in errs[0].text
    # reported on the loop that faults: the one the ISS halts on
    assert errs[0].line == res.halt_pc + 2          # source line = address + 2 (".text", 1-based)


@pytest.mark.parametrize("caller_depth,callee_loops", [
    (isa.LOOP_DEPTH - 1, 1), (0, isa.LOOP_DEPTH), (1, isa.LOOP_DEPTH - 1),
])
def test_loop_depth_within_the_stack_accepted(caller_depth, callee_loops):
    text = loop_program(caller_depth, callee_loops)
    assert _run(text).halt_reason == isa.HaltReason.HALT
    assert _errors(text) == []


def test_call_depth_checked():
    ok = call_program(isa.CALL_DEPTH)
    assert _run(ok).halt_reason == isa.HaltReason.HALT and _errors(ok) == []
    bad = call_program(isa.CALL_DEPTH + 1)
    res = _run(bad)
    assert res.halt_reason == isa.HaltReason.CALL_OVERFLOW
    errs = _errors(bad)
    assert len(errs) == 1 and "return stack overflow" in errs[0].text, errs
    assert errs[0].line == _line_of(bad, f"call r{isa.CALL_DEPTH + 1}")


def test_recursion_rejected():
    text = ".text\n        call f\n        halt\nf:      cmpi ar1, 0\n        call f\n        ret\n"
    errs = _errors(text)
    assert any("return stack overflow" in d.text and d.line == 5 for d in errs), errs


def test_lexical_nesting_still_reported_once():
    text = "\n".join([".text", *_nest(isa.LOOP_DEPTH + 1, ["        nop"]), "        halt", ""])
    errs = _errors(text)
    assert [d.line for d in errs] == [1 + isa.LOOP_DEPTH + 1], errs
    assert f"loops nested {isa.LOOP_DEPTH + 1} deep" in errs[0].text
