"""The LOOP hints (``rtl/isa.py`` ``loop_hints``: ``sq_body1``, ``sq_once``, ``sq_twice``): the
assembler sets them from each LOOP's end, count and address, the checker rejects a word whose hints
disagree with it, and the ISS and ``microasm run`` refuse to run such a LOOP (the RTL's loop push
follows the hints: tests/test_core_programs.py ``test_rtl_follows_the_loop_hints``)."""

import contextlib
import io
from pathlib import Path

import pytest

from golden import iss
from microasm.assembler import assemble_file, assemble_text
from microasm.cli import main
from microasm.errors import SourceError
from rtl import isa
from rtl.isa import SeqOp

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.uasm"))

# loops at several addresses: one-word bodies (counts 1, 2, 3) and longer ones, nested
SOURCE = """
        loop 3, a
a:      addi ar1, ar1, 1
        loop 2, b
b:      addi ar2, ar2, 1
        loop 1, c
c:      addi ar3, ar3, 1
        loop 2, e
        loop 1, d
        addi ar4, ar4, 1
        nop
        nop
d:      nop
        nop
        nop
        nop
e:      nop
        halt
"""


def loop_words(image):
    return [(a, w) for a, w in enumerate(image.ucode) if isa.decode(w)["sq_op"] == SeqOp.LOOP]


def test_assembled_loops_carry_their_hints():
    image = assemble_text(SOURCE)
    loops = loop_words(image)
    assert len(loops) == SOURCE.count("loop ")
    for a, w in loops:
        f = isa.decode(w)
        assert (f["sq_body1"], f["sq_once"], f["sq_twice"]) == \
            (f["sq_target"] == a + 1, f["sq_count"] <= 1, f["sq_count"] <= 2), a
    # every word of every example agrees with its hints (non-LOOP words carry none)
    for path in EXAMPLES:
        img = assemble_file(path)
        assert all(not isa.loop_hint_errors(w, a) for a, w in enumerate(img.ucode)), path.name


def _with_raw(source, addr, word):
    """``source`` with the microinstruction at ``addr`` replaced by ``.raw word`` (same line)."""
    lines = source.splitlines()
    code = [k for k, line in enumerate(lines) if line.split(":")[-1].strip()]
    k = code[addr]
    label = lines[k].split(":")[0] + ":" if ":" in lines[k] else ""
    lines[k] = f"{label:8}.raw 0x{word:x}"
    return "\n".join(lines) + "\n", k + 1


@pytest.mark.parametrize("hint", isa.LOOP_HINTS)
def test_checker_rejects_a_flipped_hint(hint):
    image = assemble_text(SOURCE)
    for a, w in loop_words(image):
        text, line = _with_raw(SOURCE, a, w ^ (1 << isa.field_offset(hint)))
        with pytest.raises(SourceError) as exc:
            assemble_text(text)
        errors = [d for d in exc.value.diagnostics if d.severity == "error"]
        assert [(d.line, f"LOOP hint {hint} is" in d.text) for d in errors] == [(line, True)], a


def test_checker_rejects_a_hint_outside_a_loop():
    image = assemble_text(SOURCE)
    a = len(image.ucode) - 2                        # the nop at e
    text, line = _with_raw(SOURCE, a, image.ucode[a] | 1 << isa.field_offset("sq_once"))
    with pytest.raises(SourceError) as exc:
        assemble_text(text)
    (d,) = exc.value.diagnostics
    assert d.line == line and "in a word that is not a LOOP" in d.text


def test_iss_and_run_refuse_a_loop_with_wrong_hints(tmp_path):
    image = assemble_text(SOURCE)
    a, w = loop_words(image)[1]
    bad = w ^ (1 << isa.field_offset("sq_twice"))
    image.ucode[a] = bad
    with pytest.raises(iss.LoopHintFault, match=f"LOOP at pc={a} .*sq_twice is 0, not 1"):
        iss.run(image)
    path = tmp_path / "p.hex"
    path.write_text(image.ucode_hex())
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["run", str(path), "--engine", "iss"])
    errors = [line for line in err.getvalue().splitlines() if "warning" not in line]
    assert rc == 2 and out.getvalue() == ""
    assert len(errors) == 1 and "undefined on the hardware" in errors[0] and f"pc={a}" in errors[0]


def test_a_loop_the_stack_refuses_needs_no_hints():
    """A LOOP that finds the loop stack full pushes nothing (LOOP_OVERFLOW): its hints are not used,
    so the ISS runs it whatever they are, as the RTL does (test_core_programs.py, loop_overflow:sq_once)."""
    depth = isa.LOOP_DEPTH + 1
    src = "        loop 2, e\n" * depth + "        nop\n" * isa.LOOP_TAIL + "e:      nop\n"
    image = assemble_text(src, check=False)
    a = isa.LOOP_DEPTH
    image.ucode[a] ^= 1 << isa.field_offset("sq_once")
    r = iss.run(image)
    assert (r.halt_reason, r.halt_pc) == (isa.HaltReason.LOOP_OVERFLOW, a)
