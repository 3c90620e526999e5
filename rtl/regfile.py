"""The f-register file: ``isa.NUM_FREGS`` registers of the format width, read over two pipeline
stages (D and R of ``rtl/sequencer.py``).

* ``n_write`` write ports, listed lowest priority first: when several ports write one register
  in one cycle, the highest-numbered port wins (the core gives it its six ports C2, C, D, M, A, L
  in the order of ``isa.WRITE_PRIORITY``, so that the priority of ``docs/architecture.md`` holds:
  L > A > M > D > C > C2; port A's four units share one port through the core's selector).
* ``n_read`` read ports.  ``rd_addr[k]`` is presented in D (straight from the microcode word) and
  registered here; in the next cycle (R) ``rd_data[k]`` is the value that register will hold at
  the start of the cycle after R (the R cycle's writes included), so an operand registered into
  I is exactly "the register as it is at the start of the issue cycle".
* a debug read for the host: ``dbg_addr`` is registered like a read address (it borrows the last
  read port while ``dbg_en`` is high; the core raises it only while idle, when no operand read
  matters) and ``dbg_data`` is the register's value in the next cycle, from the live bank without
  the write-through (no write lands while the core is idle).

Implementation: a *live-value table* (LVT) multi-port memory built from one-write, one-read RAMs,
the organisation that maps to FPGA distributed RAM (ECP5 ``TRELLIS_DPR16X4``: 16 words x 4 bits,
one synchronous write port and one asynchronous read port):

* bank ``(p, k)`` for write port ``p`` and read port ``k``: a ``nregs`` x ``width`` memory that
  port ``p`` writes and read port ``k`` reads asynchronously (each write port's memory has
  ``n_read`` read ports; the synthesiser replicates it per read port);
* the LVT: per register the number of the port that wrote it last, a ``nregs`` x
  ceil(log2(n_write + 1)) bit memory with one write port per register-file write port and an
  asynchronous read port per read port (the synthesiser maps a memory with several write ports
  to flip-flops; Verilator simulates it as an array, one store per write instead of a compare per
  register and port), and beside it a valid bit per register (flip-flops reset to 0, since a
  memory has no reset): an invalid entry reads as ``n_write``, the code of "never written", which
  reads as 0 (a register reads 0 until its first write after reset).

The read, split over the two stages so that the microcode memory's output drives only
registers:

* D: the address is registered.  The address register is replicated per write port (one copy
  per bank group, each driving one write port's banks) and once for the LVT, with ``keep`` on the
  copies; yosys' opt_merge still merges identical flip-flops into one (measured,
  ``docs/fpga.md``), so in the ECP5 flow today one register per address bit drives all of them.
* R: the LVT and each bank are read asynchronously at the registered address (both already hold
  the writes of the D cycle and before: their writes are synchronous), the live code selects the
  bank, then the write-through takes the R cycle's write to the same register, if any.

Early write ports (``early``, the core's port A): such a port ``p`` has a second view of its
write, ``wt_en_p``/``wt_addr_p``/``wt_data_p``, which only the R cycle's write-through uses; the
banks and the LVT take ``wr_*``.  The core drives it with the write as it will be if the word in
I issues, so the issue decision is not on the write-through's path; the two differ only in a
cycle whose R-stage reads are discarded (``rtl/core.py`` ``_early``).

The banks (``banks``, ``isa.REGFILE_BANKS`` per format) are either

* ``"lutram"``: read asynchronously in R at the registered address, as above (ECP5 distributed
  RAM, ``TRELLIS_DPR16X4``), or
* ``"bram"``: block RAM (ECP5 ``DP16KD``, one per bank and 36 bits): each bank is read
  synchronously at the D address, transparent for its own write port (the D cycle's write to the
  register is what R sees), so R again holds the bank's value at the start of R; the LVT read,
  the bank select and the R cycle's write-through are the same.  It spends 6 x 7 block RAMs per 36 bits of width
  (42 in binary32, 84 in binary64) instead of 2,688 DPR16X4 in binary64, more distributed RAM
  than an LFE5U-85F has.

Priority is resolved before the banks, so at most one port writes a register in a cycle and
the LVT entry names exactly the bank holding the current value.  Both formats take block RAM
in the FPGA build (``isa.REGFILE_BANKS``; binary32: 83.13 MHz against 62.23 with distributed RAM,
``docs/fpga.md``), although a 64-word bank uses 1/8 of a DP16KD (512 x 36); the binary32
Verilator model keeps distributed RAM (``microasm.engines.SIM_BANKS``: less work per cycle).
"""

from amaranth.hdl import Const, Module, Mux, Signal, unsigned
from amaranth.lib import wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from . import isa

__all__ = ["RegFile"]


class RegFile(wiring.Component):
    def __init__(self, width, n_read, n_write, nregs=isa.NUM_FREGS, banks="lutram", early=()):
        if banks not in isa.REGFILE_BANK_KINDS:
            raise ValueError(f"register-file banks must be one of {', '.join(isa.REGFILE_BANK_KINDS)}, "
                             f"not {banks!r}")
        self.banks = banks
        self.width = width
        self.nregs = nregs
        abits = (nregs - 1).bit_length()
        # one narrow signal per port (wide packed vectors simulate slower in Verilator)
        members = {"dbg_en": In(1), "dbg_addr": In(abits), "dbg_data": Out(width)}
        for p in range(n_write):
            members.update({f"wr_en_{p}": In(1), f"wr_addr_{p}": In(abits), f"wr_data_{p}": In(width)})
        self.early = tuple(early)
        for p in self.early:
            members.update({f"wt_en_{p}": In(1), f"wt_addr_{p}": In(abits), f"wt_data_{p}": In(width)})
        for k in range(n_read):
            members.update({f"rd_addr_{k}": In(abits), f"rd_data_{k}": Out(width)})
        super().__init__(members)
        self.n_read = n_read
        self.n_write = n_write
        self.wr_en = [getattr(self, f"wr_en_{p}") for p in range(n_write)]
        self.wr_addr = [getattr(self, f"wr_addr_{p}") for p in range(n_write)]
        self.wr_data = [getattr(self, f"wr_data_{p}") for p in range(n_write)]
        # the writes as the R-stage write-through sees them: ``wt_*`` for the ports in ``early``
        pre = ["wt" if p in self.early else "wr" for p in range(n_write)]
        self.wt_en = [getattr(self, f"{pre[p]}_en_{p}") for p in range(n_write)]
        self.wt_addr = [getattr(self, f"{pre[p]}_addr_{p}") for p in range(n_write)]
        self.wt_data = [getattr(self, f"{pre[p]}_data_{p}") for p in range(n_write)]
        self.rd_addr = [getattr(self, f"rd_addr_{k}") for k in range(n_read)]
        self.rd_data = [getattr(self, f"rd_data_{k}") for k in range(n_read)]

    def _resolve_priority(self, m, wr_en, wr_addr, name):
        """Per write port: its write survives (no higher-priority port writes the same register)."""
        en = []
        for p in range(self.n_write):
            e = Signal(name=f"{name}{p}")
            beaten = [wr_en[q] & (wr_addr[q] == wr_addr[p]) for q in range(p + 1, self.n_write)]
            m.d.comb += e.eq(wr_en[p] & ~_any(beaten) if beaten else wr_en[p])
            en.append(e)
        return en

    def _lvt(self, m, en, addrs):
        """The live-value table, read in R at the registered addresses: per read port the code of
        the write port that holds the register's value at the start of R (``n_write``: never
        written).  A memory (one write port per register-file write port; at most one port's write
        survives per register) read asynchronously, and a valid bit per register (flip-flops, reset:
        a memory has no reset) for "never written".  The writes up to the D cycle's are in both
        (synchronous writes); the R cycle's are the read port's write-through."""
        code_bits = self.n_write.bit_length()          # codes 0..n_write (n_write: never written)
        mem = Memory(shape=unsigned(code_bits), depth=self.nregs, init=[])
        m.submodules.lvt = mem
        valid = Signal(self.nregs, name="lvt_valid")
        new = valid
        for p in range(self.n_write):
            wp = mem.write_port()
            m.d.comb += [wp.en.eq(en[p]), wp.addr.eq(self.wr_addr[p]), wp.data.eq(p)]
            new = new | (en[p] << self.wr_addr[p])
        m.d.sync += valid.eq(new)
        codes = []
        for k, addr in enumerate(addrs):
            rp = mem.read_port(domain="comb")
            live = Signal(code_bits, name=f"rd{k}_live")
            m.d.comb += [rp.addr.eq(addr), live.eq(Mux(valid.bit_select(addr, 1), rp.data, self.n_write))]
            codes.append(live)
        return codes

    def _address_registers(self, m, addrs):
        """Per read port, copies of the registered read address (R stage): one per write port's
        banks and one for the LVT."""
        out = []
        for k, addr in enumerate(addrs):
            copies = []
            for p in range(self.n_write + 1):
                tag = "lvt" if p == self.n_write else p
                r = Signal.like(addr, name=f"rd{k}_addr_r{tag}", attrs={"keep": 1})
                m.d.sync += r.eq(addr)
                copies.append(r)
            out.append(copies)
        return out

    def elaborate(self, platform):
        m = Module()
        en = self._resolve_priority(m, self.wr_en, self.wr_addr, "we")
        addrs = list(self.rd_addr)
        last = self.n_read - 1
        shared = Signal.like(self.rd_addr[last], name="rd_addr_shared")
        m.d.comb += shared.eq(Mux(self.dbg_en, self.dbg_addr, self.rd_addr[last]))
        addrs[last] = shared
        r_addr = self._address_registers(m, addrs)
        codes = self._lvt(m, en, [copies[self.n_write] for copies in r_addr])
        # bank outputs in R: bank_out[p][k], read at write port p's copy of read port k's address
        bank_out = [[None] * self.n_read for _ in range(self.n_write)]
        for p in range(self.n_write):
            mem = Memory(shape=unsigned(self.width), depth=self.nregs, init=[])
            m.submodules[f"bank{p}"] = mem
            wp = mem.write_port()
            m.d.comb += [wp.en.eq(en[p]), wp.addr.eq(self.wr_addr[p]), wp.data.eq(self.wr_data[p])]
            for k in range(self.n_read):
                if self.banks == "bram":       # addressed in D, the D cycle's write passed through
                    rp = mem.read_port(domain="sync", transparent_for=(wp,))
                    m.d.comb += rp.addr.eq(addrs[k])
                else:
                    rp = mem.read_port(domain="comb")
                    m.d.comb += rp.addr.eq(r_addr[k][p])
                bank_out[p][k] = rp.data
        stored = [self._read_port(m, k, codes[k], r_addr[k], [bank_out[p][k] for p in range(self.n_write)])
                  for k in range(self.n_read)]
        # the debug read takes the live bank without the write-through: it is valid only while the
        # core is idle (dbg_en), when the drain has ended and no write lands
        m.d.comb += self.dbg_data.eq(stored[last])
        return m

    def _read_port(self, m, k, live, r_addr, banks):
        """R stage of read port ``k``: the live bank, then the write-through of this cycle's write
        (as the ``wt_*`` view gives it)."""
        stored = Signal(self.width, name=f"rd{k}_reg")
        # a multiplexer tree on the LVT code; codes from n_write up ("never written") read 0
        inputs = banks + [Const(0, self.width)] * ((1 << len(live)) - len(banks))
        m.d.comb += stored.eq(_select(inputs, live))
        # write-through: of this cycle's writes to the register the highest-priority port's, which
        # is the one the banks take (``_resolve_priority``); decided on the hits themselves, so the
        # compares between the write ports' addresses are not on the read's path
        raw = [self.wt_en[p] & (self.wt_addr[p] == r_addr[p]) for p in range(self.n_write)]
        hits = [(raw[p] & ~_any(raw[p + 1:]) if p + 1 < self.n_write else raw[p], self.wt_data[p])
                for p in range(self.n_write)]
        nohit = ~_any(raw)
        value = Signal(self.width, name=f"rd{k}_value")
        m.d.comb += value.eq(_one_hot_or(hits + [(nohit, stored)]))
        m.d.comb += self.rd_data[k].eq(value)
        return stored


def _any(terms):
    out = terms[0]
    for t in terms[1:]:
        out = out | t
    return out


def _one_hot_or(cases):
    """OR of ``value & sel``: the selected value when at most one ``sel`` is high (0 if none)."""
    return _any([Mux(sel, value, 0) for sel, value in cases])


def _select(values, index):
    """``values[index]`` as a balanced multiplexer tree (``index`` in range)."""
    level = list(values)
    bit = 0
    while len(level) > 1:
        level = [Mux(index[bit], level[i + 1], level[i]) if i + 1 < len(level) else level[i]
                 for i in range(0, len(level), 2)]
        bit += 1
    return level[0]
