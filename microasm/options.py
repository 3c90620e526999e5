"""The command line's one vocabulary: engine names, rounding modes, exit statuses and the options
that several commands share.  Every command adds these options with the functions below, so a
name, a help text or a check exists once.

Output files: a command writes only into a folder that exists; a missing folder is refused
(``cannot write X: directory D does not exist``, status 2) by every command.  The one exception is
the default waveform folder ``sim_out/`` of ``run --vcd`` without a path, which is created.
"""

import argparse
from pathlib import Path

from rtl import isa

from .errors import UsageError
from .image import DEPTH_RULE, depth_problem

# every engine name the command line knows, with what it is (help texts are built from this)
ENGINES = {
    "iss": "the instruction-set simulator (golden.iss)",
    "golden": "the bit-exact floating-point models (golden.softfloat_vec, golden.cordic)",
    "reference": "the float64 robot mathematics (golden.robot)",
    "float64": "a linked control program's float64 twin (loop: the engines' protocol and cycle counts)",
    "amaranth": "the RTL in the Amaranth simulator",
    "verilator": "the RTL compiled by Verilator",
}
PROGRAM_ENGINES = ("iss", "amaranth", "verilator")      # the engines that run microcode images

ROUNDING = {"rne": isa.RoundingMode.RNE, "rtz": isa.RoundingMode.RTZ, "rdn": isa.RoundingMode.RDN,
            "rup": isa.RoundingMode.RUP}
ROUNDING_ALIASES = {"near_even": "rne", "minMag": "rtz", "min": "rdn", "max": "rup"}   # TestFloat's names
ROUNDING_NAME = {mode: name for name, mode in ROUNDING.items()}

# exit statuses of every command
EXIT_OK = 0
EXIT_FAILED = 1        # a check failed (vectors: a case failed) or an engine broke down
EXIT_USAGE = 2         # misuse or bad input: one line on stderr (source files: file:line:col: error:)
EXIT_FAULT = 3         # run/eval: the program stopped with a halt reason other than HALT
EXIT_STATUS_HELP = ("Exit status: 0 success, 1 a check failed or an engine broke down, 2 misuse or bad "
                    "input, 3 the program stopped with a halt reason other than HALT (a fault or a limit)")

CYCLE_LIMIT_BITS = 32


# --------------------------------------------------------------------------------------------
# value checks (argparse types: an ArgumentTypeError becomes "argument --x: message", status 2)
# --------------------------------------------------------------------------------------------

def integer(text):
    try:
        return int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def depth(text):
    value = integer(text)
    problem = depth_problem(value)
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return value


def cycle_limit(text):
    value = integer(text)
    if not 0 <= value < 1 << CYCLE_LIMIT_BITS:
        raise argparse.ArgumentTypeError(f"the cycle limit must be from 0 to 2**{CYCLE_LIMIT_BITS} - 1 "
                                         f"({(1 << CYCLE_LIMIT_BITS) - 1}), not {text}")
    return value


def rounding(text):
    """A rounding-mode name (``rne`` ...) or a TestFloat alias; returns the canonical name."""
    name = ROUNDING_ALIASES.get(text, text)
    if name not in ROUNDING:
        raise argparse.ArgumentTypeError(
            f"invalid choice: {text!r} (choose from {', '.join(ROUNDING)}; TestFloat's "
            f"{', '.join(ROUNDING_ALIASES)} are accepted too)")
    return name


def rounding_mode(text):
    """The :class:`rtl.isa.RoundingMode` of a name or alias (``ValueError`` for an unknown one)."""
    try:
        return ROUNDING[rounding(text)]
    except argparse.ArgumentTypeError as exc:
        raise ValueError(str(exc)) from None


def output_path(path, what="output"):
    """Refuse an output path whose folder is missing or is not a folder (one rule everywhere)."""
    path = Path(path)
    parent = path.parent
    if path.is_dir():
        raise UsageError(f"cannot write {path}: it is a directory")
    if not parent.exists():
        raise UsageError(f"cannot write {path}: directory {parent} does not exist")
    if not parent.is_dir():
        raise UsageError(f"cannot write {path}: {parent} is not a directory")
    return path


# --------------------------------------------------------------------------------------------
# shared options
# --------------------------------------------------------------------------------------------

def engine_help(names, default):
    return "; ".join(f"{n}: {ENGINES[n]}" for n in names) + f" (default {default})"


def add_engine(p, names, default):
    p.add_argument("--engine", choices=list(names), default=default, help=engine_help(names, default))


def add_rounding(p, default="rne", help=None):
    text = help or "dynamic rounding mode (the MODE CSR)"
    p.add_argument("--rounding", type=rounding, default=default, metavar="|".join(ROUNDING),
                   help=f"{text}: {', '.join(ROUNDING)}; TestFloat's "
                        f"{'|'.join(ROUNDING_ALIASES)} are accepted as aliases"
                        + (f" (default {default})" if default else ""))


def add_ftz(p, help="fast mode: flush subnormal inputs and results to zero"):
    p.add_argument("--ftz", action="store_true", help=help)


def add_format(p, default="binary32", help="number format"):
    shown = default or "binary32"
    p.add_argument("--format", choices=list(isa.FORMATS), default=default,
                   help=f"{help}: {' or '.join(isa.FORMATS)} (default {shown})")


def add_depths(p, note=""):
    for opt, value, what in (("--ucode-depth", isa.DEFAULT_UCODE_DEPTH, "microcode words"),
                             ("--dmem-depth", isa.DEFAULT_DMEM_DEPTH, "data-memory words")):
        p.add_argument(opt, type=depth, default=value, metavar="N",
                       help=f"{what}, {DEPTH_RULE} (default {value}){note}")


def add_cycle_limit(p):
    p.add_argument("--cycle-limit", type=cycle_limit, default=0, metavar="N",
                   help=f"the CYCLE_LIMIT CSR: stop after N cycles (0 = no limit; at most 2**{CYCLE_LIMIT_BITS}"
                        " - 1); without it a run that does not halt within 10 million cycles is an error")


def add_robot(p):
    p.add_argument("--robot", required=True, metavar="NAME|FILE.toml",
                   help="a built-in robot (see 'microasm robots') or a robot description file")


def add_output(p, metavar, help, required=True):
    p.add_argument("-o", "--output", required=required, metavar=metavar,
                   help=help + " (its folder must exist)")


def add_json(p, help="print one JSON object instead of text"):
    p.add_argument("--json", action="store_true", help=help)


def add_vcd(p):
    p.add_argument("--vcd", metavar="PATH", nargs="?", const="", default=None,
                   help="write a waveform and a GTKWave save file (.gtkw) beside it (amaranth and verilator "
                        "engines; without PATH: sim_out/FILE_ENGINE.vcd, creating sim_out/)")
