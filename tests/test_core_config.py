"""The RAP top level: constructor checks, ``microasm export-verilog``, Verilator lint of the export,
engine argument checks.  Cost: ~30-60 s (one Verilog conversion and its lint)."""

import gc

import pytest

from microasm import engines
from microasm.cli import main
from microasm.image import Image
from rtl import isa
from rtl.core import RAP


@pytest.mark.parametrize("fmt", ["binary32", "binary64", isa.BINARY32, isa.BINARY64])
def test_constructor_accepts(fmt):
    rap = RAP(fmt, ucode_depth=16, dmem_depth=65536)
    rap._MustUse__silence = True
    assert rap.fmt in isa.FORMATS.values()
    assert set(rap.signature.members) == {"bus_addr", "bus_wdata", "bus_we", "bus_re", "bus_rdata", "done"}


@pytest.mark.parametrize("kwargs, exc, msg", [
    ({"fmt": "binary16"}, TypeError, "RAP: fmt must be rtl.isa.BINARY32 or rtl.isa.BINARY64 "
                                     "(or 'binary32'/'binary64'), not 'binary16'"),
    ({"fmt": 32}, TypeError, "RAP: fmt must be rtl.isa.BINARY32 or rtl.isa.BINARY64 "
                             "(or 'binary32'/'binary64'), not 32"),
    ({"ucode_depth": 1000}, ValueError, "RAP: ucode_depth must be a power of two from 2 to 65536, not 1000"),
    ({"ucode_depth": 1}, ValueError, "RAP: ucode_depth must be a power of two from 2 to 65536, not 1"),
    ({"dmem_depth": 131072}, ValueError, "RAP: dmem_depth must be a power of two from 2 to 65536, not 131072"),
    ({"dmem_depth": 0}, ValueError, "RAP: dmem_depth must be a power of two from 2 to 65536, not 0"),
    ({"dmem_depth": 4096.0}, TypeError, "RAP: dmem_depth must be an int, not 4096.0"),
    ({"ucode_depth": True}, TypeError, "RAP: ucode_depth must be an int, not True"),
])
@pytest.mark.filterwarnings("ignore:.*created but never used")   # the half-built object is dropped
def test_constructor_rejects(kwargs, exc, msg):
    kw = {"fmt": "binary32", **kwargs}
    with pytest.raises(exc) as info:
        RAP(kw.pop("fmt"), **kw)
    assert str(info.value) == msg
    del info
    gc.collect()        # drop the half-built object here, where its warning is filtered


@pytest.mark.slow          # a Verilog export and a full Verilator lint of the core
def test_export_verilog_and_lint(tmp_path, capsys):
    from rtl.sim.verilator import lint
    out = tmp_path / "sub" / "rap.v"
    out.parent.mkdir()          # export-verilog, like every command, writes only into existing folders
    assert main(["export-verilog", "-o", str(out)]) == 0
    text = out.read_text()
    assert text == engines.verilog_text("binary32")     # the same text the engines cache
    assert "module rap(" in text
    for port in ("bus_addr", "bus_wdata", "bus_we", "bus_re", "bus_rdata", "clk", "rst"):
        assert port in text.split(");", 1)[0]
    lint(text, "rap")


def test_export_verilog_options(tmp_path, capsys, monkeypatch):
    """The options reach the RAP constructor (the conversion itself is tested above)."""
    import rtl.sim.verilator as V
    seen = {}

    def fake(component, name="top"):
        seen.update(fmt=component.fmt, u=component.ucode_depth, d=component.dmem_depth, name=name)
        component._MustUse__silence = True
        return f"module {name}();\nendmodule\n"
    monkeypatch.setattr(V, "to_verilog", fake)
    out = tmp_path / "rap64.v"
    assert main(["export-verilog", "--format", "binary64", "--ucode-depth", "256", "--dmem-depth", "0x400",
                 "--name", "rap64", "-o", str(out)]) == 0
    assert seen == {"fmt": isa.BINARY64, "u": 256, "d": 1024, "name": "rap64"}
    assert out.read_text().startswith("module rap64(")
    assert main(["export-verilog", "--ucode-depth", "16", "--name", "rapx", "-o", "-"]) == 0
    assert capsys.readouterr().out.startswith("module rapx(")


@pytest.mark.parametrize("argv, msg", [
    (["export-verilog", "--ucode-depth", "1000", "-o", "x.v"], "must be a power of two from 2 to 65536, not 1000"),
    (["export-verilog", "--dmem-depth", "lots", "-o", "x.v"], "not an integer: 'lots'"),
    (["export-verilog", "--format", "binary16", "-o", "x.v"], "invalid choice: 'binary16'"),
    (["export-verilog"], "the following arguments are required: -o/--output"),
    (["export-verilog", "--name", "1bad", "-o", "x.v"], "--name must be a Verilog identifier, not '1bad'"),
])
def test_export_verilog_usage_errors(argv, msg, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("microasm: error: ") and msg in err and "Traceback" not in err
    assert err.count("\n") == 1


def test_export_verilog_unwritable(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("")
    assert main(["export-verilog", "--ucode-depth", "16", "--dmem-depth", "16", "-o", str(target / "x.v")]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_engine_argument_checks():
    img = Image(ucode=[isa.encode({"sq_op": isa.SeqOp.HALT})])
    with pytest.raises(ValueError, match="unknown engine 'spice'"):
        engines.run(img, "spice")
    with pytest.raises(TypeError, match="image must be a microasm.image.Image"):
        engines.run([1, 2, 3])
    with pytest.raises(ValueError, match="do not fit in ucode_depth 2"):
        engines.run(Image(ucode=[0, 0, 0], ucode_depth=2))
    with pytest.raises(ValueError, match="start_pc 65536 does not fit in 16 bits"):
        engines.run(img, start_pc=65536)


def test_gateable_units_follow_the_isa():
    """The units a simulation build may gate: from the ISA's latencies and issue intervals alone."""
    from rtl.core import GATE_MIN_LATENCY, available_units, gateable_units
    assert GATE_MIN_LATENCY == 3             # two register stages: fcmp and fsgn (one) are not gated
    for fmt in isa.FORMATS:
        want = tuple(n for n, u in isa.UNITS.items() if n in available_units() and u.latency[fmt] >= 3
                     and isa.issue_interval(n, fmt) in (1, isa.latency(n, fmt)))
        assert gateable_units(fmt) == want
        assert ("fsgn" in want) == (isa.latency("fsgn", fmt) >= 3) and "fadd" in want and "fdiv" in want
    assert ("cordic" in gateable_units("binary64")) == (isa.CORDIC_INTERVAL["binary64"] == 1)


@pytest.mark.filterwarnings("ignore:.*created but never used")
def test_gated_units_rejected():
    from rtl.core import gateable_units
    for fmt, names in (("binary32", ("store",)), ("binary32", ("fadd", "alu"))):
        bad = ", ".join(repr(n) for n in names if n not in gateable_units(fmt))
        with pytest.raises(ValueError) as info:
            RAP(fmt, gated_units=names)
        assert str(info.value) == (f"RAP: gated_units may name only {', '.join(gateable_units(fmt))} in {fmt}, "
                                   f"not {bad}")
    del info
    gc.collect()


@pytest.mark.slow          # two Verilog conversions when the cache is cold
def test_verilator_model_gates_its_units():
    """The Verilator engine's wrapper (``engines.sim_top``) gates every gateable unit's clock and
    registers the bus inputs; the plain top level (FPGA, export) has no gated clock."""
    from rtl.core import gateable_units
    sim = engines.verilog_text("binary32", sim=True)
    for name in gateable_units("binary32"):
        assert f"assign g_{name}_clk = clk & {name}_clock_en;" in sim
    top = engines.verilog_text("binary32")
    assert "clock_en" not in top and "g_fadd_clk" not in top


@pytest.mark.filterwarnings("ignore:.*created but never used")
def test_register_file_banks_checked_and_chosen():
    """RAP(banks=) takes a bank kind of isa.REGFILE_BANK_KINDS (default the format's
    isa.REGFILE_BANKS); the Verilator model's wrapper takes engines.SIM_BANKS where it names the format."""
    from microasm import engines
    with pytest.raises(ValueError) as info:
        RAP("binary32", banks="flops")
    assert str(info.value) == "RAP: banks must be one of lutram, bram, not 'flops'"
    del info
    for fmt in isa.FORMATS:
        assert RAP(fmt).banks == isa.REGFILE_BANKS[fmt]
        sim = engines.sim_top(isa.FORMATS[fmt], 64, 64)[0].rap
        assert sim.banks == engines.SIM_BANKS.get(fmt, isa.REGFILE_BANKS[fmt])
    gc.collect()
