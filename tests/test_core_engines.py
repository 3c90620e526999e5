"""``microasm.engines.run`` on both engines: run settings reach the hardware, waveforms are written.
Cost: ~15 s (Amaranth) plus the shared binary32 Verilator build; the Verilator waveform test
needs its own tracing build and is marked slow."""

from pathlib import Path

import pytest

from golden import iss
from microasm import engines
from microasm.assembler import assemble_file, assemble_text
from rtl import isa

ROOT = Path(__file__).resolve().parent.parent

SMALL = """
.format binary32
.data
a: .float 1.0, 3.0, 1.0e-40, -0.0
.text
start: ld f1, [a]
       ld f2, [a + 1]
       ld f3, [a + 2]
       nop
       add f4, f1, f2 | mul f5, f3, f1
       div f6, f1, f2
       nop
       nop
       st f4, [4]
       st f5, [5]
       halt
"""


def _small():
    return assemble_text(SMALL, ucode_depth=32, dmem_depth=16)


@pytest.mark.parametrize("kw", [{}, {"rounding": isa.RoundingMode.RUP}, {"ftz": True}, {"cycle_limit": 9},
                                {"start_pc": 3}])
def test_amaranth_settings(kw):
    img = _small()
    assert engines.run(img, "amaranth", **kw).state() == iss.run(img, **kw).state()


def test_verilator_settings():
    img = assemble_file(ROOT / "examples" / "norm3.uasm")
    settings = [{}, {"rounding": isa.RoundingMode.RDN, "ftz": True}, {"cycle_limit": 50}, {"start_pc": 5}]
    jobs = [engines.HarnessJob(img, **kw) for kw in settings]
    outs = engines.run_batch(jobs)
    for kw, out in zip(settings, outs):
        assert out.state() == iss.run(img, **kw).state(), kw
    assert engines.run(img, "verilator").state() == iss.run(img).state()


def test_amaranth_vcd(tmp_path):
    img = _small()
    vcd = tmp_path / "w" / "small.vcd"
    engines.run(img, "amaranth", vcd=vcd)
    gtkw = vcd.with_suffix(".gtkw")
    assert vcd.stat().st_size > 1000
    text = gtkw.read_text()
    for name in ("i_pc", "i_insn.a_op", "fadd_o_result", "rf_wdata_fadd", "rf_we_l", "issue", "cycles"):
        assert name in text, name
    assert "$var" in vcd.read_text()[:200000]


@pytest.mark.slow
def test_verilator_vcd(tmp_path):
    img = assemble_file(ROOT / "examples" / "norm3.uasm")
    vcd = tmp_path / "norm3.vcd"
    out = engines.run(img, "verilator", vcd=vcd)
    assert out.state() == iss.run(img).state()
    head = vcd.read_text()[:400000]
    for name in ("i_pc", "fetch_addr", "wr_data", "o_result"):
        assert name in head, name
