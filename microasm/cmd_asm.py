"""``microasm asm``, ``microasm disasm`` and ``microasm run``."""

import json
import os
import struct
import sys
import tempfile
from pathlib import Path

from rtl import isa

from . import options
from .assembler import assemble_file
from .disasm import disassemble, disassemble_word
from .engines import run_image
from .errors import UsageError
from .image import Image, read_hex_words


def register(sub):
    p = sub.add_parser("asm", help="assemble a .uasm program",
                       description="Assemble FILE.uasm. Writes IMAGE.hex (microcode, $readmemh), IMAGE.data.hex "
                                   "(initial data memory), a bundle IMAGE.json and a listing IMAGE.lst beside it "
                                   "(IMAGE is the output name without its .hex: saxpy.v2.hex, saxpy.v2.json, ...) "
                                   "unless told otherwise. Output folders must exist. Nothing is written when "
                                   "there are errors (exit status 2).")
    p.add_argument("file", metavar="FILE.uasm", help="the assembly source")
    options.add_output(p, "IMAGE.hex", "microcode hex file (default: FILE.hex)", required=False)
    p.add_argument("--bundle", metavar="PATH", help="bundle path (default: IMAGE.json)")
    p.add_argument("--listing", metavar="PATH", help="listing path (default: IMAGE.lst)")
    p.add_argument("--data-hex", metavar="PATH", help="data-memory hex path (default: IMAGE.data.hex)")
    p.add_argument("--no-extra", action="store_true", help="write only IMAGE.hex")
    _common_build(p)
    p.set_defaults(handler=cmd_asm)

    p = sub.add_parser("disasm", help="disassemble a microcode image",
                       description="Print the assembly of IMAGE (a .hex microcode file or a .json bundle) on "
                                   "standard output; it assembles back to the identical image.")
    p.add_argument("file", metavar="IMAGE", help="a .hex microcode file or a .json bundle")
    options.add_format(p, default=None, help="number format of a .hex image (bundles record theirs)")
    p.set_defaults(handler=cmd_disasm)

    p = sub.add_parser("run", help="run a program to halt",
                       description="Run FILE (.uasm source, .json bundle or .hex microcode) on an engine and print "
                                   "cycles to halt, halt reason, IEEE flags and the requested symbols and memory. "
                                   "A .hex image's data memory comes from the IMAGE.data.hex beside it (or "
                                   "--data-hex). " + options.EXIT_STATUS_HELP + ".")
    p.add_argument("file", metavar="FILE", help="a .uasm source, a .json bundle or a .hex microcode file")
    options.add_engine(p, options.PROGRAM_ENGINES, "iss")
    options.add_json(p, "print one JSON object (has a 'cycles' field)")
    p.add_argument("--sym", action="append", default=[], metavar="NAME", help="print a data symbol (repeatable)")
    p.add_argument("--mem", action="append", default=[], metavar="START:LEN",
                   help="print a data-memory range (repeatable)")
    p.add_argument("--regs", action="store_true", help="print the f- and address registers")
    p.add_argument("--set", action="append", default=[], metavar="NAME=V1,V2,...",
                   help="write float values into a data symbol before the run (repeatable)")
    p.add_argument("--data-hex", metavar="PATH",
                   help="initial data memory of a .hex image (default: IMAGE.data.hex beside it, if present)")
    options.add_rounding(p)
    options.add_ftz(p)
    options.add_cycle_limit(p)
    options.add_vcd(p)
    _common_build(p)
    p.set_defaults(handler=cmd_run)


def _common_build(p):
    options.add_format(p, default=None, help="number format of a .uasm source or .hex image (bundles record "
                                             "theirs)")
    options.add_depths(p, note="; for .uasm and .hex files (bundles record theirs)")


def _assemble(path, args):
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"cannot read {path}: it is a directory")
    if not p.is_file():
        raise UsageError(f"cannot read {path}: no such file")
    try:
        image = assemble_file(p, fmt=args.format, ucode_depth=args.ucode_depth, dmem_depth=args.dmem_depth)
    except OSError as e:
        raise UsageError(f"cannot read {path}: {e.strerror}") from None
    for w in image.warnings:
        print(w.render(), file=sys.stderr)
    return image


def listing(image) -> str:
    lines = [f"; RAP listing: {image.format}, {len(image.ucode)} microinstructions, {len(image.data)} data words"]
    infos = getattr(image, "infos", {})
    for addr, w in enumerate(image.ucode):
        info = infos.get(addr)
        if info:
            src = f"{info.line.file}:{info.line.lineno}: {info.line.text.strip()}"
        else:
            src = disassemble_word(w, image.fmt, pc=addr)
        lines.append(f"{addr:04x}  {w:0{isa.HEX_DIGITS}x}  {src}")
    if image.data:
        lines.append("; data memory")
        digits = image.fmt.width // 4
        by_addr = {s.address: s.name for s in image.symbols.values() if s.section == "data"}
        for a, v in enumerate(image.data):
            lab = f"  {by_addr[a]}:" if a in by_addr else ""
            lines.append(f"{a:04x}  {v:0{digits}x}  {_fmt_float(v, image.fmt)}{lab}")
    lines.append("; symbols")
    for s in sorted(image.symbols.values(), key=lambda s: (s.section, s.address, s.name)):
        lines.append(f";   {s.name:<20} {s.section:<5} {s.address:#06x} size {s.size}")
    return "\n".join(lines) + "\n"


_UMASK = os.umask(0)
os.umask(_UMASK)


def _write_all(files):
    """Write every (path, text) or nothing: temporary files first, then renames."""
    tmps = []
    try:
        for path, _ in files:
            options.output_path(path)
        for path, text in files:
            path = Path(path)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
            tmps.append((tmp, path))
            with os.fdopen(fd, "w") as f:
                f.write(text)
            os.chmod(tmp, 0o666 & ~_UMASK)      # mkstemp makes 0600 files; outputs get the usual mode
        for tmp, path in tmps:
            os.replace(tmp, path)
        tmps = []
    except OSError as e:
        raise UsageError(f"cannot write output: {e.strerror}") from None
    finally:
        for tmp, _ in tmps:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def image_stem(out):
    """IMAGE of an output name: the name without a final ``.hex`` (``saxpy.v2.hex`` -> ``saxpy.v2``)."""
    out = Path(out)
    return out.with_name(out.name[:-len(".hex")]) if out.name.endswith(".hex") and out.name != ".hex" else out


def _sibling(stem, suffix):
    return stem.with_name(stem.name + suffix)


def cmd_asm(args):
    image = _assemble(args.file, args)
    out = Path(args.output) if args.output else Path(args.file).with_suffix(".hex")
    stem = image_stem(out)
    files = [(out, image.ucode_hex())]
    if not args.no_extra:
        files.append((Path(args.data_hex) if args.data_hex else _sibling(stem, ".data.hex"), image.data_hex()))
        files.append((Path(args.bundle) if args.bundle else _sibling(stem, ".json"),
                      json.dumps(image.to_json(), indent=1) + "\n"))
        files.append((Path(args.listing) if args.listing else _sibling(stem, ".lst"), listing(image)))
    resolved = [Path(p).resolve() for p, _ in files]
    if len(set(resolved)) != len(files) or Path(args.file).resolve() in resolved:
        raise UsageError("output paths must differ from each other and from the source")
    _write_all(files)
    return 0


def _read_text(path):
    try:
        return Path(path).read_text()
    except IsADirectoryError:
        raise UsageError(f"cannot read {path}: it is a directory") from None
    except UnicodeDecodeError:
        raise UsageError(f"cannot read {path}: not a text file") from None
    except OSError as e:
        raise UsageError(f"cannot read {path}: {e.strerror}") from None


def _load_bundle(path):
    from .image import BundleError
    text = _read_text(path)
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise UsageError(f"{path}:{e.lineno}:{e.colno}: error: invalid JSON: {e.msg}") from None
    except RecursionError:
        raise UsageError(f"{path}: error: invalid JSON: nested too deeply") from None
    try:
        return Image.from_json(obj)
    except BundleError as e:
        raise UsageError(f"{path}: not a valid RAP bundle: {e}") from None


def _load_hex(p, args):
    fmt = getattr(args, "format", None) or "binary32"
    try:
        img = Image.from_ucode_hex(_read_text(p), fmt=fmt, where=str(p))
    except ValueError as e:
        raise UsageError(str(e)) from None
    if hasattr(args, "ucode_depth"):
        img.ucode_depth, img.dmem_depth = args.ucode_depth, args.dmem_depth
    if len(img.ucode) > img.ucode_depth:
        raise UsageError(f"{p}: {len(img.ucode)} words do not fit in microcode memory ({img.ucode_depth} words)")
    data = getattr(args, "data_hex", None)
    if data is None and getattr(args, "command", None) == "run":
        sibling = _sibling(image_stem(p), ".data.hex")
        if sibling.is_file():
            data = sibling
        else:
            print(f"microasm: warning: {p}: no {sibling.name} beside it, data memory starts zeroed "
                  "(give --data-hex PATH, or run the .json bundle)", file=sys.stderr)
    if data is not None:
        try:
            img.data = read_hex_words(_read_text(data), img.fmt.width, str(data), f"{fmt} data word")
        except ValueError as e:
            hint = " (a binary64 image? give --format binary64)" if "wider" in str(e) and img.fmt.width < 64 else ""
            raise UsageError(f"{e}{hint}") from None
        if len(img.data) > img.dmem_depth:
            raise UsageError(f"{data}: {len(img.data)} words do not fit in data memory ({img.dmem_depth} words)")
        if not getattr(args, "data_hex", None):
            print(f"microasm: {p}: data memory from {data}", file=sys.stderr)
    return img


def load_image(path, args):
    """A .uasm source, a .json bundle or a .hex microcode file (with its .data.hex for ``run``)."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"cannot read {path}: it is a directory")
    if not p.is_file():
        raise UsageError(f"cannot read {path}: no such file")
    if getattr(args, "data_hex", None) and p.suffix != ".hex" and getattr(args, "command", None) == "run":
        raise UsageError(f"--data-hex is for .hex images; {path} carries its own data")
    if p.suffix == ".json":
        return _load_bundle(p)
    if p.suffix == ".hex":
        return _load_hex(p, args)
    return _assemble(p, args)


def cmd_disasm(args):
    if Path(args.file).suffix not in (".hex", ".json"):
        raise UsageError(f"{args.file}: disasm reads a microcode image (.hex) or a bundle (.json)")
    image = load_image(args.file, args)
    sys.stdout.write(disassemble(image))
    return 0


def _fmt_float(bits, fmt):
    if fmt.width == 32:
        return repr(struct.unpack("<f", struct.pack("<I", bits & 0xFFFFFFFF))[0])
    return repr(struct.unpack("<d", struct.pack("<Q", bits))[0])


def _float_bits(text, fmt, what):
    from .floats import literal_to_bits
    t = text.strip()
    neg = t.startswith("-")
    body = t.lstrip("+-")
    try:
        if body.lower().startswith("0x"):
            v = int(body, 16)
            if neg or v >> fmt.width:
                raise ValueError
            return v
        return literal_to_bits(body, fmt, neg)
    except (ValueError, ZeroDivisionError):
        raise UsageError(f"{what}: not a float value: {text!r}") from None


def apply_sets(image, sets):
    for item in sets:
        name, eq, values = item.partition("=")
        if not eq:
            raise UsageError(f"--set expects NAME=V1,V2,..., not {item!r}")
        sym = image.symbols.get(name)
        if sym is None or sym.section != "data":
            raise UsageError(f"--set: no data symbol named {name!r}")
        vals = [_float_bits(v, image.fmt, f"--set {name}") for v in values.split(",")] if values else []
        if len(vals) > sym.size:
            raise UsageError(f"--set {name}: {len(vals)} values do not fit in its {sym.size} words")
        end = sym.address + len(vals)
        if len(image.data) < end:
            image.data.extend([0] * (end - len(image.data)))
        image.data[sym.address:end] = vals


def _ranges(image, args):
    out = []
    for name in args.sym:
        sym = image.symbols.get(name)
        if sym is None or sym.section != "data":
            raise UsageError(f"--sym: no data symbol named {name!r}")
        out.append((name, sym.address, sym.size))
    for spec in args.mem:
        start, colon, length = spec.partition(":")
        try:
            s, n = int(start, 0), int(length, 0) if colon else 1
        except ValueError:
            raise UsageError(f"--mem expects START:LEN, not {spec!r}") from None
        if s < 0 or n < 1 or s + n > image.dmem_depth:
            raise UsageError(f"--mem {spec}: outside data memory (0..{image.dmem_depth - 1})")
        out.append((f"mem[{s}:{s + n}]", s, n))
    return out


def flag_names(flags):
    return [f.name for f in isa.Flag if flags & f]


def cmd_run(args):
    image = load_image(args.file, args)
    if args.vcd is not None and args.engine == "iss":
        raise UsageError("--vcd needs --engine amaranth or --engine verilator")
    apply_sets(image, args.set)
    ranges = _ranges(image, args)
    vcd = None
    if args.vcd is not None:
        vcd = args.vcd or str(Path("sim_out") / (Path(args.file).stem + f"_{args.engine}.vcd"))
        if not Path(vcd).parent.exists():
            if Path(vcd).parent == Path("sim_out"):
                Path("sim_out").mkdir()
            else:
                raise UsageError(f"cannot write {vcd}: directory {Path(vcd).parent} does not exist")
    res = run_image(image, args.engine, rounding=options.ROUNDING[args.rounding], ftz=args.ftz,
                    cycle_limit=args.cycle_limit, vcd=vcd)
    if args.json:
        print(json.dumps(_run_json(args, image, res, ranges, vcd), indent=1))
    else:
        _print_run(args, image, res, ranges, vcd)
    return _halt_status(res)


def _halt_status(res):
    """EXIT_OK for a HALT; for any other halt reason say so on stderr and return EXIT_FAULT."""
    if res.halt_reason == isa.HaltReason.HALT:
        return options.EXIT_OK
    sys.stdout.flush()
    print(f"microasm: the program stopped with {res.halt_reason.name} at pc {res.halt_pc}, not at a HALT "
          f"(exit status {options.EXIT_FAULT})", file=sys.stderr)
    return options.EXIT_FAULT


def _run_json(args, image, res, ranges, vcd):
    fmt = image.fmt
    digits = fmt.width // 4
    obj = {
        "engine": args.engine, "format": fmt.name, "cycles": res.cycles,
        "halt_reason": res.halt_reason.name, "halt_pc": res.halt_pc,
        "flags": res.flags, "flag_names": flag_names(res.flags),
        "memory": {name: {"address": a, "bits": [f"{v:0{digits}x}" for v in res.dmem[a:a + n]],
                          "values": [_json_float(v, fmt) for v in res.dmem[a:a + n]]}
                   for name, a, n in ranges},
    }
    if args.regs:
        obj["fregs"] = [f"{v:0{digits}x}" for v in res.fregs]
        obj["aregs"] = list(res.aregs)
    if vcd:
        obj["vcd"] = vcd
    return obj


def _print_run(args, image, res, ranges, vcd):
    fmt = image.fmt
    digits = fmt.width // 4
    print(f"engine:      {args.engine}")
    print(f"cycles:      {res.cycles}")
    print(f"halt:        {res.halt_reason.name} at {res.halt_pc}")
    print(f"flags:       {res.flags:#04x} {' '.join(flag_names(res.flags)) or '-'}")
    for name, a, n in ranges:
        vals = res.dmem[a:a + n]
        print(f"{name} @ {a}:")
        for k, v in enumerate(vals):
            print(f"  [{k}] {v:0{digits}x}  {_fmt_float(v, fmt)}")
    if args.regs:
        for r in range(isa.NUM_FREGS):
            print(f"  f{r:<3} {res.fregs[r]:0{digits}x}  {_fmt_float(res.fregs[r], fmt)}")
        print("  " + " ".join(f"ar{k}={v}" for k, v in enumerate(res.aregs)))
    if vcd:
        print(f"waveform:    {vcd}")


def _json_float(bits, fmt):
    import math
    x = float(_fmt_float(bits, fmt))
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x

