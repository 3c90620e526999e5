"""RAP's two memories, each a :class:`amaranth.lib.memory.Memory` with a core port and a host port.

* :class:`MicrocodeMemory` — ``depth`` microinstructions of ``isa.WORD_BITS`` bits, stored as
  ``LANES`` 32-bit lanes (the host writes one lane per bus cycle); the core fetches one word per
  cycle (synchronous read: the word addressed in cycle c is on ``f_data`` in cycle c+1).
* :class:`DataMemory` — ``depth`` words of the format width, true dual port: the core port does
  one load (synchronous read, data in the next cycle) or one store (written at the end of the
  cycle) per cycle; the host port reads and writes 32-bit lanes.  When the host and a core store
  write the same word in one cycle, the core's store wins (the host write is dropped).

Block RAM (ECP5 DP16KD).  A DP16KD's read on one port of the address the other port writes in
the same cycle returns an undefined value; a ``Memory`` read port that is not transparent asks
for the old value there, which block RAM cannot give, so ``synth_ecp5`` used to fall back to
flip-flops (131,072 for the 4096-word binary32 data memory).  So here the RTL defines the
collision itself and the block RAM's own value is never used in it:

* the data memory is one 32-bit ``Memory`` per lane (a host write is a whole-word write of one
  lane memory, no byte enables), and every read is *write-through*: a registered address compare
  replaces the read data by the data of a write of the same word in the same cycle (either port).
  A host read of a word the core stores in the same cycle returns the stored value; a core load
  of a word the host writes in the same cycle returns the host's value (``docs/core.md``);
* the microcode memory is written by the host only while the core is idle, when the fetched word
  is discarded (the sequencer starts with an empty pipeline), so a collision is never visible.

Both memories carry the yosys attribute ``no_rw_check`` ("the design does not depend on the value
a read returns when it collides with a write"), which is what the two points above establish; with
it ``synth_ecp5`` maps them to DP16KD without its global ``-no-rw-check`` option.
"""

from amaranth.hdl import Module, Mux, Signal, unsigned
from amaranth.lib import wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from . import isa

__all__ = ["MicrocodeMemory", "DataMemory", "UCODE_LANES"]

UCODE_LANES = (isa.WORD_BITS + 31) // 32
# yosys: the design never uses the value a read returns when it collides with another port's write
NO_RW_CHECK = {"no_rw_check": 1}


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
        m.submodules.mem = mem = Memory(shape=unsigned(32 * UCODE_LANES), depth=self.depth, init=[],
                                        attrs=NO_RW_CHECK)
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
        # The core's store wins over a host write of the same word in the same cycle.
        h_we = Signal(name="h_we_ok")
        m.d.comb += h_we.eq(self.h_we & ~(self.c_we & (self.c_addr == self.h_addr)))
        lane_q = Signal(name="h_lane_q")
        with m.If(self.h_re):
            m.d.sync += lane_q.eq(self.h_lane)
        h_lanes = []
        for k in range(self.lanes):
            c_data, h_data = self._lane(m, k, h_we & (self.h_lane == k))
            m.d.comb += self.c_rdata[32 * k:32 * k + 32].eq(c_data)
            h_lanes.append(h_data)
        if self.lanes == 1:
            m.d.comb += self.h_rdata.eq(Mux(lane_q, 0, h_lanes[0]))
        else:
            m.d.comb += self.h_rdata.eq(Mux(lane_q, h_lanes[1], h_lanes[0]))
        return m

    def _lane(self, m, k, h_we):
        """Lane memory ``k`` (bits 32k+31:32k): returns the core and host read data."""
        mem = Memory(shape=unsigned(32), depth=self.depth, init=[], attrs=NO_RW_CHECK)
        m.submodules[f"lane{k}"] = mem
        c_wdata = self.c_wdata[32 * k:32 * k + 32]
        c_port = (self.c_addr, self.c_re, self.c_we, c_wdata)
        h_port = (self.h_addr, self.h_re, h_we, self.h_wdata)
        out = []
        for name, (addr, re, we, wdata), (o_addr, _, o_we, o_wdata) in (("c", c_port, h_port), ("h", h_port, c_port)):
            wp = mem.write_port()
            rp = mem.read_port(domain="sync")
            m.d.comb += [wp.addr.eq(addr), wp.en.eq(we), wp.data.eq(wdata), rp.addr.eq(addr), rp.en.eq(re)]
            # a write of the same word in this cycle (at most one: the core's store suppresses a
            # colliding host write): the read returns its data, never the RAM's collision value
            hit, byp = Signal(name=f"{name}{k}_collide"), Signal(32, name=f"{name}{k}_bypass")
            with m.If(re):
                m.d.sync += [hit.eq(we | (o_we & (o_addr == addr))), byp.eq(Mux(we, wdata, o_wdata))]
            out.append(Mux(hit, byp, rp.data))
        return out
