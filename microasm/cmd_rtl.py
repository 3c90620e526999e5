"""``microasm export-verilog``: write the synthesizable RAP top level as Verilog."""

import sys

from . import options
from .errors import UsageError

__all__ = ["register"]


def register(subparsers):
    p = subparsers.add_parser("export-verilog", help="write the RAP top level as Verilog",
                              description="Write the synthesizable RAP top level (module 'rap': the host bus "
                                          "of docs/architecture.md plus clk and rst) as Verilog.")
    options.add_format(p)
    options.add_depths(p)
    p.add_argument("--name", default="rap", help="top module name, a Verilog identifier (default rap)")
    options.add_output(p, "FILE.v", "output file ('-' for standard output)")
    p.set_defaults(handler=_export)


def _export(args):
    import rtl.sim.verilator as sim_verilator

    from .engines import verilog_text
    if not args.name.isidentifier():
        raise UsageError(f"--name must be a Verilog identifier, not {args.name!r}")
    out = None if args.output == "-" else options.output_path(args.output)
    if args.name == "rap":      # the conversion is cached by the hash of the RTL sources
        text = verilog_text(args.format, args.ucode_depth, args.dmem_depth)
    else:
        from rtl.core import RAP
        text = sim_verilator.to_verilog(RAP(args.format, ucode_depth=args.ucode_depth,
                                            dmem_depth=args.dmem_depth), name=args.name)
    if out is None:
        sys.stdout.write(text)
        return 0
    try:
        out.write_text(text)
    except OSError as exc:
        raise UsageError(f"cannot write {args.output}: {exc.strerror or exc}") from None
    return 0
