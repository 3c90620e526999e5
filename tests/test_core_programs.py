"""Directed programs on the RTL (Amaranth engine) against the ISS: the timing and halting corners
of docs/architecture.md, including programs the assembler rejects but the hardware must still run
exactly like the ISS (write-port priority, the abandoned divide, reserved values).

All programs run in one Amaranth simulation per configuration (the core is reset between them);
cost ~30 s.
"""

import struct

import pytest

from golden import iss
from microasm import engines
from microasm.image import Image
from rtl import isa
from rtl.isa import AddrMode, AluOp, AOp, Cond, HaltReason, MemOp, MOp, RoundingMode, SeqOp, XOp


def W(**f):
    return isa.encode({k: int(v) for k, v in f.items()})


def f32(x):
    return struct.unpack("<I", struct.pack("<f", x))[0]


DATA = [f32(v) for v in (1.0, 2.0, 3.0, -4.5, 0.5, 1e-3, 7.0, 9.0)] + [0] * 8


def img(words, data=DATA, ucode_depth=64, dmem_depth=32, fmt="binary32", entry=0):
    """The image of ``words``, each with the LOOP hints of its address (as the assembler sets them)."""
    return Image(format=fmt, ucode=[isa.with_loop_hints(w, a) for a, w in enumerate(words)], data=list(data),
                 ucode_depth=ucode_depth, dmem_depth=dmem_depth, entry=entry)


HALT = W(sq_op=SeqOp.HALT)
NOP = 0


def ld(r, off, ar=0, mode=AddrMode.DIRECT, **kw):
    return dict(mem_op=MemOp.LD, mem_r=r, mem_ar=ar, mem_mode=mode, mem_off=off & 0xFFFF, **kw)


def st(r, off, ar=0, mode=AddrMode.DIRECT, **kw):
    return dict(mem_op=MemOp.ST, mem_r=r, mem_ar=ar, mem_mode=mode, mem_off=off & 0xFFFF, **kw)


LOADS = [W(**ld(1, 0)), W(**ld(2, 1)), W(**ld(3, 2)), W(**ld(4, 3)), NOP]
LAT = {u: isa.latency(u) for u in isa.UNITS}
FSGN_CHAIN = [W(a_op=AOp.NEG, a_d=5, a_s1=1), W(a_op=AOp.ABS, a_d=6, a_s1=5), W(a_op=AOp.NEG, a_d=7, a_s1=6),
              W(a_op=AOp.CPSGN, a_d=8, a_s1=7, a_s2=4), W(a_op=AOp.MOV, a_d=9, a_s1=8), W(a_op=AOp.NEG, a_d=10, a_s1=9)]
# CYCLE_LIMIT runs that stop the fsgn chain at each of its words (and just before and after it)
FSGN_LIMITS = range(isa.PIPELINE_FILL + len(LOADS), isa.PIPELINE_FILL + len(LOADS) + len(FSGN_CHAIN) + 2)


def land_together(ops):
    """Add-slot words (a_op, unit, fields), longest latency first, issued so that their results
    land in one cycle (NOPs between them)."""
    words, t, top = [], 0, LAT[ops[0][1]]
    for op, unit, f in ops:
        words += [NOP] * (top - LAT[unit] - t) + [W(a_op=op, **f)]
        t = top - LAT[unit] + 1
    return words


# port A over-subscribed: fadd, fcvt and fsgn land together (fsgn's write survives); fadd, fcvt and a
# compare (the compare writes fcc and takes no port: fcvt's write survives); fadd and min (min's
# survives).  fcmp and fsgn, of one latency and one slot, never land together.
PORT_A_PILEUP = (
    land_together([(AOp.ADD, "fadd", dict(a_d=10, a_s1=1, a_s2=2)), (AOp.FTOI, "fcvt", dict(a_d=11, a_s1=4)),
                   (AOp.MOV, "fsgn", dict(a_d=12, a_s1=3))])
    + land_together([(AOp.ADD, "fadd", dict(a_d=15, a_s1=2, a_s2=2)), (AOp.FTOI, "fcvt", dict(a_d=16, a_s1=3)),
                     (AOp.CLT, "fcmp", dict(a_s1=1, a_s2=2))])
    + land_together([(AOp.ADD, "fadd", dict(a_d=13, a_s1=1, a_s2=3)), (AOp.MIN, "fcmp", dict(a_d=14, a_s1=3, a_s2=4))]))

def loop_body(n, count):
    """``loop count`` over an n-instruction body: ar1 += 1 in its first word, ar3 += li in its last
    (li read by ldli ar2 a word before), then HALT."""
    body = [W(al_op=AluOp.ADDI, al_d=1, al_s=1, al_imm=1)]
    if n > 1:
        body += [W(al_op=AluOp.LDLI, al_d=2)] + [NOP] * (n - 3) + [W(al_op=AluOp.ADD, al_d=3, al_s=3, al_imm=2)]
    return [W(sq_op=SeqOp.LOOP, sq_target=n, sq_count=count), *body, HALT]


PROGRAMS = {
    # hardware loops: one-instruction bodies, li, nesting, count 0 (runs once, like the ISS)
    "loop1": [W(sq_op=SeqOp.LOOP, sq_target=1, sq_count=5), W(**st(0, 8, mode=AddrMode.INDEXED), al_op=AluOp.LDLI,
              al_d=1), HALT],
    "loop2": [W(sq_op=SeqOp.LOOP, sq_target=2, sq_count=3), W(al_op=AluOp.LDLI, al_d=2),
              W(**st(0, 8, ar=2, mode=AddrMode.INDEXED), al_op=AluOp.ADDI, al_d=1, al_s=1, al_imm=2), HALT],
    # counts 0, 1, 2 with one- and three-instruction bodies (the hints sq_body1, sq_once, sq_twice):
    # ar1 counts the iterations, ar3 sums li
    **{f"loop{n}_count{c}": loop_body(n, c) for n in (1, 3) for c in (0, 1, 2)},
    # one-instruction inner loops (counts 2 and 1) pushed with an entry below them
    "nested_body1": [W(sq_op=SeqOp.LOOP, sq_target=3 + isa.LOOP_TAIL, sq_count=2),
                     W(sq_op=SeqOp.LOOP, sq_target=2, sq_count=2), W(al_op=AluOp.ADDI, al_d=1, al_s=1, al_imm=1),
                     W(sq_op=SeqOp.LOOP, sq_target=4, sq_count=1), W(al_op=AluOp.ADDI, al_d=2, al_s=2, al_imm=1)]
                    + [W(al_op=AluOp.ADDI, al_d=3, al_s=3, al_imm=1)] * (isa.LOOP_TAIL - 1) + [HALT],
    # an inner loop ending on the outer loop's end (the checker rejects it; the hardware, like the
    # ISS, tests only the innermost loop's end: the inner one pops, the outer one stays, li = its index)
    "nested_same_end": [W(sq_op=SeqOp.LOOP, sq_target=2 + isa.LOOP_TAIL, sq_count=3),
                        W(sq_op=SeqOp.LOOP, sq_target=2 + isa.LOOP_TAIL, sq_count=2)]
                       + [W(al_op=AluOp.ADDI, al_d=1, al_s=1, al_imm=1)] * isa.LOOP_TAIL
                       + [W(al_op=AluOp.LDLI, al_d=2), W(al_op=AluOp.LDLI, al_d=4), HALT],
    "nested4": [W(sq_op=SeqOp.LOOP, sq_target=9, sq_count=2),
                W(sq_op=SeqOp.LOOP, sq_target=8, sq_count=2),
                W(sq_op=SeqOp.LOOP, sq_target=7, sq_count=2),
                W(sq_op=SeqOp.LOOP, sq_target=6, sq_count=3),
                W(al_op=AluOp.ADDI, al_d=1, al_s=1, al_imm=1),
                W(al_op=AluOp.LDLI, al_d=2),
                W(**st(0, 16, ar=2, mode=AddrMode.INDEXED)),
                W(al_op=AluOp.ADDI, al_d=3, al_s=3, al_imm=1),
                W(al_op=AluOp.LDLI, al_d=4),
                W(al_op=AluOp.ADDI, al_d=5, al_s=5, al_imm=1),
                HALT],
    "loop_overflow": [W(sq_op=SeqOp.LOOP, sq_target=9, sq_count=2)] * 5 + [NOP] * 5 + [HALT],
    # (the branch stays out of the last isa.LOOP_TAIL instructions of the body; the halt need not)
    "halt_in_loop": [W(sq_op=SeqOp.LOOP, sq_target=3 + isa.LOOP_TAIL, sq_count=4),
                     W(al_op=AluOp.ADDI, al_d=1, al_s=1, al_imm=1),
                     W(al_op=AluOp.CMPI, al_s=1, al_imm=3), W(sq_op=SeqOp.BR, sq_cond=Cond.NZ, sq_target=4), HALT]
                    + [NOP] * (isa.LOOP_TAIL - 1) + [HALT],
    # calls
    "call_ret": [W(sq_op=SeqOp.CALL, sq_target=4), W(al_op=AluOp.ADDI, al_d=2, al_s=2, al_imm=1),
                 W(sq_op=SeqOp.CALL, sq_target=4), HALT,
                 W(al_op=AluOp.ADDI, al_d=1, al_s=1, al_imm=1), W(sq_op=SeqOp.RET)],
    "call_overflow": [W(sq_op=SeqOp.CALL, sq_target=0, al_op=AluOp.ADDI, al_d=1, al_s=1, al_imm=1)],
    "ret_underflow": [W(al_op=AluOp.LDI, al_d=1, al_imm=7), W(sq_op=SeqOp.RET, al_op=AluOp.LDI, al_d=2, al_imm=9)],
    "call_in_loop": [W(sq_op=SeqOp.LOOP, sq_target=1 + isa.LOOP_TAIL, sq_count=3),
                     W(sq_op=SeqOp.CALL, sq_target=3 + isa.LOOP_TAIL)] + [NOP] * isa.LOOP_TAIL
                    + [HALT, W(al_op=AluOp.ADDI, al_d=1, al_s=1, al_imm=1), W(sq_op=SeqOp.RET)],
    # a LOOP fetched behind a taken branch or call is killed: the entry it pushed in D is dropped
    # (ldli sees li = 0, no loop active); behind a branch not taken it runs
    "loop_after_branch": [W(sq_op=SeqOp.BR, sq_target=3), W(sq_op=SeqOp.LOOP, sq_target=2, sq_count=3), NOP,
                          W(al_op=AluOp.LDLI, al_d=1), W(sq_op=SeqOp.CALL, sq_target=8),
                          W(sq_op=SeqOp.LOOP, sq_target=6, sq_count=2), W(al_op=AluOp.LDLI, al_d=2), HALT,
                          W(al_op=AluOp.LDLI, al_d=3), W(sq_op=SeqOp.RET),
                          W(sq_op=SeqOp.LOOP, sq_target=11, sq_count=5), W(al_op=AluOp.ADDI, al_d=4, al_s=4, al_imm=1),
                          W(al_op=AluOp.LDLI, al_d=5), HALT],
    "loop_after_branch_not_taken": [W(al_op=AluOp.LDI, al_d=1, al_imm=1),
                                    W(sq_op=SeqOp.BR, sq_cond=Cond.Z, sq_target=6),
                                    W(sq_op=SeqOp.LOOP, sq_target=3, sq_count=4),
                                    W(al_op=AluOp.ADDI, al_d=2, al_s=2, al_imm=1, **st(0, 8, mode=AddrMode.INDEXED)),
                                    W(al_op=AluOp.LDLI, al_d=3), HALT, HALT],
    # branches on every condition, taken and not taken
    "branches": [W(al_op=AluOp.LDI, al_d=1, al_imm=0), W(sq_op=SeqOp.BR, sq_cond=Cond.Z, sq_target=3),
                 W(al_op=AluOp.ADDI, al_d=7, al_s=7, al_imm=100),
                 W(al_op=AluOp.CMPI, al_s=1, al_imm=1), W(sq_op=SeqOp.BR, sq_cond=Cond.NN, sq_target=7),
                 W(sq_op=SeqOp.BR, sq_cond=Cond.N, sq_target=7), W(al_op=AluOp.ADDI, al_d=7, al_s=7, al_imm=1),
                 W(sq_op=SeqOp.BR, sq_cond=Cond.NZ, sq_target=9), W(al_op=AluOp.ADDI, al_d=7, al_s=7, al_imm=10),
                 W(sq_op=SeqOp.BR, sq_cond=7, sq_target=11), W(al_op=AluOp.ADDI, al_d=6, al_s=6, al_imm=1), HALT],
    "fp_branch": LOADS + [W(a_op=AOp.CLT, a_s1=1, a_s2=2), NOP, W(sq_op=SeqOp.BR, sq_cond=Cond.FT, sq_target=9),
                          W(al_op=AluOp.LDI, al_d=1, al_imm=1), W(a_op=AOp.CEQ, a_s1=1, a_s2=2),
                          W(sq_op=SeqOp.BR, sq_cond=Cond.FF, sq_target=13, a_op=AOp.CLE, a_s1=2, a_s2=2),
                          W(al_op=AluOp.LDI, al_d=2, al_imm=1), W(sq_op=SeqOp.BR, sq_cond=Cond.FT, sq_target=15),
                          HALT, W(al_op=AluOp.LDI, al_d=3, al_imm=1), HALT, NOP, HALT],
    # exposed pipeline: reading too early gets the old value; writes land after exactly L cycles
    "early_reads": LOADS + [W(a_op=AOp.ADD, a_d=5, a_s1=1, a_s2=2, m_op=MOp.MUL, m_d=6, m_s1=3, m_s2=4),
                            W(a_op=AOp.MOV, a_d=7, a_s1=5), W(a_op=AOp.MOV, a_d=8, a_s1=5),
                            W(a_op=AOp.MOV, a_d=9, a_s1=5), W(a_op=AOp.MOV, a_d=10, a_s1=5, **st(6, 9)),
                            W(a_op=AOp.MOV, a_d=11, a_s1=6, **ld(12, 9)), W(**ld(13, 9)),
                            W(a_op=AOp.MOV, a_d=14, a_s1=12),
                            W(a_op=AOp.MOV, a_d=15, a_s1=12), HALT],
    # write-port / same-register priority (the assembler rejects these; the hardware defines them)
    "port_priority": LOADS + [W(a_op=AOp.ADD, a_d=5, a_s1=1, a_s2=2, m_op=MOp.MUL, m_d=5, m_s1=1, m_s2=2),
                              NOP, W(a_op=AOp.MIN, a_d=6, a_s1=3, a_s2=4, **ld(5, 6)),
                              W(a_op=AOp.NEG, a_d=6, a_s1=1), NOP, NOP, HALT],
    "port_a_oversubscribed": LOADS + [W(a_op=AOp.ADD, a_d=5, a_s1=1, a_s2=2), W(a_op=AOp.FTOI, a_d=6, a_s1=4),
                                      W(a_op=AOp.MAX, a_d=7, a_s1=3, a_s2=4), W(a_op=AOp.ABS, a_d=8, a_s1=4),
                                      W(a_op=AOp.ADD, a_d=9, a_s1=1, a_s2=1), W(a_op=AOp.ITOF, a_d=9, a_s1=6),
                                      NOP, W(a_op=AOp.CPSGN, a_d=9, a_s1=1, a_s2=4)] + PORT_A_PILEUP + [HALT],
    "sincos_same_dest": LOADS + [W(x_op=XOp.SINCOS, x_d=5, x_d2=5, x_s1=4), W(x_op=XOp.SINCOS, x_d=6, x_d2=7, x_s1=3),
                                 W(x_op=XOp.ATAN2, x_d=8, x_s1=1, x_s2=4), HALT],
    "div_abandoned": LOADS + [W(x_op=XOp.DIV, x_d=5, x_s1=1, x_s2=3), NOP, NOP,
                              W(x_op=XOp.SQRT, x_d=6, x_s1=3, x_rm=2), W(x_op=XOp.DIV, x_d=7, x_s1=1, x_s2=0),
                              HALT],
    "halt_in_flight": LOADS + [W(x_op=XOp.COS, x_d=5, x_s1=4, a_op=AOp.SUB, a_d=6, a_s1=1, a_s2=2, sq_op=SeqOp.HALT)],
    "alu_beats_postinc": [W(al_op=AluOp.STRIDE, al_d=1, al_imm=3), W(al_op=AluOp.LDI, al_d=1, al_imm=2),
                          W(**ld(1, 0, ar=1, mode=AddrMode.POSTINC), al_op=AluOp.ADDI, al_d=1, al_s=1, al_imm=5),
                          W(**ld(2, 0, ar=1, mode=AddrMode.POSTINC)), W(**st(2, 0, ar=1, mode=AddrMode.POSTINC)),
                          W(al_op=AluOp.STRIDE, al_d=0, al_imm=5), W(al_op=AluOp.SUB, al_d=3, al_s=0, al_imm=1), HALT],
    "addr_wrap": [W(al_op=AluOp.LDI, al_d=1, al_imm=0xFFFF), W(**ld(1, 2, ar=1)), W(**st(0, 0x41, ar=0)),
                  W(**ld(2, 0xFFFE, ar=1, mode=AddrMode.INDEXED)), NOP, W(**st(2, 33)), HALT],
    # reserved values behave as in the ISS: unknown opcodes are NOPs, rounding 5..7 is dynamic
    "reserved": LOADS + [W(a_op=31, a_d=5, a_s1=1, a_s2=2, sq_op=7), W(a_op=AOp.ADD, a_rm=7, a_d=6, a_s1=1, a_s2=6),
                         W(mem_op=3, mem_r=7, mem_off=2, x_op=7, m_op=3, m_d=9), W(a_op=AOp.FTOD, a_d=10, a_s1=1),
                         NOP, NOP, NOP, HALT],
    "flags": LOADS + [W(x_op=XOp.DIV, x_d=5, x_s1=1, x_s2=0), W(m_op=MOp.MUL, m_d=6, m_s1=3, m_s2=3, m_rm=3),
                      W(a_op=AOp.SUB, a_d=7, a_s1=1, a_s2=1, a_rm=3), W(a_op=AOp.CLT, a_s1=1, a_s2=0), HALT],
    # a chain of zero-latency (fsgn) results, each read by the next word (in R when it is written)
    "fsgn_chain": LOADS + FSGN_CHAIN + [HALT],
    # running off the end of microcode memory
    "pc_range": [NOP] * 16,
    "pc_range_branch": [W(sq_op=SeqOp.BR, sq_target=40)],
}

CONFIGS = {name: {} for name in PROGRAMS}
CONFIGS["pc_range"] = {"ucode_depth": 16}
CONFIGS["pc_range_branch"] = {"ucode_depth": 32}

RUNS = [(name, {}) for name in PROGRAMS] + [
    ("nested4", {"rounding": RoundingMode.RUP, "ftz": True}),
    ("early_reads", {"cycle_limit": 1}),
    ("early_reads", {"cycle_limit": 7}),
    ("branches", {"cycle_limit": 4}),     # the limit passes during a taken branch's bubbles
    ("branches", {"cycle_limit": 5}),
    ("call_ret", {"start_pc": 4}),        # RET with an empty stack
    ("call_ret", {"start_pc": 1}),
    ("loop1", {"start_pc": 60}),          # start beyond the program: NOPs, then PC_RANGE at 64
    ("loop1", {"start_pc": 0xFFFF}),      # start outside microcode memory
    ("halt_in_flight", {"cycle_limit": 6}),
    ("flags", {"rounding": RoundingMode.RDN}),
    # the LOOP that finds the stack full pushes nothing: its (wrong) hints change nothing
    (f"loop_overflow:sq_once@{isa.LOOP_DEPTH}", {}),
] + [("fsgn_chain", {"cycle_limit": n}) for n in FSGN_LIMITS]


# one LOOP hint flipped in the word at address 0 (the LOOP): program, hint field
CORRUPTED = [("loop3_count2", "sq_body1"), ("loop3_count2", "sq_once"), ("loop1_count2", "sq_twice"),
             ("loop1_count1", "sq_once")]
CORRUPT_RUNS = [(f"{name}:{hint}", {}) for name, hint in CORRUPTED]


def _image(name):
    """The image of a run's name: ``program``, or ``program:hint[@address]`` with that LOOP hint
    flipped in the word at the address (default 0)."""
    name, _, flip = name.partition(":")
    image = img(PROGRAMS[name], **CONFIGS[name])
    if flip:
        hint, _, addr = flip.partition("@")
        image.ucode[int(addr or 0)] ^= 1 << isa.field_offset(hint)
    return image


@pytest.fixture(scope="module")
def results():
    """The ISS's and the RTL's results of every run; a corrupted run's reference is the ISS's run of
    the program as assembled."""
    jobs, refs = [], []
    for name, kw in RUNS + CORRUPT_RUNS:
        refs.append(iss.run(_image(name.partition(":")[0]), **kw))
        jobs.append(engines.HarnessJob(_image(name), **kw))
    return refs, engines.run_batch_amaranth(jobs)


@pytest.mark.parametrize("k", range(len(RUNS)), ids=[f"{n}-{kw}" if kw else n for n, kw in RUNS])
def test_program(results, k):
    refs, outs = results
    r, o = refs[k], outs[k]
    assert o.state() == r.state()


@pytest.mark.parametrize("k", range(len(CORRUPT_RUNS)), ids=[n for n, _ in CORRUPT_RUNS])
def test_rtl_follows_the_loop_hints(results, k):
    """With one hint bit flipped the RTL runs another loop than the word's end and count describe
    (the loop push takes the hints, not compares of its own), and the ISS refuses the word."""
    refs, outs = results
    name = CORRUPT_RUNS[k][0]
    assert outs[len(RUNS) + k].state() != refs[len(RUNS) + k].state()
    with pytest.raises(iss.LoopHintFault, match=f"LOOP at pc=0 .*{name.partition(':')[2]} is"):
        iss.run(_image(name))


def test_loop_counts(results):
    """The loop programs run their bodies max(count, 1) times (ar1) with li = 0 .. count - 1 (ar3 sums
    it in the three-word bodies); the RTL gives the same (test_program)."""
    refs, _ = results
    names = [n for n, _ in RUNS]
    for n in (1, 3):
        for c in (0, 1, 2):
            r = refs[names.index(f"loop{n}_count{c}")]
            assert r.aregs[1] == max(c, 1)
            if n > 1:
                assert r.aregs[3] == sum(range(max(c, 1)))
    r = refs[names.index("nested_same_end")]     # the inner loop's two passes, then out of both
    assert (r.aregs[1], r.aregs[4]) == (2 * isa.LOOP_TAIL, 0)


def test_port_a_oversubscribed_loses_results(results):
    """The program does over-subscribe port A: the lower-priority results are lost (registers
    still 0), the surviving ones and the compare's fcc are written."""
    refs, _ = results
    r = refs[[n for n, _ in RUNS].index("port_a_oversubscribed")]
    assert [r.fregs[k] for k in (10, 11, 13, 15)] == [0] * 4
    assert (r.fregs[8], r.fregs[12], r.fregs[14], r.fregs[16], r.fcc) == (f32(4.5), DATA[2], DATA[3], 3, True)


def test_halt_reasons_covered(results):
    refs, _ = results
    seen = {r.halt_reason for r in refs}
    assert seen >= {HaltReason.HALT, HaltReason.CALL_OVERFLOW, HaltReason.RET_UNDERFLOW, HaltReason.LOOP_OVERFLOW,
                    HaltReason.PC_RANGE, HaltReason.CYCLE_LIMIT}


def test_cycle_limit_stops_the_fsgn_chain_at_each_word(results):
    """The fsgn_chain runs halt with the word in I being each fsgn word in turn (not written: its
    register still 0) while the word in R reads it."""
    refs, _ = results
    runs = [refs[k] for k, (n, kw) in enumerate(RUNS) if n == "fsgn_chain" and "cycle_limit" in kw]
    first = len(LOADS)
    stopped = {r.halt_pc for r in runs if r.halt_reason == HaltReason.CYCLE_LIMIT}
    assert stopped >= set(range(first, first + len(FSGN_CHAIN))), sorted(stopped)
    for r in runs:
        if first <= r.halt_pc < first + len(FSGN_CHAIN):
            assert r.fregs[5 + r.halt_pc - first] == 0


@pytest.mark.slow
def test_fsgn_at_latency_1_equals_the_iss():
    """A build with fsgn at latency 1 (combinational: its result reaches the register file's
    write-through in its issue cycle, through port A's early view and combinational selector)
    equals the ISS at that latency: the fsgn chain stopped at each word, and port A over-subscribed
    (fsgn landing with fcmp's result, since their latencies then differ)."""
    from rtl.synth import with_latency
    with with_latency("fsgn", "binary32", 1):
        lat = {u: isa.latency(u) for u in isa.UNITS}
        assert lat["fsgn"] == 1 < lat["fcmp"]
        gap = [NOP] * (lat["fcmp"] - lat["fsgn"] - 1)
        both = [W(a_op=AOp.MAX, a_d=11, a_s1=1, a_s2=2), *gap, W(a_op=AOp.NEG, a_d=12, a_s1=3)]
        runs = [("fsgn_chain", {"cycle_limit": n}) for n in FSGN_LIMITS] + [("fsgn_chain", {})]
        images = [img(PROGRAMS[n]) for n, _ in runs] + [img(LOADS + both + [HALT])]
        kws = [kw for _, kw in runs] + [{}]
        refs = [iss.run(im, **kw) for im, kw in zip(images, kws)]
        outs = engines.run_batch_amaranth([engines.HarnessJob(im, **kw) for im, kw in zip(images, kws)])
    assert isa.latency("fsgn") == LAT["fsgn"]
    for r, o in zip(refs, outs):
        assert o.state() == r.state()
    assert refs[-1].fregs[11] == 0 and refs[-1].fregs[12] == f32(-3.0)    # max lost, neg written
