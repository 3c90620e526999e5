"""The ``microasm`` command line: asm / disasm / run, error handling and exit statuses."""

import json
import subprocess
import sys

import pytest

from golden import iss
from golden.iss import ISS
from microasm.assembler import assemble_file
from microasm.cli import main
from rtl import isa

from .conftest import EXAMPLES, ROOT


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "microasm.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd or ROOT)


def test_asm_writes_all_outputs(tmp_path):
    out = tmp_path / "dot.hex"
    assert main(["asm", str(EXAMPLES / "dot64.uasm"), "-o", str(out)]) == 0
    for name in ("dot.hex", "dot.data.hex", "dot.json", "dot.lst"):
        assert (tmp_path / name).is_file(), name
    lines = out.read_text().splitlines()
    assert all(len(line) == isa.HEX_DIGITS == -(-isa.WORD_BITS // 4) for line in lines)
    bundle = json.loads((tmp_path / "dot.json").read_text())
    assert bundle["rap_bundle"] == 1 and bundle["symbols"]["result"]["section"] == "data"
    listing = (tmp_path / "dot.lst").read_text().splitlines()
    assert listing[1].startswith("0000  " + lines[0] + "  ")


def test_asm_error_writes_nothing(tmp_path):
    src = tmp_path / "bad.uasm"
    src.write_text("        mul f1, f2, f3\n        add f4, f1, f1\n        halt\n")
    p = run_cli("asm", src, "-o", tmp_path / "bad.hex")
    assert p.returncode == 2
    assert p.stderr.startswith(f"{src}:2:17: error: f1 is read {isa.latency('fmul') - 1} cycles before")
    assert "Traceback" not in p.stderr
    assert "        add f4, f1, f1\n" + " " * 16 + "^" in p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bad.uasm"]


@pytest.mark.parametrize("args, message", [
    ([], "no command given"),
    (["asm"], "the following arguments are required: FILE.uasm"),
    (["asm", "/no/such.uasm"], "cannot read /no/such.uasm: no such file"),
    (["run", "x.uasm", "--engine", "gpu"], "invalid choice: 'gpu'"),
    (["run", str(EXAMPLES / "dot64.uasm"), "--sym", "nope"], "--sym: no data symbol named 'nope'"),
    (["run", str(EXAMPLES / "dot64.uasm"), "--mem", "4090:10"], "--mem 4090:10: outside data memory"),
    (["run", str(EXAMPLES / "dot64.uasm"), "--set", "vec_a=1,zz"], "--set vec_a: not a float value: 'zz'"),
    (["run", str(EXAMPLES / "dot64.uasm"), "--vcd", "x.vcd"], "--vcd needs --engine amaranth or --engine verilator"),
    (["asm", str(EXAMPLES / "dot64.uasm"), "--ucode-depth", "1000"], "memory depth must be a power of two"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["disasm", str(ROOT / "README.md")], "README.md"),
])
def test_misuse_is_one_line_and_status_2(args, message):
    p = run_cli(*args)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("microasm: error: ") and message in lines[0], p.stderr


def test_help_everywhere():
    """As a process (tests/test_cli_vocabulary.py walks every command's help in-process)."""
    for cmd in ([], ["run"]):
        p = run_cli(*cmd, "--help")
        assert p.returncode == 0 and "usage: microasm" in p.stdout


def test_run_json(capsys):
    assert main(["run", str(EXAMPLES / "dot64.uasm"), "--json", "--sym", "result", "--mem", "0:2", "--regs"]) == 0
    obj = json.loads(capsys.readouterr().out)
    want = iss.run(assemble_file(EXAMPLES / "dot64.uasm"))
    assert obj["cycles"] == want.cycles and obj["halt_reason"] == "HALT" and obj["engine"] == "iss"
    assert obj["memory"]["result"]["values"] == [0.5]
    assert obj["memory"]["mem[0:2]"]["values"] == [1.0, 2.0]
    assert len(obj["fregs"]) == isa.NUM_FREGS


def test_run_text_and_set(capsys):
    assert main(["run", str(EXAMPLES / "norm3.uasm"), "--sym", "norms", "--set", "vecs=0,0,2"]) == 0
    out = capsys.readouterr().out
    img = assemble_file(str(EXAMPLES / "norm3.uasm"))
    dmem = list(img.data)
    dmem[img.symbols["vecs"].address:img.symbols["vecs"].address + 3] = [0, 0, 0x40000000]
    want = ISS(img).run(dmem=dmem)
    assert f"cycles:      {want.cycles}\n" in out and "halt:        HALT" in out
    assert "[0] 40000000  2.0" in out


def test_run_bundle_and_hex(tmp_path, capsys):
    assert main(["asm", str(EXAMPLES / "matvec6.uasm"), "-o", str(tmp_path / "m.hex")]) == 0
    assert main(["run", str(tmp_path / "m.json"), "--json", "--sym", "vec_y"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert a["memory"]["vec_y"]["values"][0] == 3.25
    # a .hex image runs on the .data.hex beside it: the same run as the bundle's
    assert main(["run", str(tmp_path / "m.hex"), "--json", "--mem", f"{a['memory']['vec_y']['address']}:1"]) == 0
    b = json.loads(capsys.readouterr().out)
    assert b["cycles"] == a["cycles"]
    assert next(iter(b["memory"].values()))["values"] == a["memory"]["vec_y"]["values"][:1]


def test_warnings_are_printed(tmp_path):
    src = tmp_path / "w.uasm"
    src.write_text("mul f1, f2, f3\nmov f1, f4\nnop\nnop\nnop\nhalt\n")
    p = run_cli("asm", src, "-o", tmp_path / "w.hex")
    assert p.returncode == 0
    assert f"{src}:2:5: warning: f1 is written out of order" in p.stderr
