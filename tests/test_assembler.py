"""Assembler and static checker.  The sources in tests/asm/ carry their expected diagnostics
inline, customasm-style: a comment ``; error: TEXT`` (or ``; warning: TEXT``) on the line where
the diagnostic must appear, TEXT being a part of its message.  Every expected diagnostic must
appear and no other error may."""

import re
from pathlib import Path

import pytest

from microasm.assembler import assemble_file, assemble_text
from microasm.errors import SourceError
from rtl import isa

ASM = Path(__file__).parent / "asm"
EXPECT = re.compile(r";\s*(error|warning):\s*(.+?)\s*$")


def expectations(path):
    out = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        m = EXPECT.search(line)
        if m:
            out.append((n, m.group(1), m.group(2)))
    return out


def diagnostics(path):
    try:
        img = assemble_file(path)
    except SourceError as e:
        return e.diagnostics
    return img.warnings


@pytest.mark.parametrize("path", sorted(ASM.glob("*.uasm")), ids=lambda p: p.name)
def test_inline_expectations(path):
    expected = expectations(path)
    got = diagnostics(path)
    for line, sev, text in expected:
        hits = [d for d in got if d.line == line and d.severity == sev and text in d.text]
        assert hits, f"{path.name}:{line}: expected {sev} containing {text!r}; got:\n" + \
            "\n".join(d.render() for d in got)
    unexpected = [d for d in got if d.severity == "error" and not any(
        d.line == line and text in d.text for line, sev, text in expected)]
    assert not unexpected, "unexpected errors:\n" + "\n".join(d.render() for d in unexpected)
    if path.name.startswith("ok_"):
        assert not got


def test_host_state_entries_keep_the_timing_rules():
    """The assembler checks the paths from the default entry only; the host enters
    tests/asm/host_state.uasm at other labels too, so check from each of them."""
    from microasm.checker import check_program
    img = assemble_file(ASM / "host_state.uasm")
    for entry in ("init", "step", "peek", "spin", "bad"):
        start = img.symbols[entry].address
        assert not check_program(img.ucode, img.infos, img.fmt, start, img.ucode_depth), entry


def test_diagnostic_render_has_caret():
    with pytest.raises(SourceError) as exc:
        assemble_text("        mul f1, f2, f3\n        add f4, f1, f1\n        halt\n", "prog.uasm")
    text = str(exc.value)
    first = text.splitlines()[:3]
    early = isa.latency("fmul") - 1
    assert first[0].startswith(f"prog.uasm:2:17: error: f1 is read {early} cycles before the result of 'mul' "
                               "at prog.uasm:1")
    assert first[1] == "        add f4, f1, f1"
    assert first[2] == " " * 16 + "^"


def test_encoding_of_every_slot():
    img = assemble_text(
        "add.rtz f1, f2, f3 | mul.rup f4, f5, f6 | div.rdn f7, f8, f9 | ld f10, [ar3 + 5]+ | "
        "addi ar2, ar1, -1 | loop 7, e\ne: nop\nhalt\n")
    f = isa.decode(img.ucode[0])
    assert (f["a_op"], f["a_rm"], f["a_d"], f["a_s1"], f["a_s2"]) == (isa.AOp.ADD, isa.RM.RTZ, 1, 2, 3)
    assert (f["m_op"], f["m_rm"], f["m_d"], f["m_s1"], f["m_s2"]) == (isa.MOp.MUL, isa.RM.RUP, 4, 5, 6)
    assert (f["x_op"], f["x_rm"], f["x_d"], f["x_s1"], f["x_s2"]) == (isa.XOp.DIV, isa.RM.RDN, 7, 8, 9)
    assert (f["mem_op"], f["mem_r"], f["mem_ar"], f["mem_off"], f["mem_mode"]) == \
        (isa.MemOp.LD, 10, 3, 5, isa.AddrMode.POSTINC)
    assert (f["al_op"], f["al_d"], f["al_s"], f["al_imm"]) == (isa.AluOp.ADDI, 2, 1, 0xFFFF)
    assert (f["sq_op"], f["sq_target"], f["sq_count"]) == (isa.SeqOp.LOOP, 1, 7)
    assert isa.decode(img.ucode[2])["sq_op"] == isa.SeqOp.HALT


def test_sincos_atan2_and_indexed():
    img = assemble_text("sincos f1, f2, f3 | st f4, [7 + li]\natan2 f5, f6, f7\nhalt\n")
    f = isa.decode(img.ucode[0])
    assert (f["x_op"], f["x_d"], f["x_d2"], f["x_s1"]) == (isa.XOp.SINCOS, 1, 2, 3)
    assert (f["mem_op"], f["mem_ar"], f["mem_off"], f["mem_mode"]) == (isa.MemOp.ST, 0, 7, isa.AddrMode.INDEXED)
    g = isa.decode(img.ucode[1])
    assert (g["x_op"], g["x_d"], g["x_s1"], g["x_s2"]) == (isa.XOp.ATAN2, 5, 6, 7)


def test_data_directives_and_symbols():
    img = assemble_text(".data\n.org 16\nk: .float 1.0, -2.5, 0x7f800000, -inf, 1e-45\n"
                        "w: .word -1, 3\nbuf: .space 3\n.text\nhalt\n")
    k = img.symbols["k"]
    assert (k.address, k.size) == (16, 5)
    assert img.data[16:21] == [0x3F800000, 0xC0200000, 0x7F800000, 0xFF800000, 0x00000001]
    assert img.data[21:23] == [0xFFFFFFFF, 3]
    assert img.symbols["buf"].size == 3 and len(img.data) == 26


def test_binary64_constants():
    img = assemble_text(".format binary64\n.data\nk: .float 0.1\n.text\nftod f1, f2\nhalt\n")
    assert img.data == [0x3FB999999999999A]
    assert img.format == "binary64"


def test_expressions_and_equ():
    img = assemble_text(".equ A, (3 + 4) * 2\n.equ B, A << 2 ^ 1\nldi ar1, B - A / 7 % 5\nhalt\n")
    assert isa.decode(img.ucode[0])["al_imm"] == ((14 << 2) ^ 1) - (14 // 7 % 5)


def test_include(tmp_path):
    (tmp_path / "lib.uasm").write_text(".equ K, 5\nsub1: ret\n")
    (tmp_path / "main.uasm").write_text('call sub1 | ldi ar1, K\nhalt\n.include "lib.uasm"\n')
    img = assemble_file(tmp_path / "main.uasm")
    assert img.symbols["sub1"].address == 2
    (tmp_path / "loop.uasm").write_text('.include "loop.uasm"\n')
    with pytest.raises(SourceError, match="recursive include"):
        assemble_file(tmp_path / "loop.uasm")


def test_format_conflicts():
    with pytest.raises(SourceError, match="source says binary64 but binary32 was requested"):
        assemble_text(".format binary64\nhalt\n", fmt="binary32")


def test_alu_postincrement_same_register():
    with pytest.raises(SourceError, match="written by the address ALU and post-incremented"):
        assemble_text("ld f1, [ar1]+ | addi ar1, ar1, 1\nhalt\n")


def test_waw_warning():
    img = assemble_text("mul f1, f2, f3\nmov f1, f4\nnop\nnop\nnop\nhalt\n")
    assert any("written out of order" in w.text for w in img.warnings)


def test_depths_are_checked():
    with pytest.raises(SourceError, match="beyond the text memory"):
        assemble_text(".org 15\nnop\nhalt\n", ucode_depth=16)


@pytest.mark.parametrize("section,depth_kw,body", [
    ("data", "dmem_depth", ".data\nx: .space {fill}\n.float 1.0, 2.0\n.float 3.0\n.word 4\n.space 2\n.text\nhalt\n"),
    ("text", "ucode_depth", "{code}halt\nnop\nnop\n.raw 0\n"),
])
def test_memory_overflow_reported_once(section, depth_kw, body):
    """Issue 11, bug 9: after a section overflows its memory, later lines are not each reported."""
    depth = 16
    text = body.format(fill=depth - 1, code="nop\n" * (depth - 1))
    with pytest.raises(SourceError) as exc:
        assemble_text(text, "p.uasm", **{depth_kw: depth})
    errs = [d for d in exc.value.diagnostics if d.severity == "error"]
    assert len(errs) == 1, "\n".join(d.render() for d in errs)
    assert f"{section} address {depth} is beyond the {section} memory (depth {depth})" in errs[0].text
    first_past = {"data": 3, "text": depth + 1}[section]
    assert errs[0].line == first_past
