"""An assembled RAP program: microcode, initial data memory and symbols, and its file forms.

Files:
- ``IMAGE.hex``: microcode for ``$readmemh``, one word per line, ``isa.HEX_DIGITS`` hex digits.
- ``IMAGE.data.hex``: initial data memory for ``$readmemh``, one format-width word per line.
- bundle ``IMAGE.json``: everything (format, depths, microcode, data, symbols, source map).

Every form is validated when it is read (:func:`Image.from_json` raises :class:`BundleError`,
:func:`read_hex_words` ``ValueError``, one line each): words wider than their field, memories
that overflow, an entry point outside microcode memory, depths that are not powers of two and
malformed fields are refused, never truncated or passed on to an engine.
"""

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from rtl import isa

BUNDLE_VERSION = 1


@dataclass(frozen=True)
class Symbol:
    name: str
    section: str      # "text" (microcode address) or "data" (data-memory address) or "const"
    address: int      # address, or the value of a constant
    size: int = 1     # words (data arrays), 1 otherwise


@dataclass
class Image:
    format: str = "binary32"
    ucode: list = field(default_factory=list)        # int words, index = microcode address
    data: list = field(default_factory=list)         # int bit patterns, index = data address
    symbols: dict = field(default_factory=dict)      # name -> Symbol
    ucode_depth: int = isa.DEFAULT_UCODE_DEPTH
    dmem_depth: int = isa.DEFAULT_DMEM_DEPTH
    source_map: dict = field(default_factory=dict)   # microcode address -> "file:line"
    entry: int = 0

    @property
    def fmt(self):
        return isa.FORMATS[self.format]

    def symbol(self, name):
        return self.symbols[name]

    # -- hex files ---------------------------------------------------------------------------
    def ucode_hex(self) -> str:
        return "".join(f"{w:0{isa.HEX_DIGITS}x}\n" for w in self.ucode)

    def data_hex(self) -> str:
        digits = self.fmt.width // 4
        return "".join(f"{w:0{digits}x}\n" for w in self.data)

    # -- bundle ------------------------------------------------------------------------------
    def to_json(self) -> dict:
        return {
            "rap_bundle": BUNDLE_VERSION,
            "format": self.format,
            "word_bits": isa.WORD_BITS,
            "ucode_depth": self.ucode_depth,
            "dmem_depth": self.dmem_depth,
            "entry": self.entry,
            "ucode": [f"{w:0{isa.HEX_DIGITS}x}" for w in self.ucode],
            "data": [f"{w:0{self.fmt.width // 4}x}" for w in self.data],
            "symbols": {s.name: {"section": s.section, "address": s.address, "size": s.size}
                        for s in self.symbols.values()},
            "source_map": {str(k): v for k, v in sorted(self.source_map.items())},
        }

    @classmethod
    def from_json(cls, obj) -> "Image":
        """The image of a bundle object; :class:`BundleError` (one line) for anything malformed."""
        return _image_from_bundle(cls, obj)

    def write_bundle(self, path):
        Path(path).write_text(json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def read_bundle(cls, path) -> "Image":
        return cls.from_json(json.loads(Path(path).read_text()))

    @classmethod
    def from_ucode_hex(cls, text: str, fmt="binary32", where="<hex>") -> "Image":
        """An image of the microcode words of a ``$readmemh`` file (``ValueError``: one line)."""
        return cls(format=fmt, ucode=read_hex_words(text, isa.WORD_BITS, where, "microinstruction"))


# --------------------------------------------------------------------------------------------
# Validation: every file form is checked before it becomes an Image, so every engine sees the same
# well-formed program and a malformed file is one line, never a traceback or a silent truncation.
# --------------------------------------------------------------------------------------------

DEPTH_RULE = "a power of two from 2 to 65536"
_HEX_WORD = re.compile(r"[0-9A-Fa-f]+")
SECTIONS = ("text", "data", "const")


class BundleError(ValueError):
    """A malformed bundle (one-line message naming the field)."""


def depth_problem(value):
    """None for a valid memory depth, else the one message every command prints."""
    if not isinstance(value, int) or isinstance(value, bool):
        return f"memory depth must be an integer, {DEPTH_RULE}, not {value!r}"
    if not 2 <= value <= 65536 or value & (value - 1):
        return f"memory depth must be {DEPTH_RULE}, not {value}"
    return None


def read_hex_words(text, bits, where, what="word"):
    """The words of a ``$readmemh`` file (one hex word a line, ``//`` comments), each at most
    ``bits`` wide; ``ValueError`` ``where:line: ...`` otherwise."""
    words = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("//")[0].strip()
        if not line:
            continue
        if line.startswith("@"):
            raise ValueError(f"{where}:{n}: address records ('@') are not supported")
        if not _HEX_WORD.fullmatch(line):
            raise ValueError(f"{where}:{n}: not a hex word: {line[:40]!r}")
        w = int(line, 16)
        if w >> bits:
            raise ValueError(f"{where}:{n}: {what} {line[:48]} is wider than {bits} bits")
        words.append(w)
    return words


def _int(value, what):
    if not isinstance(value, int) or isinstance(value, bool):
        raise BundleError(f"{what}: expected an integer, not {_show(value)}")
    return value


def _show(value):
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _field(obj, key, kind):
    if key not in obj:
        raise BundleError(f"missing field '{key}'")
    value = obj[key]
    if not isinstance(value, kind):
        raise BundleError(f"{key}: expected a JSON {_KIND_NAME[kind]}, not {_show(value)}")
    return value


_KIND_NAME = {list: "array", dict: "object", str: "string"}
_JSON_NAME = {list: "an array", str: "a string", int: "a number", float: "a number", bool: "a boolean",
              type(None): "null"}


def _words(items, bits, key, depth, memory):
    if len(items) > depth:
        raise BundleError(f"{key}: {len(items)} words do not fit in {memory} ({depth} words)")
    out = []
    for k, item in enumerate(items):
        if not isinstance(item, str) or not _HEX_WORD.fullmatch(item):
            raise BundleError(f"{key}[{k}]: expected a hex string, not {_show(item)}")
        w = int(item, 16)
        if w >> bits:
            raise BundleError(f"{key}[{k}]: word {_show(item)} is wider than {bits} bits")
        out.append(w)
    return out


def _symbols(obj, ucode_depth, dmem_depth):
    out = {}
    for name, s in _field(obj, "symbols", dict).items():
        where = f"symbols.{name}"
        if not isinstance(s, dict):
            raise BundleError(f"{where}: expected a JSON object, not {_show(s)}")
        section = s.get("section")
        if section not in SECTIONS:
            raise BundleError(f"{where}: section must be one of {', '.join(SECTIONS)}, not {_show(section)}")
        address = _int(s.get("address"), f"{where}.address")
        size = _int(s.get("size", 1), f"{where}.size")
        if size < 0:
            raise BundleError(f"{where}.size: must not be negative, not {size}")
        if section == "data" and not (0 <= address and address + size <= dmem_depth):
            raise BundleError(f"{where}: words {address}..{address + size - 1} are outside data memory "
                              f"(0..{dmem_depth - 1})")
        if section == "text" and not 0 <= address <= ucode_depth:
            raise BundleError(f"{where}: address {address} is outside microcode memory (0..{ucode_depth - 1})")
        out[name] = Symbol(name, section, address, size)
    return out


def _source_map(obj):
    raw = obj.get("source_map", {})
    if not isinstance(raw, dict):
        raise BundleError(f"source_map: expected a JSON object, not {_show(raw)}")
    out = {}
    for k, v in raw.items():
        if not k.isdigit() or not isinstance(v, str):
            raise BundleError(f"source_map: expected address -> \"file:line\", not {_show(k)}: {_show(v)}")
        out[int(k)] = v
    return out


def _image_from_bundle(cls, obj):
    if not isinstance(obj, dict):
        raise BundleError(f"expected a JSON object, found {_JSON_NAME.get(type(obj), 'a value')}")
    if obj.get("rap_bundle") != BUNDLE_VERSION:
        raise BundleError("not a RAP bundle (missing or unknown 'rap_bundle' version)")
    if obj.get("word_bits") != isa.WORD_BITS:
        raise BundleError(f"bundle was built for {_show(obj.get('word_bits'))}-bit microinstructions, "
                          f"this ISA has {isa.WORD_BITS}")
    fmt = obj.get("format")
    if not isinstance(fmt, str) or fmt not in isa.FORMATS:
        raise BundleError(f"format: unknown number format {_show(fmt)} (expected {' or '.join(isa.FORMATS)})")
    depths = {}
    for key in ("ucode_depth", "dmem_depth"):
        if key not in obj:
            raise BundleError(f"missing field '{key}'")
        problem = depth_problem(obj[key])
        if problem:
            raise BundleError(f"{key}: {problem}")
        depths[key] = obj[key]
    ud, dd = depths["ucode_depth"], depths["dmem_depth"]
    ucode = _words(_field(obj, "ucode", list), isa.WORD_BITS, "ucode", ud, "microcode memory")
    data = _words(_field(obj, "data", list), isa.FORMATS[fmt].width, "data", dd, "data memory")
    entry = _int(obj.get("entry", 0), "entry")
    if not 0 <= entry < ud:
        raise BundleError(f"entry: {entry} is outside microcode memory (0..{ud - 1})")
    return cls(format=fmt, ucode=ucode, data=data, symbols=_symbols(obj, ud, dd), ucode_depth=ud,
               dmem_depth=dd, source_map=_source_map(obj), entry=entry)
