"""The data memory's collision rules (docs/core.md): reads are write-through (a read returns the word
after the writes of its cycle), a core store wins over a host write of the same word, host lanes.
Amaranth simulator on rtl.memories.DataMemory alone, both formats."""

import pytest

from rtl import isa
from rtl.memories import DataMemory

DEPTH = 16


def _run(width, steps):
    """``steps``: per cycle a dict of port values; returns per cycle (c_rdata, h_rdata) sampled
    in the following cycle (the reads are synchronous)."""
    from amaranth.sim import Simulator
    dut = DataMemory(width, DEPTH)
    ports = ("c_addr", "c_re", "c_we", "c_wdata", "h_addr", "h_lane", "h_re", "h_we", "h_wdata")
    out = []

    async def bench(ctx):
        for step in steps:
            for name in ports:
                ctx.set(getattr(dut, name), step.get(name, 0))
            await ctx.tick()
            for name in ports:
                ctx.set(getattr(dut, name), 0)
            out.append((ctx.get(dut.c_rdata), ctx.get(dut.h_rdata)))

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    return out


def _host_write(addr, value, lane=0):
    return {"h_addr": addr, "h_lane": lane, "h_we": 1, "h_wdata": value}


@pytest.mark.parametrize("fmt", list(isa.FORMATS.values()), ids=list(isa.FORMATS))
def test_write_through_and_store_priority(fmt):
    w = fmt.width
    lanes = w // 32
    new = (0x0BADF00D_CAFE1234 if w == 64 else 0xCAFE1234)
    steps = [
        _host_write(3, 0x11111111),                                   # 0: old value of word 3
        {"h_addr": 3, "h_re": 1, "c_addr": 3, "c_we": 1, "c_wdata": new},   # 1: host reads during a core store
        {"h_addr": 3, "h_re": 1},                                     # 2: host reads the stored value
        {"c_addr": 3, "c_re": 1, **_host_write(3, 0x22222222)},       # 3: core loads during a host write
        {"c_addr": 3, "c_we": 1, "c_wdata": 5, **_host_write(3, 0x33333333)},  # 4: both write: the core wins
        {"h_addr": 3, "h_re": 1, "c_addr": 3, "c_re": 1},             # 5: both read
        {"h_addr": 4, "h_re": 1, **_host_write(4, 0x44444444)},       # 6: host reads the word it writes
        {"h_addr": 4, "h_lane": 1, "h_re": 1},                        # 7: lane 1
    ]
    out = _run(w, steps)
    assert out[1][1] == new & 0xFFFFFFFF                 # the stored value, not the old 0x11111111
    assert out[2][1] == new & 0xFFFFFFFF
    want_load = (new & ~0xFFFFFFFF) | 0x22222222         # the host's lane 0, the rest as stored
    assert out[3][0] == want_load
    assert out[5] == (5, 5)
    assert out[6][1] == 0x44444444
    assert out[7][1] == 0                                # lane 1 of word 4: never written (or absent)
    if lanes == 2:
        steps2 = [_host_write(9, 0xAAAAAAAA, lane=1), _host_write(9, 0x55555555, lane=0),
                  {"c_addr": 9, "c_re": 1}, {"h_addr": 9, "h_lane": 1, "h_re": 1}]
        out2 = _run(w, steps2)
        assert out2[2][0] == 0xAAAAAAAA_55555555
        assert out2[3][1] == 0xAAAAAAAA
    else:
        out2 = _run(w, [_host_write(9, 0xAAAAAAAA, lane=1), {"h_addr": 9, "h_lane": 1, "h_re": 1},
                        {"c_addr": 9, "c_re": 1}])
        assert out2[1][1] == 0 and out2[2][0] == 0        # lane 1 of a 32-bit memory: ignored, reads 0


def test_memories_ask_yosys_for_no_collision_value():
    """Both memories carry ``no_rw_check`` (the RTL never uses a colliding read's RAM value), so
    synth_ecp5 maps them to block RAM without its global -no-rw-check."""
    from amaranth.back import rtlil

    from rtl.memories import MicrocodeMemory
    for make in (lambda: DataMemory(32, DEPTH), lambda: DataMemory(64, DEPTH), lambda: MicrocodeMemory(DEPTH)):
        lines = rtlil.convert(make()).splitlines()
        mems = [k for k, line in enumerate(lines) if line.lstrip().startswith("memory ")]
        assert mems, "no memory in the RTLIL"
        for k in mems:             # the attribute lines just before each memory declaration
            attrs = []
            j = k - 1
            while j >= 0 and lines[j].lstrip().startswith("attribute "):
                attrs.append(lines[j].strip())
                j -= 1
            assert "attribute \\no_rw_check 1" in attrs, lines[k]
