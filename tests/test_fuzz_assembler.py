"""Property tests: random text and random token sequences never make the assembler (or the
command line) fail with anything but diagnostics."""

import string

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from microasm.assembler import assemble_text
from microasm.cli import main
from microasm.errors import SourceError

WORDS = ["add", "sub", "mul", "div", "sqrt", "sincos", "atan2", "min", "max", "abs", "neg", "cpsgn", "mov",
         "ceq", "clt", "cle", "ftoi", "itof", "ftod", "ld", "st", "ldi", "addi", "adda", "suba", "cmpi", "stride",
         "ldli", "jmp", "br", "call", "ret", "loop", "halt", "nop", "add.rtz", "mul.rup", "f0", "f1", "f63", "f64",
         "ar0", "ar1", "ar7", "ar9", "li", "z", "nz", "ft", "ff", "lbl", "lbl:", "x:", ".data", ".text", ".float",
         ".word", ".space", ".equ", ".reg", ".org", ".entry", ".format", "binary64", ".include", ".raw", '"f.uasm"',
         "0", "1", "-1", "7", "65535", "65536", "0x10", "1.5", "-2e3", "inf", "nan", ",", "|", "[", "]", "]+", "+",
         "-", "*", "/", "%", "<<", ">>", "(", ")", "&", "^", "~", ":", "=", ";", "@", "\t"]

line = st.lists(st.sampled_from(WORDS), max_size=12).map(" ".join)
program = st.lists(line, max_size=25).map("\n".join)
noise = st.text(alphabet=string.printable + "äß\x00", max_size=400)


def check(text):
    try:
        img = assemble_text(text, "fuzz.uasm")
    except SourceError as e:
        assert e.diagnostics
        for d in e.diagnostics:
            r = d.render()
            assert r.startswith("fuzz.uasm:") or r.startswith("<image>")
            assert ": error: " in r
        return
    assert len(img.ucode) <= img.ucode_depth


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(program)
def test_random_token_programs(text):
    check(text)


@settings(max_examples=200, deadline=None)
@given(noise)
def test_random_text(text):
    check(text)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(program)
def test_cli_never_tracebacks(tmp_path_factory, text):
    d = tmp_path_factory.mktemp("fz")
    src = d / "f.uasm"
    src.write_text(text)
    rc = main(["asm", str(src), "-o", str(d / "f.hex")])
    assert rc in (0, 2)
    if rc == 2:
        assert not (d / "f.hex").exists()
