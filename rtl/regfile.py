"""The f-register file: ``isa.NUM_FREGS`` registers of the format width.

* ``n_write`` write ports, listed lowest priority first: when several ports write one register
  in one cycle, the highest-numbered port wins (the core orders them C2, C, D, M, A..., L so that
  the priority of ``docs/architecture.md`` holds: L > A > M > D > C > C2).
* ``n_read`` decode-stage read ports with write-through: ``rd_data[k]`` is the value register
  ``rd_addr[k]`` will hold at the start of the next cycle (this cycle's writes included), so an
  operand read in D and registered into I is exactly "the register as it is at the start of the
  issue cycle".
* one debug read port (``dbg_addr``/``dbg_data``, the current value) for the host.
"""

from amaranth.hdl import Cat, Module, Mux, Signal, unsigned
from amaranth.lib import wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from . import isa

__all__ = ["RegFile"]


class RegFile(wiring.Component):
    def __init__(self, width, n_read, n_write, nregs=isa.NUM_FREGS):
        self.width = width
        self.nregs = nregs
        abits = (nregs - 1).bit_length()
        # one narrow signal per port (wide packed vectors simulate slower in Verilator)
        members = {"dbg_addr": In(abits), "dbg_data": Out(width)}
        for p in range(n_write):
            members.update({f"wr_en_{p}": In(1), f"wr_addr_{p}": In(abits), f"wr_data_{p}": In(width)})
        for k in range(n_read):
            members.update({f"rd_addr_{k}": In(abits), f"rd_data_{k}": Out(width)})
        super().__init__(members)
        self.n_read = n_read
        self.n_write = n_write
        self.wr_en = [getattr(self, f"wr_en_{p}") for p in range(n_write)]
        self.wr_addr = [getattr(self, f"wr_addr_{p}") for p in range(n_write)]
        self.wr_data = [getattr(self, f"wr_data_{p}") for p in range(n_write)]
        self.rd_addr = [getattr(self, f"rd_addr_{k}") for k in range(n_read)]
        self.rd_data = [getattr(self, f"rd_data_{k}") for k in range(n_read)]

    def elaborate(self, platform):
        m = Module()
        # The values live in a multi-port memory (an array in the generated Verilog: reads are
        # indexed loads, which simulate much faster than 64-way multiplexers; a synthesiser maps
        # it to flip-flops).  A memory has no reset, so a resettable valid bit per register makes
        # a register read as 0 until its first write after reset.  Priority is resolved first,
        # so at most one port writes any register in a cycle.
        m.submodules.regs = regs = Memory(shape=unsigned(self.width), depth=self.nregs, init=[])
        valid = Signal(self.nregs, name="written")
        en = []
        for p in range(self.n_write):
            e = Signal(name=f"we{p}")
            beaten = [self.wr_en[q] & (self.wr_addr[q] == self.wr_addr[p]) for q in range(p + 1, self.n_write)]
            m.d.comb += e.eq(self.wr_en[p] & ~Cat(*beaten).any() if beaten else self.wr_en[p])
            wp = regs.write_port()
            m.d.comb += [wp.en.eq(e), wp.addr.eq(self.wr_addr[p]), wp.data.eq(self.wr_data[p])]
            with m.If(e):
                m.d.sync += valid.bit_select(self.wr_addr[p], 1).eq(1)
            en.append(e)

        def read(addr, name):
            rp = regs.read_port(domain="comb")
            cur = Signal(self.width, name=name)
            m.d.comb += [rp.addr.eq(addr), cur.eq(Mux(valid.bit_select(addr, 1), rp.data, 0))]
            return cur

        for k in range(self.n_read):
            addr = self.rd_addr[k]
            value = read(addr, f"rd{k}_reg")
            for p in range(self.n_write):
                value = Mux(en[p] & (self.wr_addr[p] == addr), self.wr_data[p], value)
            m.d.comb += self.rd_data[k].eq(value)
        m.d.comb += self.dbg_data.eq(read(self.dbg_addr, "dbg_reg"))
        return m
