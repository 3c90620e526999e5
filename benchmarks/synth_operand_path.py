"""Timing of the operand path alone: the microcode word from block RAM -> the register file's
read addresses -> the read ports -> the operand registers ``i_*_val``, old (the read in D,
``git show REV:rtl/regfile.py``) against new (the read over D and R, the working tree's
``rtl/regfile.py``), through the flow of ``rtl/synth.py`` (yosys ``synth_ecp5``, nextpnr-ecp5).

    nice -n 19 python -m benchmarks.synth_operand_path [--which old|new|both] [--rev REV]
        [--format binary32] [--freq 100] [--no-pnr] [--json]

The wrapper (``OperandPath``) holds what the core puts around the register file on this path: a
4096-word memory of the seven register fields (the microcode memory's organisation, one DP16KD
per 4 bits, synchronous read, so the path starts at a block-RAM output as in the core), the
register file with the core's six write ports and seven read ports (write ports and the debug
port driven from the flow's input shift register, as the units' output registers drive them in
the core) and the seven operand registers.  Everything else of the core is absent, so the Fmax
is that of this path, not of the core.
"""

import argparse
import json
import subprocess
import sys
import types
from pathlib import Path

from rtl import isa, synth

ROOT = Path(__file__).resolve().parent.parent
READ_FIELDS = ("a_s1", "a_s2", "m_s1", "m_s2", "x_s1", "x_s2", "mem_r")
N_WRITE = len(isa.WRITE_PRIORITY)


def regfile_class(which, rev):
    """The RegFile class: the working tree's (new) or the one at git revision ``rev`` (old)."""
    if which == "new":
        from rtl.regfile import RegFile
        return RegFile
    text = subprocess.run(["git", "show", f"{rev}:rtl/regfile.py"], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout
    mod = types.ModuleType("rtl._regfile_old")
    exec(compile(text.replace("from . import isa", "from rtl import isa"), f"{rev}:rtl/regfile.py", "exec"),
         mod.__dict__)
    return mod.RegFile


def operand_path(regfile_cls, width):
    from amaranth.hdl import Module, Signal, unsigned
    from amaranth.lib import wiring
    from amaranth.lib.memory import Memory
    from amaranth.lib.wiring import In, Out

    abits = (isa.NUM_FREGS - 1).bit_length()
    word_bits = abits * len(READ_FIELDS)

    class OperandPath(wiring.Component):
        def __init__(self):
            members = {"f_addr": In(12), "h_we": In(1), "h_addr": In(12), "h_wdata": In(word_bits),
                       "dbg_en": In(1), "dbg_addr": In(abits)}
            for p in range(N_WRITE):
                members.update({f"wr_en_{p}": In(1), f"wr_addr_{p}": In(abits), f"wr_data_{p}": In(width)})
            members.update({f"i_{n}_val": Out(width) for n in READ_FIELDS})
            super().__init__(members)

        def elaborate(self, platform):
            m = Module()
            ucode = Memory(shape=unsigned(word_bits), depth=4096, init=[])
            m.submodules.ucode = ucode
            wp, rp = ucode.write_port(), ucode.read_port(domain="sync")
            m.d.comb += [wp.en.eq(self.h_we), wp.addr.eq(self.h_addr), wp.data.eq(self.h_wdata),
                         rp.addr.eq(self.f_addr)]
            rf = m.submodules.rf = regfile_cls(width, len(READ_FIELDS), N_WRITE)
            m.d.comb += [rf.dbg_en.eq(self.dbg_en), rf.dbg_addr.eq(self.dbg_addr)]
            for p in range(N_WRITE):
                m.d.comb += [rf.wr_en[p].eq(getattr(self, f"wr_en_{p}")),
                             rf.wr_addr[p].eq(getattr(self, f"wr_addr_{p}")),
                             rf.wr_data[p].eq(getattr(self, f"wr_data_{p}"))]
            fields = [rp.data[abits * k:abits * (k + 1)] for k in range(len(READ_FIELDS))]
            for k, name in enumerate(READ_FIELDS):
                m.d.comb += rf.rd_addr[k].eq(fields[k])
                v = Signal(width, name=f"i_{name}_reg")
                m.d.sync += v.eq(rf.rd_data[k])
                m.d.comb += getattr(self, f"i_{name}_val").eq(v)
            return m

    return OperandPath()


def run(which, rev, fmt, freq, pnr, tag=""):
    width = isa.FORMATS[fmt].width
    cls = regfile_class(which, rev)
    target = f"operand-path-{which}{tag}"
    saved = synth.build_target
    synth.build_target = lambda t, f, latency=None, banks=None: operand_path(cls, width)
    try:
        return synth.run(target, fmt, freq=freq, pnr=pnr, build_dir=ROOT / "sim_out" / "synth" / f"{target}-{fmt}")
    finally:
        synth.build_target = saved


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--which", choices=("old", "new", "both"), default="both")
    ap.add_argument("--rev", default="6350036", help="git revision of the old register file (default: the "
                    "commit before the R stage)")
    ap.add_argument("--format", default="binary32", choices=tuple(isa.FORMATS))
    ap.add_argument("--freq", type=float, default=100.0)
    ap.add_argument("--no-pnr", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--tag", default="", help="suffix of the build folder and target name")
    a = ap.parse_args(argv)
    results = [run(w, a.rev, a.format, a.freq, not a.no_pnr, a.tag)
               for w in (("old", "new") if a.which == "both" else (a.which,))]
    if a.json:
        print(json.dumps([r.as_dict() for r in results], indent=1))
    else:
        print(synth.format_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
