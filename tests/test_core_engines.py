"""``microasm.engines.run`` on both engines: run settings reach the hardware.
Cost: ~15 s (Amaranth) plus the shared binary32 Verilator build.  Waveforms: tests/test_waveforms.py."""

from pathlib import Path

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
""" + "       nop\n" * (max(isa.latency("fadd"), isa.latency("fmul")) - 2) + """       st f4, [4]
       st f5, [5]
       halt
"""


def _small():
    return assemble_text(SMALL, ucode_depth=32, dmem_depth=16)


def test_amaranth_settings():
    """Each run setting on the Amaranth engine: the public ``run`` once, then every setting in one
    batch (one simulator, one elaboration)."""
    img = _small()
    assert engines.run(img, "amaranth").state() == iss.run(img).state()
    settings = [{"rounding": isa.RoundingMode.RUP}, {"ftz": True}, {"cycle_limit": 9}, {"start_pc": 3}]
    outs = engines.run_batch_amaranth([engines.HarnessJob(img, **kw) for kw in settings])
    for kw, out in zip(settings, outs, strict=True):
        assert out.state() == iss.run(img, **kw).state(), kw


def test_verilator_settings():
    img = assemble_file(ROOT / "examples" / "norm3.uasm")
    settings = [{}, {"rounding": isa.RoundingMode.RDN, "ftz": True}, {"cycle_limit": 50}, {"start_pc": 5}]
    jobs = [engines.HarnessJob(img, **kw) for kw in settings]
    outs = engines.run_batch(jobs)
    for kw, out in zip(settings, outs):
        assert out.state() == iss.run(img, **kw).state(), kw
    assert engines.run(img, "verilator").state() == iss.run(img).state()


# waveforms (--vcd on both engines): tests/test_waveforms.py
