"""Regression tests for the command-line bugs of issue 11, each with the issue's reproduction:
output names cut at the first dot (1), a .hex run on zeroed data (2), unvalidated bundles (4), a
cycle limit past 32 bits (5), a program that never halts (6), eval's inputs (9), and a fault halt
that exited 0."""

import json
import shutil

import pytest

from golden import iss
from microasm import engines
from microasm.assembler import assemble_file
from microasm.cli import main
from microasm.errors import UsageError
from microasm.image import Image
from microasm.options import EXIT_FAULT, EXIT_USAGE, PROGRAM_ENGINES
from rtl import isa

from .conftest import EXAMPLES

DOT = EXAMPLES / "dot64.uasm"


def cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line_error(rc, err, text=""):
    lines = err.strip().splitlines()
    assert rc == EXIT_USAGE and len(lines) == 1 and lines[0].startswith("microasm: error: "), err
    assert text in lines[0], err


# -- bug 1: output names -------------------------------------------------------------------

def test_asm_keeps_every_dot_of_the_name(tmp_path, capsys):
    for name in ("saxpy.v1.uasm", "saxpy.v2.uasm"):
        shutil.copy(EXAMPLES / ("dot64.uasm" if "v1" in name else "matvec6.uasm"), tmp_path / name)
    for name in ("saxpy.v1.uasm", "saxpy.v2.uasm"):
        rc, _, err = cli(capsys, "asm", tmp_path / name)
        assert rc == 0, err
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(f"saxpy.{v}{ext}" for v in ("v1", "v2")
                           for ext in (".uasm", ".hex", ".data.hex", ".json", ".lst"))
    for v, src in (("v1", "dot64.uasm"), ("v2", "matvec6.uasm")):     # nobody overwrote the other's bundle
        want = assemble_file(EXAMPLES / src)
        assert Image.read_bundle(tmp_path / f"saxpy.{v}.json").ucode == want.ucode
        assert (tmp_path / f"saxpy.{v}.hex").read_text() == want.ucode_hex()
        assert (tmp_path / f"saxpy.{v}.data.hex").read_text() == want.data_hex()


# -- bug 2: a .hex image runs on its .data.hex --------------------------------------------

def test_run_hex_loads_data_beside_it(tmp_path, capsys):
    assert cli(capsys, "asm", DOT, "-o", tmp_path / "x.hex")[0] == 0
    want = assemble_file(DOT)
    n = 3
    rc, out, err = cli(capsys, "run", tmp_path / "x.hex", "--mem", f"0:{n}", "--json")
    assert rc == 0, err
    assert "data memory from" in err and "x.data.hex" in err
    bits = json.loads(out)["memory"][f"mem[0:{n}]"]["bits"]
    assert [int(b, 16) for b in bits] == want.data[:n] and any(want.data[:n])
    # and the run equals the bundle's run
    rc, out2, _ = cli(capsys, "run", tmp_path / "x.json", "--mem", f"0:{n}", "--json")
    assert json.loads(out2)["cycles"] == json.loads(out)["cycles"] == iss.run(want).cycles


def test_run_hex_without_data_warns(tmp_path, capsys):
    assert cli(capsys, "asm", DOT, "-o", tmp_path / "x.hex", "--no-extra")[0] == 0
    rc, out, err = cli(capsys, "run", tmp_path / "x.hex", "--mem", "0:3")
    assert rc == 0 and "warning" in err and "data memory starts zeroed" in err and "x.data.hex" in err


def test_run_hex_data_checked(tmp_path, capsys):
    assert cli(capsys, "asm", DOT, "-o", tmp_path / "x.hex")[0] == 0
    wide = tmp_path / "wide.data.hex"
    wide.write_text("1" * (isa.BINARY32.width // 4 + 1) + "\n")
    rc, _, err = cli(capsys, "run", tmp_path / "x.hex", "--data-hex", wide)
    one_line_error(rc, err, f"{wide}:1: binary32 data word")
    many = tmp_path / "many.data.hex"
    many.write_text("0\n" * (isa.DEFAULT_DMEM_DEPTH + 1))
    rc, _, err = cli(capsys, "run", tmp_path / "x.hex", "--data-hex", many)
    one_line_error(rc, err, "do not fit in data memory")


# -- bug 4: bundle validation ----------------------------------------------------------------

def _bundle(tmp_path, capsys):
    assert cli(capsys, "asm", DOT, "-o", tmp_path / "x.hex")[0] == 0
    return json.loads((tmp_path / "x.json").read_text())


def _edits(b):
    digits = isa.BINARY32.width // 4
    yield "format binary16", {**b, "format": "binary16"}, "unknown number format 'binary16'"
    yield "top-level array", [b], "expected a JSON object, found an array"
    yield "symbols string", {**b, "symbols": "result"}, "symbols: expected a JSON object"
    yield "ucode_depth string", {**b, "ucode_depth": "4096"}, "ucode_depth: memory depth must be an integer"
    yield "44-digit word", {**b, "ucode": ["1" * (isa.HEX_DIGITS + 1)] + b["ucode"][1:]}, "ucode[0]"
    yield "entry 99999", {**b, "entry": 99999}, "entry: 99999 is outside microcode memory"
    yield "entry -1", {**b, "entry": -1}, "entry: -1 is outside microcode memory"
    yield "4400 words", {**b, "ucode": b["ucode"] + [b["ucode"][-1]] * (4400 - len(b["ucode"]))}, \
        "4400 words do not fit in microcode memory (4096 words)"
    yield "depth 1000", {**b, "ucode_depth": 1000}, "memory depth must be a power of two from 2 to 65536, not 1000"
    yield "wide data", {**b, "data": ["1" * (digits + 1)] + b["data"][1:]}, f"wider than {isa.BINARY32.width} bits"
    yield "symbol outside", {**b, "symbols": {**b["symbols"], "result": {"section": "data", "address": 4095,
                                                                         "size": 2}}}, "outside data memory"
    yield "bool entry", {**b, "entry": True}, "entry: expected an integer"


@pytest.mark.parametrize("engine", PROGRAM_ENGINES)
def test_edited_bundles_are_refused(tmp_path, capsys, engine):
    """One line and status 2 on every engine (the engine is never reached)."""
    b = _bundle(tmp_path, capsys)
    for label, obj, text in _edits(b):
        path = tmp_path / "edited.json"
        path.write_text(json.dumps(obj))
        rc, out, err = cli(capsys, "run", path, "--engine", engine)
        assert out == "", label
        one_line_error(rc, err, text)
        assert "not a valid RAP bundle" in err, label


def test_engines_see_the_same_depths(tmp_path, capsys):
    """A valid bundle with a smaller depth runs on the ISS as it would on the RTL: the depth the RTL
    needs is the one validated."""
    b = _bundle(tmp_path, capsys)
    path = tmp_path / "d.json"
    path.write_text(json.dumps({**b, "ucode_depth": 64}))
    rc, out, err = cli(capsys, "run", path, "--json")
    assert rc == 0 and json.loads(out)["cycles"] == iss.run(assemble_file(DOT)).cycles


# -- bug 5: the cycle limit is a 32-bit CSR on every engine ----------------------------------

@pytest.mark.parametrize("engine", PROGRAM_ENGINES)
def test_cycle_limit_fits_32_bits(capsys, engine):
    rc, out, err = cli(capsys, "run", DOT, "--cycle-limit", 1 << 32, "--engine", engine)
    one_line_error(rc, err, "the cycle limit must be from 0 to 2**32 - 1")
    img = assemble_file(DOT)
    with pytest.raises(UsageError, match="does not fit in the 32-bit CYCLE_LIMIT CSR"):
        engines.run_image(img, engine, rounding=isa.RoundingMode.RNE, ftz=False, cycle_limit=1 << 32)


# -- bug 6: a program that never halts -------------------------------------------------------

SPIN = "spin:   br always, spin\n        halt\n"


@pytest.mark.parametrize("engine", PROGRAM_ENGINES)
def test_no_halt_same_message_on_every_engine(tmp_path, engine):
    """The engines' guard (10 million cycles from the command line) is the same UsageError with the
    same words on every engine; a small guard keeps the test quick."""
    src = tmp_path / "spin.uasm"
    src.write_text(SPIN)
    img = assemble_file(src, ucode_depth=16, dmem_depth=16) if engine == "amaranth" else assemble_file(src)
    guard = 300
    with pytest.raises(UsageError) as info:
        engines.run_image(img, engine, rounding=isa.RoundingMode.RNE, ftz=False, cycle_limit=0, max_cycles=guard)
    assert str(info.value) == (f"the program did not halt within {guard} cycles on the {engine} engine "
                               "(use --cycle-limit N to stop it earlier)")


@pytest.mark.slow
@pytest.mark.parametrize("engine", ("iss", "verilator"))
def test_no_halt_from_the_command_line(tmp_path, capsys, engine):
    src = tmp_path / "spin.uasm"
    src.write_text(SPIN)
    rc, out, err = cli(capsys, "run", src, "--engine", engine)
    one_line_error(rc, err, f"did not halt within {engines.DEFAULT_MAX_CYCLES} cycles on the {engine} engine")


# -- fault halts -------------------------------------------------------------------------------

@pytest.mark.parametrize("engine", ("iss", "verilator"))
def test_fault_halt_has_its_own_status(tmp_path, capsys, engine):
    src = tmp_path / "fault.uasm"
    src.write_text("        ret\n        halt\n")
    want = iss.run(assemble_file(src))
    assert want.halt_reason == isa.HaltReason.RET_UNDERFLOW
    rc, out, err = cli(capsys, "run", src, "--engine", engine, "--json")
    assert rc == EXIT_FAULT and json.loads(out)["halt_reason"] == "RET_UNDERFLOW"
    assert f"stopped with RET_UNDERFLOW at pc {want.halt_pc}, not at a HALT" in err
    rc, out, err = cli(capsys, "run", src, "--engine", engine)
    assert rc == EXIT_FAULT and "halt:        RET_UNDERFLOW" in out and "RET_UNDERFLOW" in err


def test_cycle_limit_halt_is_not_success(capsys):
    limit = 50
    rc, out, err = cli(capsys, "run", DOT, "--cycle-limit", limit, "--json")
    obj = json.loads(out)
    assert rc == EXIT_FAULT and obj["halt_reason"] == "CYCLE_LIMIT" and obj["cycles"] >= limit
    assert "CYCLE_LIMIT" in err


# -- bug 9, command-line parts: eval's inputs --------------------------------------------------

Q = [0.1, -0.4, 0.3, 0.2, 0.5, -0.6]


@pytest.mark.parametrize("q, text", [
    ([True] + Q[1:], "input q: must be a number or a (nested) array of numbers, found true (a boolean)"),
    (False, "found false (a boolean)"),
    ([None] * 6, "found None"),
    ([[0.1], 0.2, 0.3, 0.4, 0.5, 0.6], "ragged"),
])
def test_eval_rejects_non_numbers(tmp_path, capsys, q, text):
    p = tmp_path / "in.json"
    p.write_text(json.dumps({"q": q}))
    for engine in ("reference", "iss"):
        rc, _, err = cli(capsys, "eval", "fk", "--robot", "puma560", "--inputs", p, "--engine", engine)
        one_line_error(rc, err, text)


def test_eval_inputs_directory(tmp_path, capsys):
    rc, _, err = cli(capsys, "eval", "fk", "--robot", "puma560", "--inputs", tmp_path)
    one_line_error(rc, err, f"cannot read {tmp_path}: it is a directory")


def test_long_compile_reports_progress(tmp_path, capsys):
    """Progress lines name the strategy and its instruction count once a compile has run for a while
    (here: from the start)."""
    import io

    from golden.robots import load_robot
    from microasm.kernels.cli import Progress, _compile
    from microasm.kernels.compile import STRATEGIES
    buf = io.StringIO()
    robot = load_robot("puma560")
    with Progress("fk for puma560", quiet=0.0, beat=3600, out=buf) as progress:
        ck = _compile("fk", robot, "binary32", progress=progress)
    lines = buf.getvalue().splitlines()
    assert lines and all(line.startswith("microasm: compile fk for puma560: strategy ") for line in lines)
    assert len(lines) <= len(STRATEGIES)
    assert any(f": {ck.cycles - isa.PIPELINE_FILL} instructions" in line for line in lines)


def test_eval_fault_halt_has_its_own_status(tmp_path, capsys, monkeypatch):
    """eval reports a compiled kernel that stops with a fault like run does (the compiler never
    emits one, so the run is replaced by a real ISS run of a faulting program)."""
    from microasm.kernels import runner
    src = tmp_path / "fault.uasm"
    src.write_text("        ret\n        halt\n")
    fault = iss.run(assemble_file(src))
    monkeypatch.setattr(runner, "run_compiled", lambda ck, values, engine: ({}, fault))
    p = tmp_path / "q.json"
    p.write_text(json.dumps({"q": Q}))
    rc, out, err = cli(capsys, "eval", "fk", "--robot", "puma560", "--inputs", p, "--engine", "iss", "--json")
    assert rc == EXIT_FAULT and out == ""
    assert f"stopped with RET_UNDERFLOW at pc {fault.halt_pc}, not at a HALT" in err
