"""The ISS implements the timing rules of docs/architecture.md exactly (hand-derived cases)."""

import struct

import pytest

from golden.iss import run
from microasm.assembler import assemble_text
from rtl import isa
from rtl.isa import HaltReason

L = {u: isa.latency(u, "binary32") for u in isa.UNITS}
FILL, BP = isa.PIPELINE_FILL, isa.BRANCH_PENALTY


def f32(x):
    return struct.unpack("<I", struct.pack("<f", x))[0]


def asm(text, check=True, **kw):
    return assemble_text(text, "t.uasm", check=check, **kw)


DATA = ".data\none: .float 1.0\ntwo: .float 2.0\nthree: .float 3.0\nout: .space 8\n.text\n"


def test_straight_line_cycles():
    r = run(asm("nop\nnop\nhalt\n"))
    assert r.cycles == FILL + 3 and r.halt_pc == 2 and r.issued == 3


def test_drain_counts_in_flight_results():
    r = run(asm(DATA + "ld f1, [one]\nld f2, [two]\nnop\ndiv f3, f1, f2 | halt\n"))
    assert r.cycles == FILL + 3 + L["fdiv"]
    assert r.fregs[3] == f32(0.5)


def test_old_value_before_latency_new_value_at_latency():
    # unchecked: read one cycle early gets the old value; at the latency, the new one
    src = DATA + "ld f1, [one]\nld f2, [two]\nnop\nmul f3, f1, f2\n" + "nop\n" * (L["fmul"] - 2) + \
        "mov f4, f3\nmov f5, f3\nnop\nhalt\n"
    r = run(asm(src, check=False))
    assert r.fregs[4] == 0 and r.fregs[5] == f32(2.0)


def test_taken_branch_penalty_and_not_taken():
    r1 = run(asm("jmp t\nnop\nt: halt\n"))
    assert r1.cycles == FILL + 1 + BP + 1
    r2 = run(asm("ldi ar1, 1\nbr z, t\nnop\nt: halt\n"))     # not taken: no penalty
    assert r2.cycles == FILL + 4


def test_hardware_loop_zero_overhead_and_li():
    src = DATA + "loop 5, e\nnop\nnop\ne: st f0, [out + li] | ldli ar3\nhalt\n"
    r = run(asm(src))
    assert r.cycles == FILL + 1 + 5 * 3 + 1
    assert r.aregs[3] == 4


def test_nested_loops():
    src = "ldi ar1, 0\nloop 3, oe\nloop 4, ie\nnop\nnop\nie: addi ar1, ar1, 1\nnop\nnop\noe: nop\nhalt\n"
    r = run(asm(src))
    assert r.aregs[1] == 12
    assert r.cycles == FILL + 2 + 3 * (1 + 4 * 3 + 3) + 1


def test_postincrement_and_stride_and_wrap():
    src = DATA + "ldi ar1, out\nstride ar1, 3\nst f0, [ar1 + 1]+\nst f0, [ar1]+\nldi ar2, 65535\n" \
        "ld f1, [ar2 + two + 1]\nnop\nhalt\n"
    r = run(asm(src))
    out = 3
    assert r.aregs[1] == out + 6 and r.strides[1] == 3
    assert r.fregs[1] == f32(2.0)       # (65535 + 1 + 1) mod 65536 = 1 = two


def test_alu_flags_and_branch_condition():
    r = run(asm("ldi ar1, 3\nt: addi ar1, ar1, -1\nbr nz, t\nhalt\n"))
    assert r.aregs[1] == 0 and r.zflag and not r.nflag
    assert r.cycles == FILL + 1 + 3 * 2 + 2 * BP + 1
    r = run(asm("ldi ar1, 2\ncmpi ar1, 5\nhalt\n"))
    assert r.nflag and not r.zflag and r.aregs[1] == 2


def test_fcc_branch():
    src = DATA + "ld f1, [one]\nld f2, [two]\nnop\nclt f1, f2\nnop\nbr ft, yes\nldi ar1, 1\nyes: halt\n"
    r = run(asm(src))
    assert r.fcc and r.aregs[1] == 0


def test_call_return_and_overflow():
    r = run(asm("call s\nhalt\ns: ret\n"))
    assert r.halt_reason == HaltReason.HALT and r.cycles == FILL + 1 + BP + 1 + BP + 1
    r = run(asm("s: call s\n", check=False))        # the checker rejects it (return stack overflow)
    assert r.halt_reason == HaltReason.CALL_OVERFLOW
    assert r.cycles == FILL + isa.CALL_DEPTH * (1 + BP) + 1
    r = run(asm("ret\n"))
    assert r.halt_reason == HaltReason.RET_UNDERFLOW and r.halt_pc == 0


def test_loop_overflow():
    src = "".join(f"loop 2, e{k}\n" for k in range(isa.LOOP_DEPTH + 1)) + \
        "".join(f"e{k}: nop\n" for k in reversed(range(isa.LOOP_DEPTH + 1)))
    r = run(asm(src, check=False))
    assert r.halt_reason == HaltReason.LOOP_OVERFLOW and r.halt_pc == isa.LOOP_DEPTH


def test_pc_range_and_cycle_limit():
    r = run(asm("nop\n", ucode_depth=4))
    assert r.halt_reason == HaltReason.PC_RANGE and r.halt_pc == 4 and r.cycles == FILL + 4
    r = run(asm("t: jmp t\n"), cycle_limit=100)
    assert r.halt_reason == HaltReason.CYCLE_LIMIT and r.cycles == 100 and r.halt_pc == 0
    r = run(asm(DATA + "ld f1, [one]\nnop\nsqrt f2, f1\nt: jmp t\n"), cycle_limit=10)
    assert r.halt_reason == HaltReason.CYCLE_LIMIT and r.cycles == FILL + 2 + L["fdiv"]


def test_divider_abandons_operation_in_flight():
    src = DATA + "ld f1, [one]\nld f2, [two]\nnop\ndiv f3, f1, f2\nnop\nsqrt f4, f2 | halt\n"
    r = run(asm(src, check=False))
    assert r.fregs[3] == 0 and r.fregs[4] == f32(2.0 ** 0.5)


def test_write_priority_when_two_results_land_together():
    # unchecked: a load and a move landing on f5 in one cycle: port L wins over port A
    gap = L["load"] - L["fsgn"]
    assert gap >= 0
    both = ("ld f5, [three] | mov f5, f2\n" if gap == 0
            else "ld f5, [three]\n" + "nop\n" * (gap - 1) + "mov f5, f2\n")
    src = DATA + "ld f1, [one]\nld f2, [two]\nnop\n" + both + "nop\nhalt\n"
    r = run(asm(src, check=False))
    assert r.fregs[5] == f32(3.0)


def _land_together(ops):
    """``ops`` ((text, unit), longest latency first) issued so that their results land in one cycle."""
    lines, t = [], 0
    top = L[ops[0][1]]
    for text, unit in ops:
        lines += ["nop"] * (top - L[unit] - t) + [text]
        t = top - L[unit] + 1
    return "\n".join(lines) + "\n"


def test_port_a_takes_one_write_per_cycle():
    # unchecked: add, ftoi and abs land in one cycle: port A writes abs (fsgn, the highest priority
    # of isa.PORT_A_UNITS), add's and ftoi's results are lost but ftoi's NX counts; add, ftoi and a
    # compare land together: the compare writes fcc, not a register, and does not take port A, so
    # ftoi's result is written; add and max: max's (fcmp and fsgn, of one latency and one slot,
    # never land together)
    data = DATA.replace(".text\n", "twohalf: .float 2.5\n.text\n")
    src = data + "ld f1, [one]\nld f2, [two]\nld f3, [twohalf]\nnop\n" + _land_together(
        [("add f4, f1, f2", "fadd"), ("ftoi f5, f3", "fcvt"), ("abs f6, f2", "fsgn")])
    src += _land_together([("add f9, f1, f2", "fadd"), ("ftoi f10, f2", "fcvt"), ("clt f1, f2", "fcmp")])
    src += _land_together([("add f7, f1, f2", "fadd"), ("max f8, f1, f2", "fcmp")]) + "halt\n"
    r = run(asm(src, check=False))
    assert (r.fregs[4], r.fregs[5], r.fregs[6]) == (0, 0, f32(2.0))
    assert (r.fregs[9], r.fregs[10], r.fcc) == (0, 2, True)
    assert (r.fregs[7], r.fregs[8]) == (0, f32(2.0))
    assert r.flags == isa.Flag.NX


def test_flags_accumulate_and_rounding_modes():
    src = DATA + "ld f1, [one]\nld f2, [three]\nnop\ndiv f3, f1, f2\ndiv.rtz f4, f1, f2\n"
    img = asm(src + "halt\n", check=False)
    r = run(img)
    assert r.flags == isa.Flag.NX
    third = asm(DATA + "ld f1, [one]\nld f2, [three]\nnop\ndiv f3, f1, f2\n" + "nop\n" * 20 + "halt\n")
    r_dn = run(third, rounding=isa.RoundingMode.RDN)
    r_ne = run(third)
    assert r_ne.fregs[3] == f32(1 / 3) and r_dn.fregs[3] == r_ne.fregs[3] - 1
    assert r.fregs[4] == r_dn.fregs[3]          # the static .rtz suffix beats the dynamic mode


@pytest.mark.parametrize("fmt", ["binary32", "binary64"])
def test_both_formats(fmt):
    src = f".format {fmt}\n.data\na: .float 0.1\nb: .float 0.2\nc: .space 1\n.text\n" \
          "ld f1, [a]\nld f2, [b]\nnop\nadd f3, f1, f2\n" + "nop\n" * (L["fadd"] - 1) + "st f3, [c] | halt\n"
    img = asm(src)
    r = run(img)
    if fmt == "binary64":
        assert r.dmem[2] == struct.unpack("<Q", struct.pack("<d", 0.1 + 0.2))[0]
    else:
        import numpy as np
        want = np.float32(np.float32(0.1) + np.float32(0.2))
        assert r.dmem[2] == int(np.array([want]).view(np.uint32)[0])
