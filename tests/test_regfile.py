"""The f-register file on its own (rtl/regfile.py): random traffic on every port, both bank kinds
(distributed RAM and block RAM), against a Python model of its contract: a read address presented
in D gives, in R, the value the register holds at the start of the cycle after R (the writes of the
D and R cycles included; of several writes to one register in a cycle the highest port wins)."""

import random

import pytest
from amaranth.sim import Simulator

from rtl import isa
from rtl.regfile import RegFile

N_READ, N_WRITE, WIDTH = 7, 6, 12      # the core's port counts (rtl/core.py); a narrow datapath


def _reference(traffic, nregs):
    """Per cycle, the expected rd_data (in R) of the addresses presented one cycle earlier."""
    regs = [0] * nregs
    states = []
    for writes, _addrs in traffic:
        for en, addr, data in writes:              # lowest priority first: the last one wins
            if en:
                regs[addr] = data
        states.append(list(regs))                  # the registers at the start of the next cycle
    expect = [None]
    for t in range(1, len(traffic)):
        expect.append([states[t][a] for a in traffic[t - 1][1]])
    return expect


def _traffic(rng, cycles, nregs):
    hot = rng.sample(range(nregs), 4)              # a few registers written and read often
    pick = lambda: rng.choice(hot) if rng.random() < 0.5 else rng.randrange(nregs)  # noqa: E731
    return [([(rng.random() < 0.5, pick(), rng.randrange(1 << WIDTH)) for _ in range(N_WRITE)],
             [pick() for _ in range(N_READ)]) for _ in range(cycles)]


@pytest.mark.parametrize("banks", isa.REGFILE_BANK_KINDS)
def test_random_traffic_matches_the_model(banks):
    nregs = isa.NUM_FREGS
    rf = RegFile(WIDTH, N_READ, N_WRITE, banks=banks)
    traffic = _traffic(random.Random(10), 600, nregs)
    expect = _reference(traffic, nregs)
    _check(_simulate(rf, [_inputs(rf, writes, addrs) for writes, addrs in traffic]), expect)


def _inputs(rf, writes, addrs, wports=None):
    """One cycle's input values: ``writes`` on the write ports (``wports``: rf.wr_* by default) and
    ``addrs`` on the read addresses."""
    en, addr, data = wports or (rf.wr_en, rf.wr_addr, rf.wr_data)
    out = [(port[p], v) for p, w in enumerate(writes) if w is not None for port, v in zip((en, addr, data), w)]
    return out + list(zip(rf.rd_addr, addrs))


def _simulate(rf, cycles):
    """The read ports' values in each cycle of ``cycles`` (lists of (signal, value))."""
    got = []

    async def bench(ctx):
        for inputs in cycles:
            for sig, value in inputs:
                ctx.set(sig, value)
            got.append([ctx.get(rf.rd_data[k]) for k in range(N_READ)])
            await ctx.tick()

    sim = Simulator(rf)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    return got


def _check(got, expect):
    """got[t] is read in cycle t: the R cycle of the addresses presented in cycle t - 1."""
    mismatches = [(t, got[t], expect[t]) for t in range(1, len(expect)) if got[t] != expect[t]]
    assert not mismatches, mismatches[:3]


def test_bank_kind_is_checked():
    with pytest.raises(ValueError, match=r"^register-file banks must be one of lutram, bram, not 'flops'$"):
        RegFile(WIDTH, N_READ, N_WRITE, banks="flops")


def _early_reference(traffic, nregs):
    """Per cycle, the expected rd_data (in R) when the R cycle's write-through takes the ``early``
    writes: the registers at the start of R (the ``wr`` writes of the cycles before), then R's
    ``early`` writes on top, the highest port winning."""
    regs = [0] * nregs
    expect = [None]
    for t, (writes, early, _addrs) in enumerate(traffic):
        if t:
            seen = list(regs)
            for en, addr, data in early:
                if en:
                    seen[addr] = data
            expect.append([seen[a] for a in traffic[t - 1][2]])
        for en, addr, data in writes:
            if en:
                regs[addr] = data
    return expect


@pytest.mark.parametrize("banks", isa.REGFILE_BANK_KINDS)
def test_early_port_feeds_only_the_write_through(banks):
    """A port in ``early`` (the core's port A): its ``wt_*`` write is what the R cycle's reads see,
    its ``wr_*`` write what the banks and the LVT keep; in every third cycle the two differ."""
    nregs, port = isa.NUM_FREGS, N_WRITE - 2
    rf = RegFile(WIDTH, N_READ, N_WRITE, banks=banks, early=(port,))
    rng = random.Random(11)
    plain = _traffic(rng, 600, nregs)
    traffic = []
    for t, (writes, addrs) in enumerate(plain):
        early = list(writes)
        if t % 3 == 0 and t:                       # aimed at a register read in R this cycle
            early[port] = (rng.random() < 0.7, rng.choice(plain[t - 1][1]), rng.randrange(1 << WIDTH))
        traffic.append((writes, early, addrs))
    expect = _early_reference(traffic, nregs)
    wt = (rf.wt_en, rf.wt_addr, rf.wt_data)
    _check(_simulate(rf, [_inputs(rf, writes, addrs) + _inputs(rf, [None] * port + [early[port]], (), wt)
                          for writes, early, addrs in traffic]), expect)
    differ = sum(1 for w, e, _ in traffic if w[port] != e[port] and (w[port][0] or e[port][0]))
    assert differ > 100, differ
