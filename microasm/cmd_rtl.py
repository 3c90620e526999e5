"""``microasm export-verilog``: write the synthesizable RAP top level as Verilog."""

from pathlib import Path

from rtl import isa

__all__ = ["register"]


def register(subparsers):
    p = subparsers.add_parser("export-verilog", help="write the RAP top level as Verilog",
                              description="Write the synthesizable RAP top level (module 'rap': the host bus "
                                          "of docs/architecture.md plus clk and rst) as Verilog.")
    p.add_argument("--format", default="binary32", choices=sorted(isa.FORMATS), help="number format (binary32)")
    p.add_argument("--ucode-depth", type=_depth, default=isa.DEFAULT_UCODE_DEPTH, metavar="N",
                   help=f"microcode words, a power of two (default {isa.DEFAULT_UCODE_DEPTH})")
    p.add_argument("--dmem-depth", type=_depth, default=isa.DEFAULT_DMEM_DEPTH, metavar="N",
                   help=f"data-memory words, a power of two (default {isa.DEFAULT_DMEM_DEPTH})")
    p.add_argument("--name", default="rap", help="top module name (default rap)")
    p.add_argument("-o", "--output", required=True, help="output file ('-' for standard output)")
    p.set_defaults(handler=_export)


def _depth(text):
    import argparse
    try:
        value = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 2 <= value <= 65536 or value & (value - 1):
        raise argparse.ArgumentTypeError(f"must be a power of two from 2 to 65536, not {value}")
    return value


def _export(args):
    import rtl.sim.verilator as sim_verilator

    from .engines import verilog_text
    from .errors import UsageError
    if not args.name.isidentifier():
        raise UsageError(f"--name must be a Verilog identifier, not {args.name!r}")
    out = Path(args.output)
    if args.output != "-" and any(p.exists() and not p.is_dir() for p in out.parents):
        raise UsageError(f"cannot write {args.output}: a parent is not a directory")
    if args.name == "rap":      # the conversion is cached by the hash of the RTL sources
        text = verilog_text(args.format, args.ucode_depth, args.dmem_depth)
    else:
        from rtl.core import RAP
        text = sim_verilator.to_verilog(RAP(args.format, ucode_depth=args.ucode_depth,
                                            dmem_depth=args.dmem_depth), name=args.name)
    if args.output == "-":
        import sys
        sys.stdout.write(text)
        return 0
    try:
        if out.parent and not out.parent.exists():
            out.parent.mkdir(parents=True)
        out.write_text(text)
    except OSError as exc:
        raise UsageError(f"cannot write {args.output}: {exc.strerror or exc}") from None
    return 0
