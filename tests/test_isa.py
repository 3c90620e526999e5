"""The ISA definition is self-consistent and the generated reference table is current."""

import subprocess
import sys

import pytest

from rtl import cordic_params, isa
from rtl.cordic import IPC_CHOICES, core_registers, iterations_per_stage

from .conftest import ROOT


def test_docs_isa_table_is_current():
    committed = (ROOT / "docs" / "isa.md").read_text()
    assert committed == isa.markdown_tables(), \
        "docs/isa.md is stale: regenerate it with `python -m rtl.isa --markdown > docs/isa.md`"


def test_markdown_cli_matches_function():
    out = subprocess.run([sys.executable, "-m", "rtl.isa", "--markdown"], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout
    assert out == isa.markdown_tables()


def test_field_layout():
    assert isa.WORD_BITS == sum(f.width for f in isa.FIELDS)
    assert len({f.name for f in isa.FIELDS}) == len(isa.FIELDS)
    for f in isa.FIELDS:
        if f.enum is not None:
            assert max(f.enum) < (1 << f.width), f.name
    assert isa.amaranth_layout().size == isa.WORD_BITS


@pytest.mark.parametrize("seed", range(20))
def test_encode_decode_roundtrip(seed):
    import random
    rng = random.Random(seed)
    fields = {f.name: rng.randrange(1 << f.width) for f in isa.FIELDS}
    word = isa.encode(fields)
    assert isa.decode(word) == fields
    assert word < (1 << isa.WORD_BITS)


def test_encode_rejects_out_of_range():
    with pytest.raises(ValueError, match="field a_d value 64 does not fit in 6 bits"):
        isa.encode({"a_d": 64})


def test_register_fields_cover_register_files():
    for f in isa.FIELDS:
        if f.name in ("a_d", "a_s1", "a_s2", "m_d", "x_d", "x_d2", "mem_r"):
            assert (1 << f.width) == isa.NUM_FREGS
        if f.name in ("mem_ar", "al_d", "al_s"):
            assert (1 << f.width) == isa.NUM_AREGS


def test_every_op_has_a_unit_and_latency():
    for op in isa.OPS:
        unit = isa.UNITS[op.unit]
        for fmt in isa.FORMATS:
            assert unit.latency[fmt] >= 1
            assert unit.interval[fmt] >= 1
        assert op.slot in isa.SLOT_PREFIX


def _cordic_bound(fmt, issue4):
    """Issue 4's CORDIC bound at two iterations per stage, else the registers of the build's plan
    (its iterations per stage from its latency and issue interval) + 2 splits + 1."""
    ipc = iterations_per_stage(fmt, isa.latency("cordic", fmt), isa.issue_interval("cordic", fmt))
    return issue4 if ipc == IPC_CHOICES[-1] else core_registers(cordic_params.params(fmt).N, ipc) + 3


def test_latency_bounds_of_the_issues():
    # issue 10: the pipeline depths of the ECP5 timing closure (docs/fpga.md), binary32 / binary64:
    # add <= 7 / 7, mul <= 7 / 8, convert <= 5 / 5, compare <= 2, div/sqrt <= 19 / 35;
    # issue 4: CORDIC <= 32 / 60 at two iterations per stage; issue 10 lets the CORDIC run one
    # iteration per cycle for the clock (docs/fpga.md: binary64 folded, binary32 fully pipelined
    # from latency 54): its N iterations alone then take N cycles, so its bound follows its
    # registers plus one (L - 1 registers): A-F (6), the iterations (N / IPC), P1 split in two,
    # stage D split in two (the reduction's add, for the clock), P2 (P3 is unregistered)
    bounds = {"fadd": (7, 7), "fmul": (7, 8), "fcvt": (5, 5), "fcmp": (2, 2), "fdiv": (19, 35),
              "cordic": (_cordic_bound("binary32", 32), _cordic_bound("binary64", 60))}
    for unit, (b32, b64) in bounds.items():
        assert isa.latency(unit, "binary32") <= b32 and isa.latency(unit, "binary64") <= b64
    for unit in ("fadd", "fmul", "fcvt", "fcmp", "cordic"):       # fully pipelined by default
        assert isa.UNITS[unit].pipelined and isa.issue_interval(unit) == 1
    assert isa.issue_rules("binary32") == {"fdiv": isa.latency("fdiv", "binary32")}
    for unit in ("fadd", "fmul", "fcvt", "fcmp", "cordic"):
        assert isa.UNITS[unit].pipelined and isa.issue_interval(unit) == 1


def test_write_priority_tables():
    # every write port once; port A's units are exactly the units on port A, listed lowest priority
    # first with falling latency, so "the later-issued operation wins" (rule 4) holds: two units of
    # equal latency (fcmp, fsgn) are in one slot, so their results never land in one cycle
    assert sorted(p.name for p in isa.WRITE_PRIORITY) == sorted(p.name for p in isa.WritePort)
    assert set(isa.PORT_A_UNITS) == {u for u, info in isa.UNITS.items() if info.port == isa.WritePort.A}
    slots = {o.unit: o.slot for o in isa.OPS}
    for fmt in isa.FORMATS:
        lats = [isa.latency(u, fmt) for u in isa.PORT_A_UNITS]
        assert all(a >= b for a, b in zip(lats, lats[1:])), (fmt, lats)
        for u, v in zip(isa.PORT_A_UNITS, isa.PORT_A_UNITS[1:]):
            assert isa.latency(u, fmt) > isa.latency(v, fmt) or slots[u] == slots[v], (fmt, u, v)


def test_formats():
    assert isa.BINARY32.default_nan == 0x7FC00000
    assert isa.BINARY64.default_nan == 0x7FF8000000000000
    assert isa.BINARY32.bias == 127 and isa.BINARY64.bias == 1023
