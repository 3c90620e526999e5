"""The documentation agrees with the tools.

* Every latency quoted in ``docs/*.md`` equals ``rtl/isa.py``'s.  The units, their latencies and
  the words that name them (unit names, the mnemonics of ``isa.OPS``, the FPU class names, a few
  English words) come from the ISA, so a latency changed there makes every stale quotation fail.
  Statements found: tables with a ``latency`` column (the unit named in the row), table rows
  labelled ``latency`` (the unit named in the row, or the one unit a document is about), and
  prose such as ``add 4``, ``CORDIC latency 31``, ``CORDIC 31 or 53``, ``31-cycle CORDIC``,
  ``sincos (31-cycle latency)``, ``FPSign (L = 1)``, ``a load ... latency 2``.  A format named in
  the clause (binary32/binary64) selects that format's latency, otherwise any format's matches.
  "minimum latency" (of a datapath) is not the ISA's latency and is not checked.
* The PUMA 560 joint limits that ``docs/robots.md`` quotes are the ones the robot file holds.
* Files the docs point at exist.
"""

import math
import re

import pytest

from golden.robots import load_robot
from rtl import isa

from .conftest import ROOT

DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
# docs whose latencies are measurements at other pipeline depths, not statements of the ISA's:
# docs/fpga.md tabulates the units synthesised at explored latencies (`microasm synth --latency N`)
EXPLORED_LATENCIES = {"fpga.md"}
FORMATS = tuple(isa.FORMATS)

# English words and class names for the units, beyond their rtl.isa names and mnemonics
WORDS = {
    "fadd": ("adder", "adds", "FPAdd", "add/sub", "add/subtract"),
    "fmul": ("multiply", "multiplies", "multiplier", "FPMul"),
    "fdiv": ("divide", "divider", "division", "square root", "divide/sqrt", "div/sqrt", "FPDivSqrt"),
    "fcmp": ("compare", "compares", "comparison", "compare/min/max", "FPCompare"),
    "fsgn": ("sign operations", "abs/neg/copysign/move", "FPSign"),
    "fcvt": ("convert", "conversion", "conversions", "FPConvert"),
    "cordic": ("Cordic",),
    "load": ("ld", "loads"),
    "store": ("st", "stores"),
}


def unit_aliases():
    """word (lower case) -> unit name, from rtl.isa (and WORDS for the English words)."""
    out = {u: u for u in isa.UNITS}
    for op in isa.OPS:
        out[op.mnemonic] = op.unit
    for unit, words in WORDS.items():
        assert unit in isa.UNITS, f"WORDS names {unit!r}, which is not a unit of rtl.isa"
        for w in words:
            out[w.lower()] = unit
    return out


ALIASES = unit_aliases()
_ALIAS = "|".join(sorted((re.escape(a) for a in ALIASES), key=len, reverse=True))
_NAME = rf"`?(?<![\w/.-])(?:{_ALIAS})(?![\w/-])`?"
_GROUP = rf"{_NAME}(?:\s*(?:,|and|,\s*and)\s*{_NAME})*"
_FMT = r"(?:\s*\((?:binary32|binary64)\))?"
# "<names> [latency|unit] [is|of|=|:] N [(fmt)] [or|/ M [(fmt)]] [cycles]"
PROSE = [
    re.compile(rf"(?P<names>{_GROUP})(?:\s+(?:latency|unit|pipeline))?\s*(?:is\s+|of\s+|=\s*|:\s*)?"
               rf"(?P<n>\d+){_FMT}(?:\s*(?:or|/)\s*(?P<m>\d+){_FMT})?(?![\d.,]\d|\s*(?:ulp|bits?|%|x\b|M\b|/s))",
               re.I),
    re.compile(rf"(?P<n>\d+)-(?:cycle|stage)\s+(?P<names>{_GROUP})", re.I),
    re.compile(rf"(?P<names>{_GROUP})\W{{0,2}}\((?:L\s*=\s*)?(?P<n>\d+)(?:-cycle latency|\))", re.I),
]
# "latency N" / "L = N" given to the unit named last before it in the clause
BARE = re.compile(r"(?:latency(?: of)?|L\s*=)\s*(?P<n>\d+)\b(?![\d.,]\d)", re.I)
NAME_RE = re.compile(_NAME, re.I)


def _unit_of(text):
    return ALIASES[text.strip("`").lower()]


def _clauses(chunk):
    return [c for c in re.split(r"(?<=[.;])\s+|;\s*", chunk) if c.strip()]


def _formats(clause):
    named = [f for f in FORMATS if f in clause]
    return named or list(FORMATS)


def prose_statements(chunk):
    """(unit, number, formats, text) for each latency statement in a paragraph or list item."""
    out = []
    if not re.search(r"latenc|cycle|\bL\s*=|stage", chunk, re.I):
        return out
    for clause in _clauses(chunk):
        if re.search(r"minimum latency|latency below|at least \d+ cycles", clause, re.I):
            continue
        fmts = _formats(clause)
        taken = []
        for pat in PROSE:
            for m in pat.finditer(clause):
                if any(a <= m.start() < b for a, b in taken):
                    continue
                taken.append(m.span())
                units = {_unit_of(n.group(0)) for n in NAME_RE.finditer(m.group("names"))}
                for u in units:
                    if m.groupdict().get("m"):
                        pairs = list(zip(FORMATS, (m.group("n"), m.group("m"))))
                        out += [(u, int(v), [f], m.group(0)) for f, v in pairs]
                    else:
                        out.append((u, int(m.group("n")), fmts, m.group(0)))
        for m in BARE.finditer(clause):
            if any(a <= m.start() < b for a, b in taken):
                continue
            before = list(NAME_RE.finditer(clause[:m.start()]))
            if before:
                out.append((_unit_of(before[-1].group(0)), int(m.group("n")), fmts,
                            clause[before[-1].start():m.end()]))
    return out


def _cells(line):
    return [c.strip() for c in line.strip().strip("|").split("|")]


def table_statements(rows, doc_unit):
    """Statements in one markdown table (rows[0] the header)."""
    out = []
    header = _cells(rows[0])
    lat_cols = [(j, [f for f in FORMATS if f in h] or list(FORMATS))
                for j, h in enumerate(header) if "latency" in h.lower() and "minimum" not in h.lower()]
    fmt_cols = [(j, [f]) for j, h in enumerate(header) for f in FORMATS if h == f]
    for line in rows[2:]:
        cells = _cells(line)
        named = [_unit_of(m.group(0)) for c in cells[:2] for m in NAME_RE.finditer(c)]
        unit = named[0] if named else None
        for j, fmts in lat_cols:
            if unit and j < len(cells) and re.fullmatch(r"\d+", cells[j]):
                out.append((unit, int(cells[j]), fmts, line.strip()))
        label = cells[0].lower()
        if "latency" in label and "minimum" not in label and (unit or doc_unit):
            for j, fmts in fmt_cols:
                if j < len(cells) and re.fullmatch(r"\d+", cells[j]):
                    out.append((unit or doc_unit, int(cells[j]), fmts, line.strip()))
        out += prose_statements(line)
    return out


def doc_unit(text):
    """The one unit a document's title names (docs/cordic.md: cordic), else None."""
    title = next((line for line in text.splitlines() if line.startswith("# ")), "")
    units = {_unit_of(m.group(0)) for m in NAME_RE.finditer(title)}
    return units.pop() if len(units) == 1 else None


def statements(text):
    """Every latency statement of a markdown text: (line number, unit, number, formats, text)."""
    out = []
    lines = text.splitlines()
    unit = doc_unit(text)
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.lstrip().startswith("```"):                  # code: not statements about latency
            i += 1
            while i < len(lines) and not lines[i].lstrip().startswith("```"):
                i += 1
            i += 1
            continue
        if line.lstrip().startswith("|"):
            start = i
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                i += 1
            out += [(start + 1, *s) for s in table_statements(lines[start:i], unit)]
            continue
        if not line.strip() or line.startswith("#"):
            i += 1
            continue
        start = i
        i += 1
        while (i < len(lines) and lines[i].strip() and not lines[i].lstrip().startswith(("|", "```", "#"))
               and not re.match(r"\s*(?:[*-]|\d+\.)\s", lines[i])):
            i += 1
        out += [(start + 1, *s) for s in prose_statements(" ".join(lines[start:i]))]
    return out


def wrong(stmts):
    return [(ln, u, n, fmts, t) for ln, u, n, fmts, t in stmts
            if n not in {isa.latency(u, f) for f in fmts}]


@pytest.mark.parametrize("path", [p for p in DOCS if p.name not in EXPLORED_LATENCIES], ids=lambda p: p.name)
def test_latencies_quoted_in_docs_equal_the_isa(path):
    bad = wrong(statements(path.read_text()))
    detail = "\n".join(f"  {path.name}:{ln}: {u} {n} ({'/'.join(f)}; rtl.isa: "
                       f"{', '.join(str(isa.latency(u, x)) for x in f)}): {t!r}" for ln, u, n, f, t in bad)
    assert not bad, f"latencies in {path.name} differ from rtl/isa.py:\n{detail}"


def test_docs_quote_latencies():
    """The scanner finds statements in the docs (the table of docs/fpu.md, docs/kernels.md's prose)."""
    found = {(p.name, s[1]) for p in DOCS for s in statements(p.read_text())}
    for unit in ("fadd", "fmul", "fdiv", "fcvt", "fcmp", "fsgn"):
        assert ("fpu.md", unit) in found
    assert ("kernels.md", "cordic") in found


def _wrong_latency(unit):
    return max(isa.latency(unit, f) for f in FORMATS) + 1


@pytest.mark.parametrize("unit", [u for u in isa.UNITS if u not in ("alu", "store")])
def test_scanner_catches_a_wrong_latency(unit):
    """Each statement form, written with the ISA's latency, passes; with another number, fails."""
    name = next(a for a, u in ALIASES.items() if u == unit and a != unit and a.isalpha()) \
        if any(u == unit and a != unit and a.isalpha() for a, u in ALIASES.items()) else unit
    b32, b64 = isa.latency(unit, "binary32"), isa.latency(unit, "binary64")
    forms = [
        lambda n, m: f"Latencies: {name} {n} cycles.",
        lambda n, m: f"The {name} latency {n} sets the schedule.",
        lambda n, m: f"The {name} unit has latency {n} in binary32.",
        lambda n, m: f"Its {n}-cycle {name} is pipelined (latency, binary32).",
        lambda n, m: f"The `{name}` ({n}-cycle latency) binary32 case.",
        lambda n, m: f"latency: {name} {n} or {m}.",
        lambda n, m: f"| unit | latency binary32 | latency binary64 |\n|---|---|---|\n| {unit} | {n} | {m} |",
        lambda n, m: f"# {unit} notes\n\n| | binary32 | binary64 |\n|---|---|---|\n| latency | {n} | {m} |",
    ]
    for form in forms:
        good = form(b32, b64)
        assert statements(good), good
        assert not wrong(statements(good)), good
        bad = form(_wrong_latency(unit), b64 + 1)
        assert wrong(statements(bad)), bad


def test_scanner_ignores_code_minimum_and_other_numbers():
    text = ("# notes\n\n```\nadd f1, f2, f3 ; add 99 cycles\n```\n\n"
            "The minimum latency of the CORDIC datapath is 7 cycles.\n\n"
            "The add unit handles 1000 cases/s, its error is 3 ulp in 12 cycles of sqrt 2.5 x.\n")
    assert not wrong(statements(text)), statements(text)


# ------------------------------------------------------------------------------------------
# Other facts the docs state
# ------------------------------------------------------------------------------------------

def test_puma560_joint_limits_in_docs_are_the_robot_files():
    text = (ROOT / "docs" / "robots.md").read_text()
    section = text[text.index("### `puma560`"):]
    m = re.search(r"joint limits[^\[]*((?:\[-?\d+,\s*-?\d+\],?\s*)+)degrees", section)
    assert m, "docs/robots.md quotes no PUMA 560 joint limits"
    quoted = [tuple(float(v) for v in pair) for pair in re.findall(r"\[(-?\d+),\s*(-?\d+)\]", m.group(1))]
    robot = load_robot("puma560")
    held = [tuple(round(math.degrees(v), 6) for v in link.qlim) for link in robot.links]
    assert quoted == held


def test_files_named_in_docs_exist():
    missing = []
    for path in DOCS:
        for m in re.finditer(r"`((?:docs|notes|rtl|golden|microasm|tests|benchmarks|examples)/[\w./-]+\.\w+)`",
                             path.read_text()):
            if "<" not in m.group(1) and not (ROOT / m.group(1)).exists():
                missing.append(f"{path.name}: {m.group(1)}")
    assert not missing, missing
