"""The ``microasm`` command line.

Every sub-command lives in its own module, listed in ``COMMAND_MODULES``; each module has a
``register(subparsers)`` function that adds its parser(s) and sets ``handler=fn`` where
``fn(args) -> int`` is the exit status.  Misuse raises :class:`UsageError` (one line, status 2),
source errors raise :class:`SourceError` (``file:line:col: error:`` diagnostics, status 2).
"""

import argparse
import importlib
import sys

from .errors import SourceError, UsageError

COMMAND_MODULES = (
    "microasm.cmd_asm",          # asm, disasm, run
    "microasm.vectors",          # vectors
    "microasm.kernels.cli",      # robots, compile, eval, report
    "microasm.cmd_rtl",          # export-verilog
    "microasm.cmd_synth",        # synth
    "microasm.cmd_build",        # build
)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def build_parser():
    parser = _Parser(prog="microasm", description="RAP microassembler, simulators and kernel compiler")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:   # a command module that has not landed yet
            if not (name == exc.name or name.startswith(exc.name + ".")):
                raise
            continue
        module.register(sub)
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
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
