"""Waveforms a person can read (issue 11): every VCD this suite writes is parsed with a real VCD
reader (``vcd.reader``) and checked for readable names, the signal hierarchy and the probes of
``rtl.core.waveform_probes``; where GTKWave is installed it is converted with ``vcd2fst``, which
must report no error.  The ``.gtkw`` beside it must name only signals of the VCD and open on the
program's run.  ``--vcd`` paths that cannot be written are one line and status 2, with nothing
written.  Cost: a few seconds of Amaranth simulation plus the shared binary32 Verilator model."""

import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from vcd.reader import TokenKind, tokenize

from golden import iss
from microasm import engines, waves
from microasm.assembler import assemble_file, assemble_text
from microasm.errors import UsageError
from rtl import isa
from rtl.core import waveform_probes
from rtl.sim.verilator import readable_names

from .conftest import EXAMPLES

SMALL = """
.format binary32
.data
a: .float 1.5, -2.25
.text
start: ld f1, [a]
       ld f2, [a + 1]
       nop
       nop
       add f3, f1, f2 | mul f4, f1, f2
""" + "       nop\n" * (max(isa.latency("fadd"), isa.latency("fmul") - 1) - 1) + """       st f3, [2]
       st f4, [3]
       halt
"""

FOREVER = """
.format binary32
.text
top: jmp top
"""


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "microasm.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd)


# --------------------------------------------------------------------------------------------
# the checks applied to every waveform the suite writes
# --------------------------------------------------------------------------------------------

def read_vcd(path):
    """(scopes, {full name: width}, {full name: [(time, value)]}) of a VCD, read with vcd.reader."""
    scope, scopes, names, ids, changes = [], set(), {}, {}, {}
    t = 0
    with open(path, "rb") as f:
        for tok in tokenize(f):
            if tok.kind is TokenKind.SCOPE:
                scope.append(tok.scope.ident)
                scopes.add(".".join(scope))
            elif tok.kind is TokenKind.UPSCOPE:
                scope.pop()
            elif tok.kind is TokenKind.VAR:
                full = ".".join((*scope, tok.var.reference))
                names[full] = tok.var.size
                ids.setdefault(tok.var.id_code, []).append(full)
            elif tok.kind is TokenKind.CHANGE_TIME:
                t = tok.data
            elif tok.kind in (TokenKind.CHANGE_SCALAR, TokenKind.CHANGE_VECTOR):
                for full in ids.get(tok.data.id_code, ()):
                    changes.setdefault(full, []).append((t, tok.data.value))
    return scopes, names, changes


def first_time(changes, name, value):
    return next(t for t, v in changes[name] if str(v) == str(value))


def gtkw_traces(text):
    """The signal names a save file shows (aliases dropped, bit ranges dropped)."""
    out = []
    for line in text.splitlines():
        if line and line[0] not in "[*@^-#":
            name = re.sub(r"^\+\{[^}]*\} ", "", line)
            out.append(re.sub(r"\[\d+:0\]$", "", name))
    return out


def check_waveform(vcd, period, cycles):
    """Everything a waveform must be: readable names, the RAP hierarchy, every probe, a .gtkw that
    names only its signals and opens on the run, and (where GTKWave is installed) vcd2fst clean."""
    scopes, names, changes = read_vcd(vcd)
    # no "$" at all; a "\\" only on Amaranth's memory rows ("\\data[12]"), where GTKWave needs it
    bad = [n for n in names if "$" in n or ("\\" in n and "[" not in n)]
    assert not bad, f"unreadable names: {bad[:10]}"
    assert all("$auto" not in s and "$" not in s for s in scopes)
    scope = waves.rap_scope(names)
    for sub in ("seq", "rf", "dmem", "ucode", "alu", "fadd", "fmul"):
        assert f"{scope}.{sub}" in scopes, sub
    rows = waveform_probes()
    for _group, name, kind in rows:
        assert f"{scope}.{name}" in names, name
        if kind == "float":
            assert names[f"{scope}.{name}"] == isa.BINARY32.width, name
    gtkw = Path(vcd).with_suffix(".gtkw")
    text = gtkw.read_text()
    shown = gtkw_traces(text)
    assert sorted(shown) == sorted(f"{scope}.{n}" for _g, n, _k in rows)
    assert f'[dumpfile] "{Path(vcd).resolve()}"' in text
    # the view: marker A on the START write's cycle, B on the cycle where done was seen
    zoom_line = next(line for line in text.splitlines() if line.startswith("*"))
    _zoom, _primary, a, b = zoom_line[1:].split()[:4]
    a, b = int(a), int(b)
    busy = first_time(changes, f"{scope}.seq_busy", 1)
    done = first_time(changes, f"{scope}.seq_done", 1)
    assert a < busy <= a + period, (a, busy)
    assert b - period < done <= b, (b, done)
    assert (done - busy) // period in (cycles, cycles + 1)
    start = int(re.search(r"\[timestart\] (\d+)", text).group(1))
    assert start <= a
    assert {f"^>{k}" for k in range(1, 4)} <= {line.split()[0] for line in text.splitlines() if line.startswith("^>")}
    if shutil.which("vcd2fst") is None:
        pytest.skip("GTKWave's vcd2fst is not installed: the VCD was read, not converted")
    fst = Path(vcd).with_suffix(".fst")
    proc = subprocess.run(["vcd2fst", "-v", str(vcd), "-f", str(fst)], capture_output=True, text=True)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "error" not in out.lower(), out[-2000:]
    assert fst.stat().st_size > 0


# --------------------------------------------------------------------------------------------
# engines
# --------------------------------------------------------------------------------------------

def test_amaranth_waveform(tmp_path):
    img = assemble_text(SMALL, ucode_depth=32, dmem_depth=16)
    vcd = tmp_path / "small.vcd"
    out = engines.run(img, "amaranth", vcd=vcd)
    assert out.state() == iss.run(img).state()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.gtkw", "small.vcd"]
    check_waveform(vcd, engines.AMARANTH_PERIOD_FS, out.cycles)


def test_verilator_waveform(tmp_path):
    img = assemble_file(EXAMPLES / "matmul4.uasm")
    vcd = tmp_path / "matmul4.vcd"
    traced = engines.run(img, "verilator", vcd=vcd)
    untraced = engines.run(img, "verilator")
    assert traced.state() == untraced.state() == iss.run(img).state()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["matmul4.gtkw", "matmul4.vcd"]
    check_waveform(vcd, 10, traced.cycles)


@pytest.mark.parametrize("engine", [pytest.param(e, marks=pytest.mark.slow) if e == "amaranth" else e
                                    for e in engines.ENGINES])
def test_no_halt_leaves_nothing(tmp_path, engine):
    # small memories on the Amaranth simulator; the Verilator model of the default configuration
    depths = {"ucode_depth": 32, "dmem_depth": 16} if engine == "amaranth" else {}
    img = assemble_text(FOREVER, **depths)
    with pytest.raises(engines.EngineError, match="no halt"):
        engines.run(img, engine, vcd=tmp_path / "x.vcd", max_cycles=200)
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------
# bug 3: --vcd paths that cannot be written
# --------------------------------------------------------------------------------------------

def _bad_paths(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    return {"a directory": (tmp_path, "is a directory"),
            "under a file": (afile / "x.vcd", "is not a directory"),
            "an unwritable directory": (Path("/proc/x.vcd"), "cannot write in /proc"),
            "a missing directory": (tmp_path / "no" / "x.vcd", "does not exist")}


@pytest.mark.parametrize("engine", engines.ENGINES)
@pytest.mark.parametrize("case", ["a directory", "under a file", "an unwritable directory", "a missing directory"])
def test_bad_vcd_path_is_one_line(tmp_path, engine, case):
    path, message = _bad_paths(tmp_path)[case]
    before = sorted(tmp_path.rglob("*"))
    p = run_cli("run", EXAMPLES / "dot64.uasm", "--engine", engine, "--vcd", path)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("microasm: error: ") and message in lines[0], p.stderr
    assert "waveform" not in p.stdout
    assert sorted(tmp_path.rglob("*")) == before


def test_check_path_accepts_a_new_file(tmp_path):
    assert waves.check_path(tmp_path / "new.vcd") == tmp_path / "new.vcd"
    with pytest.raises(UsageError, match="name the waveform file"):
        waves.check_path(tmp_path / "new.gtkw")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------
# the pieces
# --------------------------------------------------------------------------------------------

def test_readable_names():
    text = ("module \\rap.rap (a, \\b$12 );\n  reg \\$auto$verilog_backend.cc:2542:dump_module$3  = 0;\n"
            "  wire \\$279 ;\n  wire _279;\n  wire \\i_insn.a_op ;\n  assign \\b$12  = \\$279 ;\n"
            "  always @* if (\\$auto$verilog_backend.cc:2542:dump_module$3 ) begin end\nendmodule\n")
    out = readable_names(text)
    assert "$" not in out
    words = " ".join(out.split())      # an escaped name ends at a blank, which stays
    assert "reg _auto_verilog_backend_cc_2542_dump_module_3 = 0;" in words
    assert "wire _279_ ;" in words and "wire _279;" in words          # a new name never collides
    assert "assign b_12 = _279_ ;" in words
    assert "if (_auto_verilog_backend_cc_2542_dump_module_3 ) begin end" in words
    assert "\\i_insn.a_op ;" in words and "module \\rap.rap (a, b_12 );" in words  # names without $ stay


def test_clean_vcd(tmp_path):
    src = tmp_path / "raw.vcd"
    src.write_text("$timescale 1 fs $end\n$scope module top $end\n$var wire 4 ! $signal $end\n"
                   "$var wire 1 \" issue$7 $end\n$var wire 1 # issue $end\n$var wire 4 $ x $end\n"
                   "$var wire 2 % \\i.op $end\n"
                   "$scope module sub $end\n$var wire 4 $ $signal$3 $end\n$upscope $end\n$upscope $end\n"
                   "$enddefinitions $end\n#0\nb0 !\n0\"\n0#\nb1 $\n#10\nb1010 !\n1\"\n")
    dst = tmp_path / "clean.vcd"
    assert waves.clean_vcd(src, dst) == 1          # "!" is only ever unnamed; "$" is also x
    scopes, names, changes = read_vcd(dst)
    assert names == {"top.issue_7": 1, "top.issue": 1, "top.x": 4, "top.i.op": 2}
    assert changes["top.issue_7"] == [(0, "0"), (10, "1")]
    assert "b1010 !" not in dst.read_text()


def _filter(arg, values):
    proc = subprocess.run([str(waves.FILTER), arg], input="".join(v + "\n" for v in values),
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.splitlines()


def test_filter_process_floats():
    xs32 = [1.5, -2.25, 0.1, 3.4028234663852886e38, 1e-45, -0.0]
    hex32 = [struct.pack(">f", x).hex().upper() for x in xs32]
    out = _filter("float", hex32 + ["7F800000", "7FC00000", "xxxxxxxx"])
    assert [struct.pack(">f", float(t)) for t in out[:len(xs32)]] == [bytes.fromhex(h) for h in hex32]
    assert out[:2] == ["1.5", "-2.25"] and out[2] == "0.1"
    assert out[len(xs32):] == ["+inf", "NaN", "xxxxxxxx"]
    xs64 = [0.1, -1e300, 5e-324]
    out = _filter("float", [struct.pack(">d", x).hex() for x in xs64])
    assert [float(t) for t in out] == xs64


def test_filter_process_enums_and_flags():
    spec = ",".join(f"{int(m)}={m.name}" for m in isa.AOp)
    assert _filter(f"enum:{spec}", [f"{int(m):02X}" for m in isa.AOp]) == [m.name for m in isa.AOp]
    spec = ",".join(f"{int(m)}={m.name}" for m in isa.Flag)
    both = isa.Flag.NV | isa.Flag.NX
    assert _filter(f"flags:{spec}", ["00", f"{int(both):02X}"]) == ["-", "NX|NV"]


def test_gtkw_rejects_a_vcd_without_probes(tmp_path):
    vcd = tmp_path / "x.vcd"
    vcd.write_text("$timescale 1 ns $end\n$scope module top $end\n$var wire 1 ! clk $end\n$upscope $end\n"
                   "$enddefinitions $end\n#0\n0!\n")
    with pytest.raises(ValueError, match="no RAP probes"):
        waves.write_gtkw(tmp_path / "x.gtkw", vcd, (0, 10))


@pytest.mark.slow
def test_a_build_says_what_it_builds(tmp_path, monkeypatch, capfd):
    """A Verilator build prints a line when it starts (what it builds) and when it ends (how long)."""
    from rtl.sim import verilator as V
    monkeypatch.setenv("RAP_CACHE", str(tmp_path))
    verilog = "module tiny(input clk, output reg q);\n  always @(posedge clk) q <= ~q;\nendmodule\n"
    harness = ('#include "verilated.h"\n#include "Vtiny.h"\nint main() { Vtiny t; t.clk = 1; t.eval(); '
               'return 0; }\n')
    exe = V.build_executable("tiny-test", {"tiny.v": verilog}, "tiny", harness)
    err = capfd.readouterr().err.splitlines()
    assert err[0].startswith("rap: building the Verilator model tiny-test"), err
    assert re.fullmatch(r"rap: built the Verilator model tiny-test in \d+ s", err[-1]), err
    assert V.build_executable("tiny-test", {"tiny.v": verilog}, "tiny", harness) == exe
    assert capfd.readouterr().err == ""          # a cached model is silent
