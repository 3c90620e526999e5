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
    got = []

    async def bench(ctx):
        for writes, addrs in traffic:
            for p, (en, addr, data) in enumerate(writes):
                ctx.set(rf.wr_en[p], en)
                ctx.set(rf.wr_addr[p], addr)
                ctx.set(rf.wr_data[p], data)
            for k, addr in enumerate(addrs):
                ctx.set(rf.rd_addr[k], addr)
            got.append([ctx.get(rf.rd_data[k]) for k in range(N_READ)])
            await ctx.tick()

    sim = Simulator(rf)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    # got[t] is read in cycle t: the R cycle of the addresses presented in cycle t - 1
    mismatches = [(t, got[t], expect[t]) for t in range(1, len(traffic)) if got[t] != expect[t]]
    assert not mismatches, mismatches[:3]


def test_bank_kind_is_checked():
    with pytest.raises(ValueError, match=r"^register-file banks must be one of lutram, bram, not 'flops'$"):
        RegFile(WIDTH, N_READ, N_WRITE, banks="flops")
