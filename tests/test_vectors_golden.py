"""Every TestFloat-3 file passes on the golden engine; ``microasm vectors`` command-line behaviour.

The vector folder is ``tests/testfloat`` (or ``$RAP_TESTFLOAT``).  Cost: about 3 s for
all ~2 million IEEE-mode cases (vectorised engine), about 10 s for the fast-mode cross-check
(scalar model as the expected side), under 1 s for the CLI tests."""

import gzip
import re

import numpy as np
import pytest

from microasm import cli, vectors
from rtl.isa import BINARY32, RoundingMode

from .conftest import tf_files, tf_folder

TESTFLOAT = tf_folder()        # tests/testfloat, or $RAP_TESTFLOAT
FILES = tf_files()          # a missing file fails its test (never an empty parameter list)
FINAL = re.compile(r"^(\d+) passed, (\d+) failed$")


def test_testfloat_folder_present():
    missing = [p.name for p in FILES if not p.is_file()]
    assert not missing, f"TestFloat vectors missing from {TESTFLOAT}: {missing}"


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name.split(".")[0])
def test_golden_engine_passes_file(path, capsys):
    n_lines = gzip.decompress(path.read_bytes()).count(b"\n")
    passed, failed = vectors.run_files([str(path)], "golden")
    out = capsys.readouterr().out
    assert failed == 0, out
    assert passed == n_lines


FTZ_FILES = [p for p in FILES
             if re.search(r"_(add|sub|mul|div)_r(near_even|min)\.|_(sqrt|to_|eq|lt)", p.name)]


def test_fast_mode_vectorised_matches_scalar_on_testfloat_operands(capsys):
    """--ftz: the vectorised golden engine against the scalar golden model in fast mode."""
    passed, failed = vectors.run_files([str(p) for p in FTZ_FILES], "golden", ftz=True)
    out = capsys.readouterr().out
    assert failed == 0, out
    assert passed == sum(gzip.decompress(p.read_bytes()).count(b"\n") for p in FTZ_FILES)


# ------------------------------------------------------------------------------------------
# Command line
# ------------------------------------------------------------------------------------------

def _write(tmp_path, name, lines, compress=False):
    p = tmp_path / name
    data = "".join(line + "\n" for line in lines).encode()
    p.write_bytes(gzip.compress(data) if compress else data)
    return p


GOOD_MUL = ["3F800000 40000000 40000000 00", "7F7FFFFF 40000000 7F800000 05",
            "00000001 3F000000 00000000 03", "7F800001 3F800000 FFC00000 10"]


def _main(capsys, argv):
    rc = cli.main(["vectors", *argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_cli_pass_exit_0(tmp_path, capsys):
    p = _write(tmp_path, "f32_mul_rnear_even.txt.gz", GOOD_MUL, compress=True)
    rc, out, err = _main(capsys, [str(p)])
    assert rc == 0, err
    assert out.splitlines()[-1] == "4 passed, 0 failed"
    assert FINAL.match(out.splitlines()[-1])


def test_cli_failure_exit_1_and_report(tmp_path, capsys):
    lines = [*GOOD_MUL, "3F800000 3F800000 3F800001 00", "3F800000 3F800000 3F800000 01"]
    p = _write(tmp_path, "f32_mul_rnear_even.txt", lines)
    rc, out, err = _main(capsys, [str(p)])
    assert rc == 1
    assert out.splitlines()[-1] == "4 passed, 2 failed"
    assert ("f32_mul_rnear_even.txt:5: 3F800000 3F800000  expected 3F800001 flags 00  "
            "got 3F800000 flags 00") in out
    assert ":6:" in out and "expected 3F800000 flags 01" in out


def test_cli_shows_at_most_20_failures(tmp_path, capsys):
    p = _write(tmp_path, "f32_add_rminMag.txt", ["3F800000 3F800000 00000000 00"] * 25)
    rc, out, _ = _main(capsys, [str(p)])
    assert rc == 1
    assert sum(1 for line in out.splitlines() if line.startswith("  f32_add_rminMag.txt:")) == 20
    assert "5 more failing cases" in out
    assert out.splitlines()[-1] == "0 passed, 25 failed"


def test_cli_several_files_totals(tmp_path, capsys):
    a = _write(tmp_path, "f32_mul_rnear_even.txt", GOOD_MUL)
    b = _write(tmp_path, "cases.txt", ["3F800000 40000000 1 00", "7FC00000 3F800000 0 10"])
    rc, out, _ = _main(capsys, [str(a), str(b), "--function", "f32_lt"])
    # --function applies to both files: the mul file now has the wrong number of fields
    assert rc == 2
    rc, out, _ = _main(capsys, [str(b), "--function", "f32_lt"])
    assert rc == 0 and out.splitlines()[-1] == "2 passed, 0 failed"
    rc, out, _ = _main(capsys, [str(b), "--function", "f32_lt_quiet"])
    assert rc == 1 and out.splitlines()[-1] == "1 passed, 1 failed"


def test_cli_rounding_override(tmp_path, capsys):
    # 1 + 2**-24 ties to even (1.0) in RNE, rounds up in RUP
    p = _write(tmp_path, "vec.txt", ["3F800000 33800000 3F800001 01"])
    rc, out, err = _main(capsys, [str(p), "--function", "f32_add"])
    assert rc == 2 and "rounding mode" in err
    rc, out, _ = _main(capsys, [str(p), "--function", "f32_add", "--rounding", "max"])
    assert rc == 0
    rc, out, _ = _main(capsys, [str(p), "--function", "f32_add", "--rounding", "near_even"])
    assert rc == 1


def test_cli_nan_matches_any_nan_but_flags_must_match(tmp_path, capsys):
    p = _write(tmp_path, "f32_add_rmin.txt",
               ["7FC00001 3F800000 FFC00000 00", "7F800001 3F800000 7FC00000 00"])
    rc, out, _ = _main(capsys, [str(p)])
    assert rc == 1 and out.splitlines()[-1] == "1 passed, 1 failed"


def _one_line_error(err):
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("bad_line,msg", [
    ("3F800000 40000000 40000000", "expected 4 fields, found 3"),
    ("3F80000G 40000000 40000000 00", "field 1 is not hexadecimal"),
    ("3F800000 0x400000 40000000 00", "field 2 is not hexadecimal"),
    ("3F800000 40000000 4000_000 00", "field 3 is not hexadecimal"),
    ("3F800000 40000000 140000000 00", "more than 8 hex digits"),
])
def test_cli_malformed_line_exit_2(tmp_path, capsys, bad_line, msg):
    p = _write(tmp_path, "f32_mul_rnear_even.txt", [*GOOD_MUL[:2], bad_line, GOOD_MUL[2]])
    rc, out, err = _main(capsys, [str(p)])
    assert rc == 2
    line = _one_line_error(err)
    assert line.startswith(f"{p}:3: error: ") and msg in line


def test_cli_corrupted_gzip_exit_2(tmp_path, capsys):
    good = gzip.compress(("\n".join(GOOD_MUL * 50) + "\n").encode())
    p = tmp_path / "f32_mul_rmax.txt.gz"
    p.write_bytes(good[: len(good) // 2] + b"\x00garbage" + good[len(good) // 2:])
    rc, out, err = _main(capsys, [str(p)])
    assert rc == 2
    assert "error" in _one_line_error(err)


def test_cli_flags_out_of_range_and_bad_bool(tmp_path, capsys):
    p = _write(tmp_path, "f32_mul_rmax.txt", ["3F800000 40000000 40000000 20"])
    rc, _, err = _main(capsys, [str(p)])
    assert rc == 2 and ":1: error: flags" in _one_line_error(err)
    p = _write(tmp_path, "f32_eq.txt", ["3F800000 40000000 2 00"])
    rc, _, err = _main(capsys, [str(p)])
    assert rc == 2 and "0 or 1" in _one_line_error(err)


@pytest.mark.parametrize("argv,needle", [
    (["/nonexistent/f32_add_rmin.txt"], "cannot read"),
    (["{tmp}/unknown_thing.txt"], "cannot tell the function"),
    (["{tmp}/f32_mul_rnear_even.txt", "--function", "f32_frobnicate"], "unknown function"),
    (["{tmp}/f32_mul_rnear_even.txt", "--engine", "nosuch"], "invalid choice"),
    (["{tmp}/f32_mul_rnear_even.txt", "--rounding", "up"], "invalid choice"),
])
def test_cli_bad_usage_exit_2(tmp_path, capsys, argv, needle):
    _write(tmp_path, "f32_mul_rnear_even.txt", GOOD_MUL)
    _write(tmp_path, "unknown_thing.txt", GOOD_MUL)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, out, err = _main(capsys, argv)
    assert rc == 2
    assert needle in _one_line_error(err)


def test_cli_missing_hardware_engine_exit_2(tmp_path, capsys, monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "rtl.fpu.engines", None)      # as if the module did not exist
    p = _write(tmp_path, "f32_mul_rnear_even.txt", GOOD_MUL)
    rc, out, err = _main(capsys, [str(p), "--engine", "verilator"])
    assert rc == 2
    line = _one_line_error(err)
    assert "verilator" in line and "not available" in line


def test_cli_engine_exception_is_one_line(tmp_path, capsys, monkeypatch):
    def broken(function, fmt, rm, ftz, operands):
        raise RuntimeError("simulator exploded")

    def unsupported(function, fmt, rm, ftz, operands):
        raise NotImplementedError("no binary64 unit in this build")

    p = _write(tmp_path, "f32_mul_rnear_even.txt", GOOD_MUL)
    for eng, needle in ((broken, "simulator exploded"), (unsupported, "no binary64 unit")):
        monkeypatch.setitem(vectors.ENGINES, "amaranth", eng)
        rc, out, err = _main(capsys, [str(p), "--engine", "amaranth"])
        assert rc == 2
        assert needle in _one_line_error(err)


def test_engine_interface_receives_documented_arguments(tmp_path, capsys, monkeypatch):
    seen = {}

    def spy(function, fmt, rm, ftz, operands):
        seen.update(function=function, fmt=fmt, rm=rm, ftz=ftz, shape=operands.shape, dtype=operands.dtype)
        return vectors.golden_engine(function, fmt, rm, ftz, operands)

    monkeypatch.setitem(vectors.ENGINES, "amaranth", spy)
    p = _write(tmp_path, "f32_mul_rmin.txt", [GOOD_MUL[0], "3F800001 3F7FFFFF 3F800000 01"])
    rc, out, _ = _main(capsys, [str(p), "--engine", "amaranth"])
    assert rc == 0
    assert seen == dict(function="f32_mul", fmt=BINARY32, rm=RoundingMode.RDN, ftz=False, shape=(2, 2),
                        dtype=np.uint64)


# ------------------------------------------------------------------------------------------
# CORDIC files: ULP tolerance, NaN matching, NV-only flag comparison (with a stand-in engine)
# ------------------------------------------------------------------------------------------

def test_cordic_ulp_tolerance(tmp_path, capsys, monkeypatch):
    lines = ["3F800000 3F576AA5 01", "00000000 00000000 00", "7F800000 7FC00000 10"]
    p = _write(tmp_path, "f32_sin.txt", lines)

    def off_by(k, flags):
        def eng(function, fmt, rm, ftz, operands):
            assert function == "f32_sin"
            res = np.array([0x3F576AA5 + k, 0x00000000, 0xFFC00001], dtype=np.uint64)
            return res, np.array(flags, dtype=np.uint8)
        return eng

    monkeypatch.setitem(vectors.ENGINES, "amaranth", off_by(1, [0, 0, 0x10]))
    rc, out, _ = _main(capsys, [str(p), "--engine", "amaranth"])
    assert rc == 1 and out.splitlines()[-1] == "2 passed, 1 failed"
    assert "max error 1 ulp" in out
    rc, out, _ = _main(capsys, [str(p), "--engine", "amaranth", "--max-ulp", "1"])
    assert rc == 0 and out.splitlines()[-1] == "3 passed, 0 failed"
    # NX/UF are not compared for CORDIC results, NV is
    monkeypatch.setitem(vectors.ENGINES, "amaranth", off_by(0, [1, 3, 0x10]))
    rc, out, _ = _main(capsys, [str(p), "--engine", "amaranth"])
    assert rc == 0
    monkeypatch.setitem(vectors.ENGINES, "amaranth", off_by(0, [0, 0, 0]))
    rc, out, _ = _main(capsys, [str(p), "--engine", "amaranth"])
    assert rc == 1 and out.splitlines()[-1] == "2 passed, 1 failed"


def test_cordic_negative_ulp_distance(tmp_path, capsys, monkeypatch):
    # results either side of zero: -min_subnormal vs +min_subnormal is 2 ulp
    p = _write(tmp_path, "f32_atan2.txt", ["80000001 3F800000 00000001 01"])

    def eng(function, fmt, rm, ftz, operands):
        assert operands.shape == (1, 2)
        return np.array([0x80000001], dtype=np.uint64), np.array([1], dtype=np.uint8)

    monkeypatch.setitem(vectors.ENGINES, "amaranth", eng)
    rc, out, _ = _main(capsys, [str(p), "--engine", "amaranth", "--max-ulp", "1"])
    assert rc == 1 and "max error 2 ulp" in out
    rc, out, _ = _main(capsys, [str(p), "--engine", "amaranth", "--max-ulp", "2"])
    assert rc == 0


def test_parse_name():
    assert vectors.parse_name("x/f32_mul_rnear_even.txt.gz") == ("f32_mul", "near_even")
    assert vectors.parse_name("f64_eq_signaling.txt.gz") == ("f64_eq_signaling", None)
    assert vectors.parse_name("f32_to_i32_rminMag") == ("f32_to_i32", "minMag")
    assert vectors.parse_name("i32_to_f64_rmax.txt") == ("i32_to_f64", "max")
    assert vectors.parse_name("f64_to_f32_rmin.txt.gz") == ("f64_to_f32", "min")
    assert vectors.parse_name("f32_to_f64.txt.gz") == ("f32_to_f64", None)
    assert vectors.parse_name("f64_atan2.txt") == ("f64_atan2", None)
    assert vectors.parse_name("whatever.txt") == (None, None)


def test_slow_parser_accepts_loose_spacing(tmp_path):
    data = b"3F800000  40000000 40000000 00\r\n\n7f7fffff 40000000 7f800000 05\n"
    arr = vectors.parse_cases("x", data, [8, 8, 8, 2])
    assert arr.tolist() == [[0x3F800000, 0x40000000, 0x40000000, 0], [0x7F7FFFFF, 0x40000000, 0x7F800000, 5]]


def test_cordic_golden_engine_plumbing(tmp_path, capsys):
    """The golden engine reaches golden.cordic (accuracy itself is tested with the CORDIC unit)."""
    import math
    import struct

    def f2b(x):
        return struct.unpack("<I", struct.pack("<f", x))[0]

    xs = [0.5, -1.25, 3.0, 1e-3]
    sin_lines = [f"{f2b(x):08X} {f2b(math.sin(x)):08X} 01" for x in xs] + ["7F800000 7FC00000 10"]
    atan_lines = [f"{f2b(y):08X} {f2b(x):08X} {f2b(math.atan2(y, x)):08X} 01" for x, y in zip(xs, xs[::-1])]
    ps = _write(tmp_path, "f32_sin.txt", sin_lines)
    pa = _write(tmp_path, "f32_atan2.txt", atan_lines)
    rc, out, err = _main(capsys, [str(ps), str(pa), "--max-ulp", "1000"])
    assert rc == 0, out + err
    assert out.splitlines()[-1] == "9 passed, 0 failed"
    assert out.count("max error") == 2
    rc, out, err = _main(capsys, [str(ps), "--ftz"])
    assert rc == 2 and "CORDIC" in _one_line_error(err)
