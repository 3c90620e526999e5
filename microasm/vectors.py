"""``microasm vectors``: run Berkeley TestFloat-3 vector files through a floating-point engine.

Usage::

    microasm vectors FILE... [--engine golden|amaranth|verilator] [--ftz] [--function F]
                             [--rounding rne|rtz|rdn|rup] [--max-ulp N]

Each file (gzip-compressed or plain text) holds one case a line, hexadecimal fields separated by
single spaces: the operands, the expected result and the expected flags (the format of
``tests/testfloat/README.md``).  The function and the rounding mode come from the file name
(``f32_mul_rnear_even.txt.gz``, ``f64_eq_signaling.txt.gz``, ``i32_to_f64_rmax.txt``,
``f32_to_f64.txt.gz``) unless ``--function``/``--rounding`` override them.  Rounding modes are
spelled as everywhere in ``microasm`` (``rne``, ``rtz``, ``rdn``, ``rup``); TestFloat's names
(``near_even``, ``minMag``, ``min``, ``max``, as in the file names) are accepted as aliases.

Checking: results must be bit-identical and the five flags must match, except that a NaN result
matches any expected NaN (RAP returns the canonical NaN; TestFloat's SoftFloat uses x86 NaNs).
With ``--ftz`` the engine runs in fast mode and the expected results and flags are computed by
the scalar golden model (:mod:`golden.softfloat`) in fast mode from the file's operands
(TestFloat has no flush-to-zero mode).  CORDIC functions (``f32_sin``, ``f32_cos``,
``f32_atan2`` with operands y then x, and the ``f64_`` forms) expect the correctly rounded value;
a result within ``--max-ulp`` units in the last place passes, NaN must match NaN, and only the
invalid flag (NV) is compared (CORDIC results are inexact by construction).  The largest ULP
error seen is reported.  ``--max-ulp`` has no effect on the IEEE operations.

Output: up to 20 failing cases per file, one summary line per file, and a last line that is
exactly ``N passed, M failed``.  Exit status 0 when nothing failed, 1 when a case failed, 2 for
bad input (unreadable file, unknown function, malformed line: ``file:line: error: ...``, engine
not available), never a traceback.

Engine interface
----------------
An engine is a callable::

    run(function: str, fmt: rtl.isa.Format, rm: rtl.isa.RoundingMode, ftz: bool,
        operands: numpy.ndarray)  ->  (results, flags)

``function`` is the TestFloat function name (``"f32_add"``, ``"f64_lt_quiet"``,
``"i32_to_f32"``, ``"f32_to_f64"``, ``"f32_sin"``, ...; see :data:`FUNCTIONS`).  ``fmt`` is the
format of the unit that executes it: the float format in the name for arithmetic, comparisons,
CORDIC and ``fNN_to_i32``/``i32_to_fNN``; ``BINARY64`` for ``f32_to_f64`` and ``f64_to_f32`` (they
exist only in the binary64 build).  ``rm`` is the rounding mode (RNE for functions that do not
round).  ``operands`` is ``uint64[n, k]`` (k = 1 or 2; binary32 and int32 values in the low 32
bits).  The engine returns ``results uint64[n]`` (comparisons 0/1, int32 results as 32-bit
patterns, binary32 results in the low 32 bits) and ``flags uint8[n]`` (:class:`rtl.isa.Flag`
bits).  An engine that cannot run a function raises ``NotImplementedError(reason)``.

Registry: :data:`ENGINES` maps a name to the engine or to ``None`` for engines imported lazily
from ``rtl.fpu.engines`` (which exposes ``ENGINES = {"amaranth": run, "verilator": run}``).
"""

import gzip
import os
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rtl.isa import BINARY32, BINARY64, FORMATS, Format, RoundingMode

from . import options
from .errors import UsageError

MAX_SHOWN = 20

_RM_NAME = options.ROUNDING_NAME


@dataclass(frozen=True)
class Function:
    name: str
    fmt: Format             # the executing unit's format (passed to engines)
    arg_widths: tuple       # operand widths in bits
    result: str             # "f32", "f64", "i32" or "bool"
    rounds: bool
    cordic: bool = False


def _build_functions():
    fns = {}
    for fmt in (BINARY32, BINARY64):
        s, w = fmt.short, fmt.width
        for op in ("add", "sub", "mul", "div"):
            fns[f"{s}_{op}"] = Function(f"{s}_{op}", fmt, (w, w), s, True)
        fns[f"{s}_sqrt"] = Function(f"{s}_sqrt", fmt, (w,), s, True)
        for op in ("eq", "eq_signaling", "lt", "lt_quiet", "le", "le_quiet"):
            fns[f"{s}_{op}"] = Function(f"{s}_{op}", fmt, (w, w), "bool", False)
        fns[f"{s}_to_i32"] = Function(f"{s}_to_i32", fmt, (w,), "i32", True)
        fns[f"i32_to_{s}"] = Function(f"i32_to_{s}", fmt, (32,), s, True)
        for op in ("sin", "cos"):
            fns[f"{s}_{op}"] = Function(f"{s}_{op}", fmt, (w,), s, False, cordic=True)
        fns[f"{s}_atan2"] = Function(f"{s}_atan2", fmt, (w, w), s, False, cordic=True)
    fns["f32_to_f64"] = Function("f32_to_f64", BINARY64, (32,), "f64", False)
    fns["f64_to_f32"] = Function("f64_to_f32", BINARY64, (64,), "f32", True)
    return fns


FUNCTIONS = _build_functions()

_NAME_RE = re.compile(r"^(?P<fn>.+?)(?:_r(?P<rm>near_even|minMag|min|max))?$")


def parse_name(path):
    """(function name or None, rounding name or None) from a TestFloat file name."""
    base = Path(path).name
    for suffix in (".gz", ".txt"):
        if base.endswith(suffix):
            base = base[: -len(suffix)]
    m = _NAME_RE.match(base)
    fn, rm = m.group("fn"), m.group("rm")
    return (fn if fn in FUNCTIONS else None), rm


# --------------------------------------------------------------------------------------------
# Reading files
# --------------------------------------------------------------------------------------------

class BadInput(Exception):
    """One-line input error (already formatted)."""


_HEX = np.full(256, 255, dtype=np.uint8)
for _i, _c in enumerate(b"0123456789"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    _HEX[_c] = 10 + _i
    _HEX[_c - 32] = 10 + _i


def read_bytes(path):
    try:
        with open(path, "rb") as fh:
            data = fh.read()
        if data[:2] == b"\x1f\x8b":
            data = gzip.decompress(data)
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise BadInput(f"{path}: error: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    except Exception as exc:      # zlib.error and friends from a damaged gzip stream
        raise BadInput(f"{path}: error: cannot read: {exc}") from None
    return data


def parse_cases(path, data, widths):
    """Parse lines of hex fields with the given widths in hex digits -> uint64[n, len(widths)]."""
    line_len = sum(widths) + len(widths) - 1
    if data and not data.endswith(b"\n"):
        data += b"\n"
    n_lines = len(data) // (line_len + 1)
    if data and len(data) == n_lines * (line_len + 1):
        arr = np.frombuffer(data, dtype=np.uint8).reshape(n_lines, line_len + 1)
        ok = arr[:, line_len] == ord("\n")
        pos = 0
        cols = []
        for i, w in enumerate(widths):
            digits = _HEX[arr[:, pos:pos + w]]
            ok &= (digits != 255).all(axis=1)
            cols.append(digits)
            pos += w
            if i < len(widths) - 1:
                ok &= arr[:, pos] == ord(" ")
                pos += 1
        if ok.all():
            out = np.zeros((n_lines, len(widths)), dtype=np.uint64)
            for i, (w, digits) in enumerate(zip(widths, cols)):
                v = np.zeros(n_lines, dtype=np.uint64)
                for j in range(w):
                    v = (v << np.uint64(4)) | digits[:, j].astype(np.uint64)
                out[:, i] = v
            return out
    return _parse_slow(path, data, widths)


_HEX_TOKEN = re.compile(rb"[0-9A-Fa-f]+")


def _parse_slow(path, data, widths):
    """Line-by-line parser (uneven spacing, CRLF, blank lines) with exact error positions."""
    rows = []
    for lineno, raw in enumerate(data.split(b"\n"), 1):
        line = raw.strip()
        if not line:
            continue
        toks = line.split()
        if len(toks) != len(widths):
            raise BadInput(f"{path}:{lineno}: error: expected {len(widths)} fields, found {len(toks)}")
        row = []
        for k, (tok, w) in enumerate(zip(toks, widths)):
            if not _HEX_TOKEN.fullmatch(tok):
                raise BadInput(f"{path}:{lineno}: error: field {k + 1} is not hexadecimal: "
                               f"{tok.decode('latin-1')!r}")
            v = int(tok, 16)
            if len(tok) > w and v >> (4 * w):
                raise BadInput(f"{path}:{lineno}: error: field {k + 1} has more than {w} hex digits")
            row.append(v)
        rows.append(row)
    if not rows:
        raise BadInput(f"{path}: error: no test cases")
    return np.array(rows, dtype=np.uint64).reshape(len(rows), len(widths))


def _digits(kind):
    return {"f32": 8, "f64": 16, "i32": 8, "bool": 1}[kind]


# --------------------------------------------------------------------------------------------
# Engines
# --------------------------------------------------------------------------------------------

_CMP = {
    "eq": ("eq", False), "eq_signaling": ("eq", True), "lt": ("lt", True), "lt_quiet": ("lt", False),
    "le": ("le", True), "le_quiet": ("le", False),
}


def golden_engine(function, fmt, rm, ftz, operands):
    """The NumPy golden engine (golden.softfloat_vec, golden.cordic for CORDIC functions)."""
    from golden import softfloat_vec as sv
    fn = FUNCTIONS[function]
    ops = np.asarray(operands, dtype=np.uint64)
    a = ops[:, 0]
    op = function[4:] if function.startswith(("f32_", "f64_")) else function
    if fn.cordic:
        try:
            from golden import cordic
        except ImportError as exc:
            raise NotImplementedError(f"golden.cordic is not available ({exc})") from None
        if op == "atan2":
            return cordic.vatan2(fmt, a, ops[:, 1], ftz=ftz)
        return getattr(cordic, "v" + op)(fmt, a, ftz=ftz)
    return sv.by_name(function, fmt, rm, ftz, ops)


def scalar_reference(function, fmt, rm, ftz, operands):
    """Expected results from the scalar golden model (used for --ftz)."""
    from golden import softfloat as sf
    op = function[4:] if function.startswith(("f32_", "f64_")) else function
    rows = [tuple(int(v) for v in row) for row in operands]
    if op in ("add", "sub", "mul", "div"):
        f = getattr(sf, op)
        out = [f(fmt, r[0], r[1], rm, ftz) for r in rows]
    elif op == "sqrt":
        out = [sf.sqrt(fmt, r[0], rm, ftz) for r in rows]
    elif op in _CMP:
        base, signaling = _CMP[op]
        f = getattr(sf, base)
        out = [f(fmt, r[0], r[1], signaling, ftz) for r in rows]
        out = [(int(v), fl) for v, fl in out]
    elif op == "to_i32":
        out = [sf.to_i32(fmt, r[0], rm, ftz) for r in rows]
    elif function.startswith("i32_to_"):
        out = [sf.from_i32(fmt, r[0], rm) for r in rows]
    elif function == "f32_to_f64":
        out = [sf.f32_to_f64(r[0], ftz) for r in rows]
    elif function == "f64_to_f32":
        out = [sf.f64_to_f32(r[0], rm, ftz) for r in rows]
    else:
        raise NotImplementedError(function)
    res = np.array([o[0] for o in out], dtype=np.uint64)
    flags = np.array([o[1] for o in out], dtype=np.uint8)
    return res, flags


ENGINES = {"golden": golden_engine, "amaranth": None, "verilator": None}


def get_engine(name):
    if name not in ENGINES:
        raise UsageError(f"unknown engine {name!r} (choose from {', '.join(ENGINES)})")
    if ENGINES[name] is not None:
        return ENGINES[name]
    try:
        import importlib
        mod = importlib.import_module("rtl.fpu.engines")
    except ModuleNotFoundError as exc:
        raise UsageError(f"engine {name!r} is not available: module {exc.name} not found") from None
    except Exception as exc:
        raise UsageError(f"engine {name!r} is not available: importing rtl.fpu.engines failed: "
                         f"{type(exc).__name__}: {exc}") from None
    engines = getattr(mod, "ENGINES", {})
    if name not in engines:
        raise UsageError(f"engine {name!r} is not available: rtl.fpu.engines.ENGINES has no {name!r}")
    return engines[name]


# --------------------------------------------------------------------------------------------
# Checking
# --------------------------------------------------------------------------------------------

def _is_nan(kind, v):
    fmt = FORMATS["binary32" if kind == "f32" else "binary64"]
    mag = v & np.uint64(fmt.sign_bit - 1)
    return mag > np.uint64(((1 << fmt.exp_bits) - 1) << fmt.frac_bits)


def _ordered(kind, v):
    """Map float bit patterns to integers whose differences count ULPs."""
    fmt = FORMATS["binary32" if kind == "f32" else "binary64"]
    mag = (v & np.uint64(fmt.sign_bit - 1)).astype(np.int64)
    return np.where((v >> np.uint64(fmt.width - 1)) == 1, -mag, mag)


def ulp_distance(kind, expected, got):
    e = _ordered(kind, expected)
    g = _ordered(kind, got)
    # differences of two int64 in (-2**63, 2**63) may overflow: go through float for huge ones
    d = np.abs(e.astype(np.float64) - g.astype(np.float64))
    small = d < 2.0 ** 62
    exact = np.abs(np.where(small, e, 0) - np.where(small, g, 0)).astype(np.float64)
    return np.where(small, exact, d)


@dataclass
class FileResult:
    passed: int
    failed: int
    max_ulp: float | None


def _hex(v, digits):
    return f"{int(v):0{digits}X}"


def check_file(path, fn, rm, engine_name, engine, ftz, max_ulp, out):
    widths = [w // 4 for w in fn.arg_widths] + [_digits(fn.result), 2]
    cases = parse_cases(path, read_bytes(path), widths)
    k = len(fn.arg_widths)
    operands = np.ascontiguousarray(cases[:, :k])
    expected = cases[:, k].copy()
    exp_flags = cases[:, k + 1].astype(np.uint8)
    if (cases[:, k + 1] > 0x1F).any():
        line = int(np.argmax(cases[:, k + 1] > 0x1F)) + 1
        raise BadInput(f"{path}:{line}: error: flags field out of range (5 flag bits)")
    if fn.result == "bool" and (expected > 1).any():
        line = int(np.argmax(expected > 1)) + 1
        raise BadInput(f"{path}:{line}: error: comparison result must be 0 or 1")
    if ftz:
        expected, exp_flags = scalar_reference(fn.name, fn.fmt, rm, True, operands)
    t0 = time.perf_counter()
    try:
        res, flags = engine(fn.name, fn.fmt, rm, ftz, operands)
    except NotImplementedError as exc:
        raise UsageError(f"engine {engine_name!r} cannot run {fn.name}: {exc or 'not implemented'}") from None
    except UsageError:
        raise
    except Exception as exc:
        if os.environ.get("RAP_VECTORS_TRACEBACK"):
            raise
        raise UsageError(f"engine {engine_name!r} failed on {path}: {type(exc).__name__}: {exc} "
                         "(set RAP_VECTORS_TRACEBACK=1 for a traceback)") from None
    elapsed = time.perf_counter() - t0
    res = np.asarray(res).astype(np.uint64).reshape(-1)
    flags = np.asarray(flags).astype(np.uint8).reshape(-1)
    n = len(expected)
    if len(res) != n or len(flags) != n:
        raise UsageError(f"engine {engine_name!r} returned {len(res)} results and {len(flags)} flags "
                         f"for {n} cases of {path}")
    max_err = None
    if fn.cordic:
        nan_e = _is_nan(fn.result, expected)
        nan_g = _is_nan(fn.result, res)
        dist = ulp_distance(fn.result, expected, res)
        dist = np.where(nan_e | nan_g, 0.0, dist)
        ok_val = np.where(nan_e | nan_g, nan_e & nan_g, dist <= max_ulp)
        ok = ok_val & ((flags & 0x10) == (exp_flags & 0x10))
        finite = ~(nan_e | nan_g)
        max_err = float(dist[finite].max()) if finite.any() else 0.0
    else:
        ok_val = res == expected
        if fn.result in ("f32", "f64"):
            ok_val |= _is_nan(fn.result, expected) & _is_nan(fn.result, res)
        ok = ok_val & (flags == exp_flags)
    bad = np.flatnonzero(~ok)
    rd = _digits(fn.result)
    for idx in bad[:MAX_SHOWN]:
        ops_txt = " ".join(_hex(operands[idx, i], w // 4) for i, w in enumerate(fn.arg_widths))
        extra = ""
        if fn.cordic and max_err is not None:
            extra = f" ({ulp_distance(fn.result, expected[idx:idx + 1], res[idx:idx + 1])[0]:.0f} ulp)"
        print(f"  {Path(path).name}:{idx + 1}: {ops_txt}  expected {_hex(expected[idx], rd)} "
              f"flags {_hex(exp_flags[idx], 2)}  got {_hex(res[idx], rd)} flags {_hex(flags[idx], 2)}{extra}",
              file=out)
    if len(bad) > MAX_SHOWN:
        print(f"  ... {len(bad) - MAX_SHOWN} more failing cases in {Path(path).name}", file=out)
    failed = len(bad)
    mode = f" {_RM_NAME[rm]}" if fn.rounds else ""
    fast = " ftz (expected from golden.softfloat)" if ftz else ""
    ulp_txt = f", max error {max_err:.0f} ulp (limit {max_ulp})" if max_err is not None else ""
    status = "ok" if not failed else "FAIL"
    print(f"{path}: {fn.name}{mode}{fast} [{engine_name}]: {n} cases, {n - failed} passed, {failed} failed"
          f"{ulp_txt} ({elapsed:.2f} s) {status}", file=out)
    return FileResult(n - failed, failed, max_err)


def run_files(paths, engine_name="golden", ftz=False, function=None, rounding=None, max_ulp=0,
              out=None):
    """Check files; returns (passed, failed).  Raises UsageError / BadInput for bad input."""
    out = sys.stdout if out is None else out
    if max_ulp < 0:
        raise UsageError("--max-ulp must be >= 0")
    jobs = []
    for path in paths:
        fname, rname = parse_name(path)
        if function is not None:
            if function not in FUNCTIONS:
                raise UsageError(f"unknown function {function!r} (known: {', '.join(sorted(FUNCTIONS))})")
            fname = function
        if fname is None:
            raise UsageError(f"{path}: cannot tell the function from the file name (use --function)")
        fn = FUNCTIONS[fname]
        if rounding is not None:
            rname = rounding
        if fn.rounds and rname is None:
            raise UsageError(f"{path}: cannot tell the rounding mode from the file name (use --rounding)")
        try:
            rm = options.rounding_mode(rname) if (fn.rounds and rname) else RoundingMode.RNE
        except ValueError as exc:
            raise UsageError(f"--rounding: {exc}") from None
        if ftz and fn.cordic:
            raise UsageError(f"{path}: --ftz is not supported for CORDIC vector files")
        jobs.append((path, fn, rm))
    engine = get_engine(engine_name)
    passed = failed = 0
    for path, fn, rm in jobs:
        r = check_file(path, fn, rm, engine_name, engine, ftz, max_ulp, out)
        passed += r.passed
        failed += r.failed
    return passed, failed


def _handler(args):
    t0 = time.perf_counter()
    try:
        passed, failed = run_files(args.files, args.engine, args.ftz, args.function, args.rounding,
                                   args.max_ulp)
    except BadInput as exc:
        sys.stdout.flush()
        print(str(exc), file=sys.stderr)
        return 2
    print(f"{len(args.files)} file(s), {time.perf_counter() - t0:.1f} s")
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


def register(subparsers):
    p = subparsers.add_parser(
        "vectors", help="run TestFloat-3 vector files through a floating-point engine",
        description="Run Berkeley TestFloat-3 vector files (gzip or plain) through an engine and "
                    "compare results and flags (a NaN matches any NaN).")
    p.add_argument("files", nargs="+", metavar="FILE", help="TestFloat vector file(s)")
    options.add_engine(p, tuple(ENGINES), "golden")
    options.add_ftz(p, help="fast mode (flush subnormals to zero): expected values from the golden model in "
                            "fast mode")
    p.add_argument("--function", metavar="F",
                   help="function name, e.g. f32_add (default: from the file name)")
    options.add_rounding(p, default=None, help="rounding mode (default: from the file name)")
    p.add_argument("--max-ulp", type=int, default=0, metavar="N",
                   help="CORDIC functions: accept results within N ulp of the correctly rounded value "
                        "(default 0; IEEE operations are always exact)")
    p.set_defaults(handler=_handler)
