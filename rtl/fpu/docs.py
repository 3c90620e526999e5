"""The latency / issue-interval table of docs/fpu.md, generated from rtl/isa.py.

``python -m rtl.fpu.docs`` prints the table; ``python -m rtl.fpu.docs --update`` rewrites the
block between the ``<!-- latency-table -->`` markers of docs/fpu.md.  ``tests/test_fpu_units.py``
fails when the committed table differs from :func:`latency_table`.
"""

import sys
from pathlib import Path

from .. import isa

UNITS = (
    ("fadd", "FPAdd", "rtl/fpu/add.py", "add, sub"),
    ("fmul", "FPMul", "rtl/fpu/mul.py", "mul"),
    ("fdiv", "FPDivSqrt", "rtl/fpu/divsqrt.py", "div, sqrt"),
    ("fcvt", "FPConvert", "rtl/fpu/convert.py", "ftoi, itof, ftod, dtof"),
    ("fcmp", "FPCompare", "rtl/fpu/compare.py", "ceq, clt, cle, ceqs, cltq, cleq, min, max"),
    ("fsgn", "FPSign", "rtl/fpu/sign.py", "abs, neg, cpsgn, mov"),
)


def deepest(name, fmt):
    """The largest latency that still places every register at a cut point (beyond it a unit only
    adds delay registers); None for the units without cut points."""
    from .add import FPAdd
    from .convert import FPConvert
    from .divsqrt import CUTS, DIGITS
    from .mul import FPMul
    cuts = {"fadd": FPAdd.CUTS, "fmul": FPMul.CUTS, "fcvt": FPConvert.CUTS}
    if name in cuts:
        return 2 + len(cuts[name])
    if name == "fdiv":       # one radix-4 digit per cycle, every cut (the rounding's and lz)
        return 3 + DIGITS[fmt] + len(CUTS)
    return None

BEGIN = "<!-- latency-table -->"
END = "<!-- /latency-table -->"


def latency_table():
    rows = ["| unit (`rtl.isa`) | class | operations | latency binary32 | latency binary64 | "
            "issue interval binary32 | issue interval binary64 | deepest (all cut points) |",
            "|---|---|---|---|---|---|---|---|"]
    for name, cls, _path, ops in UNITS:
        b32, b64 = deepest(name, "binary32"), deepest(name, "binary64")
        bound = "-" if b32 is None else (f"{b32}" if b32 == b64 else f"{b32} / {b64}")
        rows.append(f"| {name} | `{cls}` | {ops} | {isa.latency(name, 'binary32')} | "
                    f"{isa.latency(name, 'binary64')} | {isa.issue_interval(name, 'binary32')} | "
                    f"{isa.issue_interval(name, 'binary64')} | {bound} |")
    return "\n".join(rows) + "\n"


def update(path):
    text = Path(path).read_text()
    a = text.index(BEGIN) + len(BEGIN)
    b = text.index(END)
    Path(path).write_text(text[:a] + "\n" + latency_table() + text[b:])


if __name__ == "__main__":
    if sys.argv[1:] == ["--update"]:
        update(Path(__file__).resolve().parents[2] / "docs" / "fpu.md")
    elif not sys.argv[1:]:
        sys.stdout.write(latency_table())
    else:
        print("usage: python -m rtl.fpu.docs [--update]", file=sys.stderr)
        sys.exit(2)
