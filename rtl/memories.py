"""RAP's two memories, each a :class:`amaranth.lib.memory.Memory` with a core port and a host port.

* :class:`MicrocodeMemory` — ``depth`` microinstructions of ``isa.WORD_BITS`` bits, stored as
  ``LANES`` 32-bit lanes (the host writes one lane per bus cycle); the core fetches one word per
  cycle (synchronous read: the word addressed in cycle c is on ``f_data`` in cycle c+1).
* :class:`DataMemory` — ``depth`` words of the format width, true dual port: the core port does
  one load (synchronous read, data in the next cycle) or one store (written at the end of the
  cycle) per cycle; the host port reads and writes 32-bit lanes.  When the host and a core store
  write the same word in one cycle, the core's store wins (the host write is dropped).
"""

from amaranth.hdl import Module, Signal, unsigned
from amaranth.lib import wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from . import isa

__all__ = ["MicrocodeMemory", "DataMemory", "UCODE_LANES"]

UCODE_LANES = (isa.WORD_BITS + 31) // 32


class MicrocodeMemory(wiring.Component):
    """Ports: ``f_addr``/``f_data`` (core fetch), ``h_addr``/``h_lane``/``h_we``/``h_wdata`` (host
    write of one 32-bit lane; lanes >= ``UCODE_LANES`` are ignored)."""

    def __init__(self, depth):
        self.depth = depth
        self.abits = (depth - 1).bit_length()
        super().__init__({
            "f_addr": In(self.abits),
            "f_data": Out(isa.WORD_BITS),
            "h_addr": In(self.abits),
            "h_lane": In(3),
            "h_we": In(1),
            "h_wdata": In(32),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.mem = mem = Memory(shape=unsigned(32 * UCODE_LANES), depth=self.depth, init=[])
        rp = mem.read_port(domain="sync")
        wp = mem.write_port(granularity=32)
        m.d.comb += [rp.addr.eq(self.f_addr), rp.en.eq(1), self.f_data.eq(rp.data[:isa.WORD_BITS])]
        m.d.comb += [wp.addr.eq(self.h_addr), wp.data.eq(self.h_wdata.replicate(UCODE_LANES))]
        for k in range(UCODE_LANES):
            m.d.comb += wp.en[k].eq(self.h_we & (self.h_lane == k))
        return m


class DataMemory(wiring.Component):
    """Ports: core ``c_addr``, ``c_re``, ``c_rdata`` (cycle after ``c_re``), ``c_we``, ``c_wdata``;
    host ``h_addr`` (data address), ``h_lane``, ``h_re``, ``h_rdata`` (the lane, cycle after
    ``h_re``), ``h_we``, ``h_wdata``.  Lane 1 of a 32-bit memory reads 0 and ignores writes."""

    def __init__(self, width, depth):
        self.width = width
        self.depth = depth
        self.abits = (depth - 1).bit_length()
        self.lanes = width // 32
        super().__init__({
            "c_addr": In(self.abits),
            "c_re": In(1),
            "c_rdata": Out(width),
            "c_we": In(1),
            "c_wdata": In(width),
            "h_addr": In(self.abits),
            "h_lane": In(1),
            "h_re": In(1),
            "h_rdata": Out(32),
            "h_we": In(1),
            "h_wdata": In(32),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.mem = mem = Memory(shape=unsigned(self.width), depth=self.depth, init=[])
        c_rp = mem.read_port(domain="sync")
        h_rp = mem.read_port(domain="sync")
        h_wp = mem.write_port(granularity=32)
        c_wp = mem.write_port()
        m.d.comb += [
            c_rp.addr.eq(self.c_addr), c_rp.en.eq(self.c_re), self.c_rdata.eq(c_rp.data),
            c_wp.addr.eq(self.c_addr), c_wp.en.eq(self.c_we), c_wp.data.eq(self.c_wdata),
            h_rp.addr.eq(self.h_addr), h_rp.en.eq(self.h_re),
            h_wp.addr.eq(self.h_addr), h_wp.data.eq(self.h_wdata.replicate(self.lanes)),
        ]
        # The core's store wins over a host write of the same word in the same cycle.
        h_ok = self.h_we & ~(self.c_we & (self.c_addr == self.h_addr))
        for k in range(self.lanes):
            m.d.comb += h_wp.en[k].eq(h_ok & (self.h_lane == k))
        lane_q = Signal()
        with m.If(self.h_re):
            m.d.sync += lane_q.eq(self.h_lane)
        if self.lanes == 1:
            m.d.comb += self.h_rdata.eq(h_rp.data & ~lane_q.replicate(32))
        else:
            m.d.comb += self.h_rdata.eq(h_rp.data.word_select(lane_q, 32))
        return m
