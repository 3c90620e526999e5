"""A assembled RAP program: microcode, initial data memory and symbols, and its file forms.

Files:
- ``IMAGE.hex``: microcode for ``$readmemh``, one word per line, ``isa.HEX_DIGITS`` hex digits.
- ``IMAGE.data.hex``: initial data memory for ``$readmemh``, one format-width word per line.
- bundle ``IMAGE.json``: everything (format, depths, microcode, data, symbols, source map).
"""

import json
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
    def from_json(cls, obj: dict) -> "Image":
        if obj.get("rap_bundle") != BUNDLE_VERSION:
            raise ValueError("not a RAP bundle (missing or unknown 'rap_bundle' version)")
        if obj.get("word_bits") != isa.WORD_BITS:
            raise ValueError(f"bundle was built for {obj.get('word_bits')}-bit microinstructions, "
                             f"this ISA has {isa.WORD_BITS}")
        return cls(
            format=obj["format"],
            ucode=[int(w, 16) for w in obj["ucode"]],
            data=[int(w, 16) for w in obj["data"]],
            symbols={n: Symbol(n, s["section"], s["address"], s["size"]) for n, s in obj["symbols"].items()},
            ucode_depth=obj["ucode_depth"],
            dmem_depth=obj["dmem_depth"],
            source_map={int(k): v for k, v in obj.get("source_map", {}).items()},
            entry=obj.get("entry", 0),
        )

    def write_bundle(self, path):
        Path(path).write_text(json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def read_bundle(cls, path) -> "Image":
        return cls.from_json(json.loads(Path(path).read_text()))

    @classmethod
    def from_ucode_hex(cls, text: str, fmt="binary32", where="<hex>") -> "Image":
        words = []
        for n, line in enumerate(text.splitlines(), 1):
            line = line.split("//")[0].strip()
            if not line:
                continue
            if line.startswith("@"):
                raise ValueError(f"{where}:{n}: address records ('@') are not supported")
            try:
                w = int(line, 16)
            except ValueError:
                raise ValueError(f"{where}:{n}: not a hex word: {line[:40]!r}") from None
            if w >> isa.WORD_BITS:
                raise ValueError(f"{where}:{n}: word wider than {isa.WORD_BITS} bits")
            words.append(w)
        return cls(format=fmt, ucode=words)
