"""``microasm vectors`` runs CORDIC vector files on the RTL (issue 11, deliver 5).

Two files per format are written by the test: one whose expected column is the golden model's
result (``golden.cordic``: the RTL must match it bit for bit, ``--max-ulp 0``), one whose expected
column is the float64 ``math`` value rounded to the format (binary32 only: float64 is exact enough
there), checked with the accuracy the CORDIC unit guarantees (``--max-ulp 1``).  Both run on
``--engine verilator`` and ``--engine amaranth`` through the command line.

Cost: the Verilator builds of the CORDIC unit are shared with tests/test_cordic_rtl.py (cached by
content; binary64 is ``slow``, its first Verilog conversion ~40 s); the binary32 Amaranth run ~10 s
(one simulator elaboration per file)."""

import math
import re
import struct

import numpy as np
import pytest

from golden import cordic
from microasm.cli import main
from rtl import isa

FINAL = re.compile(r"^(\d+) passed, (\d+) failed$")


def _bits(fmt, xs):
    dt = {32: np.float32, 64: np.float64}[fmt.width]
    ut = {32: np.uint32, 64: np.uint64}[fmt.width]
    return np.asarray(xs, dtype=dt).view(ut).astype(np.uint64)


def operands(fmt, n, seed=5):
    """Angles from tiny to large plus the special values; atan2 pairs over the same set."""
    rng = np.random.default_rng(seed)
    big = float(np.finfo({32: np.float32, 64: np.float64}[fmt.width]).max)
    tiny = float(np.finfo({32: np.float32, 64: np.float64}[fmt.width]).smallest_subnormal)
    specials = [0.0, -0.0, math.inf, -math.inf, math.nan, tiny, -tiny, big, math.pi / 2, -math.pi, 1e-7]
    rand = rng.uniform(-20, 20, n) * 10.0 ** rng.integers(-3, 3, n)
    a = _bits(fmt, np.concatenate([specials, rand]))
    b = np.roll(a, 3)
    return a, b


def golden_lines(fmt, op, n):
    a, b = operands(fmt, n)
    digits = fmt.width // 4
    if op == "atan2":
        res, flags = cordic.vatan2(fmt, a, b)
        return [f"{int(y):0{digits}X} {int(x):0{digits}X} {int(r):0{digits}X} {int(f):02X}"
                for y, x, r, f in zip(a, b, res, flags)]
    res, flags = getattr(cordic, "v" + op)(fmt, a)
    return [f"{int(x):0{digits}X} {int(r):0{digits}X} {int(f):02X}" for x, r, f in zip(a, res, flags)]


def f2b(x):
    return struct.unpack("<I", struct.pack("<f", x))[0]


def reference_lines_f32(op, n):
    """Expected = math's float64 value rounded to binary32 (NV for inf/NaN operands of sin/cos)."""
    rng = np.random.default_rng(11)
    xs = [float(np.float32(v)) for v in rng.uniform(-8, 8, n)]
    out = []
    for k, x in enumerate(xs):
        if op == "atan2":
            y = xs[-1 - k]
            out.append(f"{f2b(y):08X} {f2b(x):08X} {f2b(math.atan2(y, x)):08X} 01")
        else:
            out.append(f"{f2b(x):08X} {f2b(getattr(math, op)(x)):08X} 01")
    if op != "atan2":
        out.append("7F800000 7FC00000 10")          # sin(inf), cos(inf): NaN, invalid
    return out


def _write(tmp_path, name, lines):
    p = tmp_path / name
    p.write_text("".join(line + "\n" for line in lines))
    return p


def _run(capsys, files, engine, max_ulp):
    rc = main(["vectors", *map(str, files), "--engine", engine, "--max-ulp", str(max_ulp)])
    cap = capsys.readouterr()
    last = cap.out.strip().splitlines()[-1] if cap.out.strip() else ""
    return rc, cap.out + cap.err, FINAL.match(last)


def _golden_files(tmp_path, fmt, n, ops=("sin", "cos", "atan2")):
    return [_write(tmp_path, f"{fmt.short}_{op}.txt", golden_lines(fmt, op, n)) for op in ops]


def _cases(files):
    return sum(len(p.read_text().splitlines()) for p in files)


@pytest.mark.slow
@pytest.mark.parametrize("fmt", [isa.BINARY32, isa.BINARY64], ids=lambda f: f.name)
def test_verilator_bit_exact_with_golden(tmp_path, capsys, fmt):
    files = _golden_files(tmp_path, fmt, 300)
    rc, out, m = _run(capsys, files, "verilator", 0)
    assert rc == 0 and m, out
    assert int(m.group(1)) == _cases(files) and int(m.group(2)) == 0, out
    assert out.count("max error 0 ulp") == len(files), out


@pytest.mark.parametrize("fmt", [
    isa.BINARY32, pytest.param(isa.BINARY64, marks=pytest.mark.slow)], ids=lambda f: f.name)
def test_amaranth_bit_exact_with_golden(tmp_path, capsys, fmt):
    # one simulator elaboration per file: the quick tier runs sin and atan2, binary64 all three
    ops = ("sin", "atan2") if fmt is isa.BINARY32 else ("sin", "cos", "atan2")
    files = _golden_files(tmp_path, fmt, 8, ops)
    rc, out, m = _run(capsys, files, "amaranth", 0)
    assert rc == 0 and m, out
    assert int(m.group(1)) == _cases(files) and int(m.group(2)) == 0, out


@pytest.mark.parametrize("engine", ["verilator", pytest.param("amaranth", marks=pytest.mark.slow)])
def test_accuracy_against_float64_reference(tmp_path, capsys, engine):
    n = 200 if engine == "verilator" else 10
    files = [_write(tmp_path, f"f32_{op}.txt", reference_lines_f32(op, n)) for op in ("sin", "cos", "atan2")]
    rc, out, m = _run(capsys, files, engine, 1)
    assert rc == 0 and m and int(m.group(2)) == 0, out
    assert int(m.group(1)) == _cases(files)


def test_a_wrong_expected_value_fails_on_the_rtl(tmp_path, capsys):
    """The check can fail: one expected result 2 ulp off is reported, with its ulp distance."""
    lines = golden_lines(isa.BINARY32, "sin", 20)
    k = next(i for i, line in enumerate(lines) if line.split()[-1] == "01")    # a finite, inexact result
    x, r, f = lines[k].split()
    lines[k] = f"{x} {int(r, 16) + 2:08X} {f}"
    p = _write(tmp_path, "f32_sin.txt", lines)
    rc, out, m = _run(capsys, [p], "verilator", 1)
    assert rc == 1 and m and (int(m.group(1)), int(m.group(2))) == (len(lines) - 1, 1), out
    assert f"f32_sin.txt:{k + 1}:" in out and "(2 ulp)" in out
