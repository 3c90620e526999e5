"""``microasm compile`` of a linked program (issue 9 item 2): KERNEL+KERNEL+... and --program; the
written .uasm assembles with one text label per entry and one symbol per variable; misuse is one
line and exit status 2.  About 3 s."""

import pytest

from golden.robots import load_robot
from microasm.assembler import assemble_file
from microasm.cli import main
from microasm.kernels.programs import build


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_compile_linked_kernels(capsys, tmp_path):
    out = tmp_path / "p.uasm"
    rc, text, err = run(capsys, "compile", "controller+le_accumulate+le_terms", "--robot", "planar3", "-o", str(out))
    assert rc == 0, err
    assert "3 entries" in text and "entry le_terms:" in text
    img = assemble_file(out)
    assert not img.warnings
    for label in ("controller", "le_accumulate", "le_terms"):
        assert img.symbols[label].section == "text"
    # M, C, g and qdd are one symbol each, written by one entry and read by another
    for var, size in (("M", 9), ("C", 27), ("g", 3), ("qdd", 3), ("tau", 3)):
        s = img.symbols[f"v_{var}"]
        assert s.section == "data" and s.size == size


def test_compile_program(capsys, tmp_path):
    out = tmp_path / "s.uasm"
    rc, text, err = run(capsys, "compile", "--program", "prescribed", "--robot", "planar2", "-o", str(out))
    assert rc == 0, err
    p = build("prescribed", load_robot("planar2"))
    assert out.read_text() == p.uasm
    assert f"entry period: {p.cycles['period']} cycles" in text and f"{len(p.entries)} entries" in text
    img = assemble_file(out)
    assert img.ucode == p.image.ucode and img.data == p.image.data


@pytest.mark.parametrize("argv, msg", [
    (("fk+nope",), "unknown kernel 'nope'"),
    (("fk+fk",), "kernel listed twice"),
    (("--program", "pid"), "unknown controller 'pid'"),
    ((), "give a KERNEL"),
    (("fk", "--program", "seraji"), "not both"),
    (("fk+jacobian", "--registers", "8"), "apply to a single kernel"),
])
def test_compile_program_errors(capsys, tmp_path, argv, msg):
    rc, _, err = run(capsys, "compile", *argv, "--robot", "planar2", "-o", str(tmp_path / "x.uasm"))
    assert rc == 2 and msg in err and err.count("\n") == 1
