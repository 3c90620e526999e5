"""Timing probes: place and route part of a unit in minutes where the whole unit takes an hour.

    python -m benchmarks.synth_probe cordic [--format binary32|binary64] [--groups G] [--latency L]
    python -m benchmarks.synth_probe product A B
    python -m benchmarks.synth_probe group [--format binary32|binary64] [--index I] [--latency L]

``cordic``: the CORDIC of ``rtl/cordic.py`` as built, every stage (A-F, P1-P3) in place, but with
G of its physical iteration stages instead of all of them (binary32 at latency 32: 22 of two
iterations, from latency 54: 44 of one; binary64 at its default issue interval 11: 8 folded
stages of 11 iterations): its
non-iteration paths and one stage's, in a design a fifth of the size.  Its results are not the
CORDIC's function (the iterations stop early); it exists only for the timing report.
``product``: an A x B bit unsigned product between registers (stage C's partial products).
``group``: iteration stage I of the fully pipelined CORDIC of ``rtl/cordic.py`` (its IPC
iterations I*IPC.., as ``Cordic._rotate`` builds them; a large I has long sign extensions in its
shifts) between registers.
``--latency L`` builds the CORDIC at latency L instead of rtl/isa.py's (its stage plan, IPC and
the P1 / D splits, follows from L as in ``microasm synth --latency``).
All run ``rtl.synth.run`` (LFE5U-85F-8, CABGA381, 100 MHz, seed 1, build folder
``sim_out/synth/probe-...``) and print its JSON result.  Bad arguments: one line, exit status 2.
"""

import argparse
import copy
import json
import sys

from rtl import synth


def cordic_groups(fmt, groups):
    """rtl.cordic.Cordic(fmt) with ``groups`` of its physical iteration stages (and the latency
    that follows): unfolded, IPC iterations each; folded (issue interval R > 1), R cycles of
    ``step`` iterations each."""
    from rtl.cordic import Cordic, core_registers
    c = Cordic(fmt)
    if not 1 <= groups <= c.stages:
        c._MustUse__silence = True
        raise ValueError(f"--groups must be from 1 to {c.stages} for {fmt}, not {groups}")
    c.P = copy.copy(c.P)
    c.P.N = groups * c.interval * c.step
    c.core_regs = core_registers(c.P.N, c.step)
    c.stages = groups
    c.latency = c.core_regs + 1 + c.split_p1 + c.split_d
    return c


def product(a_bits, b_bits):
    from amaranth.hdl import Module, Signal
    from amaranth.lib import wiring
    from amaranth.lib.wiring import In, Out

    class Product(wiring.Component):
        def __init__(self):
            super().__init__({"i_a": In(a_bits), "i_b": In(b_bits), "o": Out(a_bits + b_bits)})

        def elaborate(self, platform):
            m = Module()
            a, b = Signal(a_bits), Signal(b_bits)
            m.d.sync += [a.eq(self.i_a), b.eq(self.i_b), self.o.eq(a * b)]
            return m

    return Product()


def group(fmt, index):
    """Iteration stage ``index`` of the fully pipelined CORDIC (its IPC iterations) from
    registers x, y, z, mode to registers."""
    from amaranth.hdl import Module, Signal, signed
    from amaranth.lib import wiring
    from amaranth.lib.wiring import In, Out

    from rtl.cordic import Cordic
    c = Cordic(fmt)
    c._MustUse__silence = True           # only its _rotate is used
    ipc = c.step                         # folded builds: fold_step iterations, unfolded here
    if not 0 <= index < c.P.N // ipc:
        raise ValueError(f"--index must be from 0 to {c.P.N // ipc - 1} for {fmt}, not {index}")
    w = c.P.W

    class Group(wiring.Component):
        def __init__(self):
            super().__init__({"i_x": In(w), "i_y": In(w), "i_z": In(w), "i_mode": In(2),
                              "o_x": Out(w), "o_y": Out(w), "o_z": Out(w)})

        def elaborate(self, platform):
            m = Module()
            regs = [Signal(signed(w), name=f"r_{k}") for k in "xyz"]
            mode = Signal(2)
            m.d.sync += [r.eq(v) for r, v in zip(regs, (self.i_x, self.i_y, self.i_z))] + [mode.eq(self.i_mode)]
            c._ngroup = 0
            cur = tuple(regs)
            for i in range(ipc):
                cur = c._rotate(m, cur, mode, [index * ipc + i], None)
            m.d.sync += [self.o_x.eq(cur[0]), self.o_y.eq(cur[1]), self.o_z.eq(cur[2])]
            return m

    return Group()


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.synth_probe", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    c = sub.add_parser("cordic")
    c.add_argument("--format", default="binary32", choices=("binary32", "binary64"))
    c.add_argument("--groups", type=int, default=1)
    gr = sub.add_parser("group")
    gr.add_argument("--format", default="binary32", choices=("binary32", "binary64"))
    gr.add_argument("--index", type=int, default=0)
    for p in (c, gr):
        p.add_argument("--latency", type=int, default=None)
    pr = sub.add_parser("product")
    pr.add_argument("a", type=int)
    pr.add_argument("b", type=int)
    args = ap.parse_args(argv)
    lat = getattr(args, "latency", None)
    tag = f"-l{lat}" if lat is not None else ""
    try:
        if lat is not None and not 1 <= lat <= 1000:
            raise ValueError("--latency must be from 1 to 1000")
        if args.what == "cordic":
            with synth.with_latency("cordic", args.format, lat):
                dut = cordic_groups(args.format, args.groups)
            fmt, name = args.format, f"cordic{args.groups}{tag}"
        elif args.what == "group":
            with synth.with_latency("cordic", args.format, lat):
                dut = group(args.format, args.index)
            fmt, name = args.format, f"group{args.index}{tag}"
        else:
            if not (1 <= args.a <= 128 and 1 <= args.b <= 256):
                raise ValueError("product widths must be 1..128 and 1..256 bits")
            dut, fmt, name = product(args.a, args.b), "binary32", f"product{args.a}x{args.b}"
        r = synth.run("cordic" if args.what in ("cordic", "group") else "fsgn", fmt, component=dut,
                      build_dir=f"sim_out/synth/probe-{name}-{fmt}")
    except (ValueError, synth.FlowError) as exc:
        print(f"synth_probe: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"probe": name, "fmt": fmt, "cells": r.cells, "lut_cells": r.lut_cells, "fmax": r.fmax,
                      "path": r.path, "seconds": r.seconds}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
