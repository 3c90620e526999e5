"""The ``microasm`` command line.

Every sub-command lives in its own module, listed in ``COMMAND_MODULES``; each module has a
``register(subparsers)`` function that adds its parser(s) and sets ``handler=fn`` where
``fn(args) -> int`` is the exit status.  Misuse raises :class:`UsageError` (one line, status 2),
source errors raise :class:`SourceError` (``file:line:col: error:`` diagnostics, status 2), an
engine that breaks down raises :class:`EngineError` (one line, status 1); the statuses are listed
in :mod:`microasm.options`.
"""

import argparse
import importlib
import sys

from .engines import EngineError
from .errors import SourceError, UsageError

COMMAND_MODULES = (
    "microasm.cmd_asm",          # asm, disasm, run
    "microasm.vectors",          # vectors
    "microasm.kernels.cli",      # robots, compile, eval, report
    "microasm.cmd_rtl",          # export-verilog
    "microasm.cmd_loop",         # loop
    "microasm.cmd_synth",        # synth
    "microasm.cmd_build",        # build
)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def build_parser():
    from .options import EXIT_STATUS_HELP
    parser = _Parser(prog="microasm", description="RAP microassembler, simulators and kernel compiler",
                     epilog=EXIT_STATUS_HELP + ". 'microasm COMMAND --help' describes each command.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:      # every module is part of the project: a missing one is an error
        importlib.import_module(name).register(sub)
    return parser


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "handler", None):
            raise UsageError("no command given (try 'microasm --help')")
        return args.handler(args) or 0
    except UsageError as exc:
        print(f"microasm: error: {exc}", file=sys.stderr)
        return 2
    except SourceError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except EngineError as exc:         # the engine broke down (not the program's fault): one line
        detail = " ".join(str(exc).split())
        print(f"microasm: error: engine failure: {detail[-400:]}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
