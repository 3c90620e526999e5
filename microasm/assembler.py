"""The RAP microassembler: ``.uasm`` text to an :class:`~microasm.image.Image`.

Language summary (full reference in ``docs/assembly.md``)::

    ; comment (also //)
    .format binary32            ; or binary64; before any data
    .include "lib.uasm"         ; path relative to the including file
    .equ N, 64                  ; integer constant (expressions: + - * / % << >> & ^ ~ ( ))
    .reg acc, f10               ; register alias (f- or address register)
    .data                       ; data-memory section
    vec:    .float 1.0, -2.5e-3, inf, 0x3f800000   ; decimal, or a hex bit pattern
            .word -1, 7                            ; integers (two's complement, format width)
    buf:    .space N                               ; N zero words
    .text                       ; microcode section (the default)
    .entry start                ; first microinstruction (default: address 0)
    start:  ldi ar1, vec | stride ar1, 1
            ld f1, [ar1]+ | add f3, f1, f2 | mul.rtz f4, f1, f1 | loop N, end
    end:    st f3, [buf + li] | br nz, start
            halt

One line is one microinstruction; its slot operations are separated by ``|``.
"""

from dataclasses import dataclass, field
from pathlib import Path

from rtl import isa
from rtl.isa import AddrMode, MemOp

from .checker import check_program
from .errors import Diagnostic, SourceError
from .floats import literal_to_bits
from .image import Image, Symbol
from .lexer import LexError, Token, tokenize
from .syntax import ALU_MNEMONICS, COND_NAMES, MEM_MNEMONICS, RM_SUFFIX, SEQ_MNEMONICS

__all__ = ["assemble_text", "assemble_file", "Assembler", "InstrInfo"]

MAX_ERRORS = 50
MAX_INCLUDE_DEPTH = 16


@dataclass
class SrcLine:
    file: str
    lineno: int
    text: str


@dataclass
class InstrInfo:
    """Where a microinstruction came from, for diagnostics: the line and the column of each field."""
    line: SrcLine
    cols: dict = field(default_factory=dict)      # field name -> column
    slot_cols: dict = field(default_factory=dict)  # slot name -> column of its mnemonic
    col: int = 1


class _Abort(Exception):
    pass


class _Err(Exception):
    def __init__(self, col, text):
        super().__init__(text)
        self.col = col
        self.text = text


class Assembler:
    def __init__(self, fmt=None, ucode_depth=isa.DEFAULT_UCODE_DEPTH, dmem_depth=isa.DEFAULT_DMEM_DEPTH,
                 check=True):
        """``check=False`` skips the static timing checker (encoding and range checks remain):
        for hardware tests that deliberately break the exposed-pipeline rules."""
        self.check = check
        self.cli_format = fmt
        self.ucode_depth = ucode_depth
        self.dmem_depth = dmem_depth
        self.diags = []
        self.warnings = []

    # -- diagnostics ------------------------------------------------------------------------------
    def error(self, line: SrcLine, col, text):
        self.diags.append(Diagnostic(line.file, line.lineno, col, "error", text, line.text))
        if len(self.diags) >= MAX_ERRORS:
            raise _Abort()

    def warning(self, line: SrcLine, col, text):
        self.warnings.append(Diagnostic(line.file, line.lineno, col, "warning", text, line.text))

    # -- reading sources, expanding includes -------------------------------------------------------
    def _read(self, text, filename, base_dir, stack, out):
        for n, raw in enumerate(text.splitlines(), 1):
            line = SrcLine(filename, n, raw)
            stripped = raw.strip()
            if stripped.lower().startswith(".include"):
                try:
                    toks = tokenize(raw)
                except LexError as e:
                    self.error(line, e.col, e.text)
                    continue
                if len(toks) != 3 or toks[1].kind != "string":
                    self.error(line, toks[0].col, '.include expects one quoted file name: .include "file.uasm"')
                    continue
                target = (base_dir / toks[1].value)
                key = str(target.resolve())
                if key in stack:
                    self.error(line, toks[1].col, f"recursive include of {toks[1].value}")
                    continue
                if len(stack) >= MAX_INCLUDE_DEPTH:
                    self.error(line, toks[1].col, "includes nested too deeply")
                    continue
                try:
                    sub = target.read_text()
                except (OSError, UnicodeDecodeError) as e:
                    reason = e.strerror if isinstance(e, OSError) and e.strerror else "not readable text"
                    self.error(line, toks[1].col, f"cannot include {toks[1].value}: {reason}")
                    continue
                self._read(sub, str(target), target.parent, stack | {key}, out)
            else:
                out.append(line)

    # -- entry points ---------------------------------------------------------------------------------
    def assemble_file(self, path) -> Image:
        path = Path(path)
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            raise SourceError([Diagnostic(str(path), 1, 1, "error", "file is not UTF-8 text")]) from None
        return self.assemble_text(text, str(path), path.parent)

    def assemble_text(self, text, filename="<string>", base_dir=None) -> Image:
        base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
        lines = []
        try:
            self._read(text, filename, base_dir, frozenset(), lines)
            image = self._assemble(lines)
        except _Abort:
            image = None
        if self.diags:
            raise SourceError(list(self.diags))
        image.warnings = list(self.warnings)
        return image

    # -- the two passes ---------------------------------------------------------------------------------
    def _assemble(self, lines):
        self.fmt_name = None
        self.symbols = {}          # name -> Symbol
        self.sym_line = {}         # name -> (SrcLine, col)
        self.regs = {}             # alias -> ("f"|"a", n)
        self.overflowed = set()    # sections whose memory overflowed (reported once)
        parsed = []                # (line, tokens)
        for line in lines:
            try:
                toks = tokenize(line.text)
            except LexError as e:
                self.error(line, e.col, e.text)
                continue
            if len(toks) > 1:
                parsed.append((line, toks))
        # pass 1: labels, constants, section layout
        section = "text"
        loc = {"text": 0, "data": 0}
        used = {"text": {}, "data": {}}   # address -> line (overlap detection)
        items = []                 # (kind, line, toks, section, address)
        entry = None
        data_labels = []           # (name, address) in order
        for line, toks in parsed:
            i = 0
            while len(toks) > i + 1 and toks[i].kind == "ident" and toks[i + 1].text == ":" \
                    and not toks[i].text.startswith("."):
                self._define(toks[i].text, section, loc[section], line, toks[i].col)
                if section == "data":
                    data_labels.append((toks[i].text, loc[section]))
                i += 2
            rest = toks[i:]
            if rest[0].kind == "eol":
                continue
            head = rest[0]
            try:
                if head.kind == "ident" and head.text.startswith("."):
                    d = head.text.lower()
                    if d == ".format":
                        self._directive_format(line, rest, items)
                    elif d == ".equ":
                        name, value = self._parse_equ(line, rest)
                        self._define(name, "const", value, line, rest[1].col)
                    elif d == ".reg":
                        self._parse_reg(line, rest)
                    elif d in (".text", ".data"):
                        self._expect_end(rest, 1)
                        section = d[1:]
                    elif d == ".org":
                        value, j = self._expr(rest, 1, pass1=True)
                        self._expect_end(rest, j)
                        limit = self.ucode_depth if section == "text" else self.dmem_depth
                        if not 0 <= value < limit:
                            raise _Err(rest[1].col, f".org address {value} is outside the {section} memory "
                                       f"(0..{limit - 1})")
                        loc[section] = value
                    elif d == ".entry":
                        if entry is not None:
                            raise _Err(head.col, "duplicate .entry")
                        entry = (line, rest)
                    elif d in (".float", ".word", ".space"):
                        if section != "data":
                            raise _Err(head.col, f"{d} belongs in the .data section")
                        if d == ".space":
                            n, j = self._expr(rest, 1, pass1=True)
                            self._expect_end(rest, j)
                            if not 0 <= n <= self.dmem_depth:
                                raise _Err(rest[1].col, f".space size {n} is out of range")
                            count = n
                        else:
                            count = self._count_values(rest)
                        at = loc["data"]
                        loc["data"] += count
                        if self._claim(used["data"], range(at, at + count), line, head.col, "data",
                                       self.dmem_depth):
                            items.append((d, line, rest, "data", at))
                    elif d == ".raw":
                        if section != "text":
                            raise _Err(head.col, ".raw belongs in the .text section")
                        loc["text"] += 1
                        if self._claim(used["text"], [loc["text"] - 1], line, head.col, "text", self.ucode_depth):
                            items.append(("raw", line, rest, "text", loc["text"] - 1))
                    elif d == ".include":
                        raise _Err(head.col, ".include expects one quoted file name")
                    else:
                        raise _Err(head.col, f"unknown directive {head.text}")
                else:
                    if section != "text":
                        raise _Err(head.col, "microinstructions belong in the .text section")
                    loc["text"] += 1
                    if self._claim(used["text"], [loc["text"] - 1], line, head.col, "text", self.ucode_depth):
                        items.append(("instr", line, rest, "text", loc["text"] - 1))
            except _Err as e:
                self.error(line, e.col, e.text)
        if self.fmt_name is None:
            self.fmt_name = self.cli_format or "binary32"
        self.fmt = isa.FORMATS[self.fmt_name]
        # data array sizes: up to the next data label (or the end of what was placed)
        extents = sorted(set(used["data"]))
        for n, (name, addr) in enumerate(data_labels):
            nxt = data_labels[n + 1][1] if n + 1 < len(data_labels) and data_labels[n + 1][1] > addr else None
            size = 0
            a = addr
            while a in used["data"] and (nxt is None or a < nxt):
                size += 1
                a += 1
            self.symbols[name] = Symbol(name, "data", addr, max(size, 1) if extents else 1)
        # pass 2: encode
        ucode_len = max(used["text"], default=-1) + 1
        ucode = [isa.NOP_WORD] * ucode_len
        infos = {}
        data_len = max(used["data"], default=-1) + 1
        data = [0] * data_len
        for kind, line, toks, _section, addr in items:
            try:
                if kind == "instr":
                    word, info = self._instruction(line, toks, addr)
                    ucode[addr] = word
                    infos[addr] = info
                elif kind == "raw":
                    value, j = self._expr(toks, 1)
                    self._expect_end(toks, j)
                    if not 0 <= value < (1 << isa.WORD_BITS):
                        raise _Err(toks[1].col, f".raw word does not fit in {isa.WORD_BITS} bits")
                    ucode[addr] = value
                    infos[addr] = InstrInfo(line, col=toks[0].col)
                elif kind == ".float":
                    for k, v in enumerate(self._float_values(toks)):
                        data[addr + k] = v
                elif kind == ".word":
                    for k, v in enumerate(self._word_values(toks)):
                        data[addr + k] = v
            except _Err as e:
                self.error(line, e.col, e.text)
        start = 0
        if entry is not None:
            eline, etoks = entry
            try:
                _col, start, j = self._code_address(etoks, 1, "the .entry point")
                self._expect_end(etoks, j)
                if not 0 <= start < max(ucode_len, 1):
                    raise _Err(etoks[1].col, f".entry address {start} holds no microinstruction")
            except _Err as e:
                self.error(eline, e.col, e.text)
        if self.diags:
            return None
        for d in (check_program(ucode, infos, self.fmt, start, self.ucode_depth) if self.check else ()):
            (self.diags if d.severity == "error" else self.warnings).append(d)
        if self.diags:
            return None
        source_map = {a: f"{i.line.file}:{i.line.lineno}" for a, i in infos.items()}
        img = Image(format=self.fmt_name, ucode=ucode, data=data, symbols=dict(self.symbols),
                    ucode_depth=self.ucode_depth, dmem_depth=self.dmem_depth, source_map=source_map,
                    entry=start)
        img.infos = infos
        return img

    # -- pass-1 helpers -----------------------------------------------------------------------------------
    def _claim(self, used, addrs, line, col, section, limit):
        """Claim ``addrs`` of a section for ``line``; False (nothing to place) once the section has
        overflowed: that is reported once, on the first line past the end, not on every later one."""
        for addr in addrs:
            if addr >= limit:
                if section in self.overflowed:
                    return False
                self.overflowed.add(section)
                raise _Err(col, f"{section} address {addr} is beyond the {section} memory (depth {limit}); "
                           f"later lines past the end are not reported")
            if addr in used:
                other = used[addr]
                raise _Err(col, f"{section} address {addr} is already used by {other.file}:{other.lineno}")
            used[addr] = line
        return True

    def _define(self, name, section, value, line, col):
        if name in self.symbols or name in self.regs:
            other, _ = self.sym_line.get(name, (line, col))
            self.error(line, col, f"duplicate symbol '{name}' (first defined at {other.file}:{other.lineno})")
            return
        if _reg_number(name) is not None or name.lower() in ("li",):
            self.error(line, col, f"'{name}' is a register name and cannot be a symbol")
            return
        self.symbols[name] = Symbol(name, section, value)
        self.sym_line[name] = (line, col)

    def _directive_format(self, line, toks, items):
        if len(toks) != 3 or toks[1].kind != "ident" or toks[1].text not in isa.FORMATS:
            raise _Err(toks[0].col, f".format expects one of: {', '.join(isa.FORMATS)}")
        name = toks[1].text
        if self.fmt_name is not None and self.fmt_name != name:
            raise _Err(toks[1].col, f"format already set to {self.fmt_name}")
        if items:
            raise _Err(toks[0].col, ".format must come before any data or microinstruction")
        if self.cli_format is not None and self.cli_format != name:
            raise _Err(toks[1].col, f"source says {name} but {self.cli_format} was requested")
        self.fmt_name = name

    def _parse_equ(self, line, toks):
        if len(toks) < 4 or toks[1].kind != "ident" or toks[2].text not in (",", "="):
            raise _Err(toks[0].col, ".equ expects: .equ NAME, expression")
        value, j = self._expr(toks, 3, pass1=True)
        self._expect_end(toks, j)
        return toks[1].text, value

    def _parse_reg(self, line, toks):
        if len(toks) != 5 or toks[1].kind != "ident" or toks[2].text != ",":
            raise _Err(toks[0].col, ".reg expects: .reg NAME, fN (or arN)")
        name = toks[1].text
        target = self._reg(toks[3])
        if target is None:
            raise _Err(toks[3].col, f"'{toks[3].text}' is not a register")
        if name in self.symbols or name in self.regs or _reg_number(name) is not None:
            raise _Err(toks[1].col, f"'{name}' is already defined")
        self.regs[name] = target

    def _count_values(self, toks):
        n = 0
        j = 1
        while toks[j].kind != "eol":
            n += 1
            while toks[j].kind != "eol" and toks[j].text != ",":
                j += 1
            if toks[j].text == ",":
                j += 1
                if toks[j].kind == "eol":
                    raise _Err(toks[j].col, "value expected after ','")
        if n == 0:
            raise _Err(toks[0].col, f"{toks[0].text} needs at least one value")
        return n

    # -- data values ----------------------------------------------------------------------------------
    def _float_values(self, toks):
        vals = []
        j = 1
        while True:
            neg = False
            if toks[j].text in ("-", "+"):
                neg = toks[j].text == "-"
                j += 1
            t = toks[j]
            if t.kind == "float" or (t.kind == "int" and not t.text.lower().startswith(("0x", "0b"))):
                bits = literal_to_bits(t.text.replace("_", ""), self.fmt, neg)
                if (bits & ~self.fmt.sign_bit) >> self.fmt.frac_bits == (1 << self.fmt.exp_bits) - 1:
                    raise _Err(t.col, f"{'-' if neg else ''}{t.text} overflows {self.fmt.name} (it would round "
                               f"to {'-' if neg else ''}infinity; write {'-' if neg else ''}inf for that)")
                vals.append(bits)
            elif t.kind == "int":
                if neg:
                    raise _Err(t.col, "a hex bit pattern cannot be negated; set the sign bit")
                if t.value >> self.fmt.width:
                    raise _Err(t.col, f"bit pattern {t.text} is wider than {self.fmt.width} bits")
                vals.append(t.value)
            elif t.kind == "ident" and t.text.lower() in ("inf", "infinity", "nan"):
                vals.append(literal_to_bits(t.text, self.fmt, neg))
            else:
                raise _Err(t.col, "float literal expected (decimal, inf, nan, or a hex bit pattern)")
            j += 1
            if toks[j].kind == "eol":
                return vals
            if toks[j].text != ",":
                raise _Err(toks[j].col, "',' expected between values")
            j += 1

    def _word_values(self, toks):
        vals = []
        j = 1
        w = self.fmt.width
        while True:
            col = toks[j].col
            v, j = self._expr(toks, j)
            if not -(1 << (w - 1)) <= v < (1 << w):
                raise _Err(col, f"value {v} does not fit in {w} bits")
            vals.append(v & self.fmt.mask)
            if toks[j].kind == "eol":
                return vals
            if toks[j].text != ",":
                raise _Err(toks[j].col, "',' expected between values")
            j += 1

    # -- expressions ----------------------------------------------------------------------------------------
    def _expect_end(self, toks, j):
        if toks[j].kind != "eol":
            raise _Err(toks[j].col, f"unexpected '{toks[j].text}'")

    def _expr(self, toks, j, pass1=False):
        """Integer expression starting at toks[j]; returns (value, next index)."""
        self._pass1 = pass1
        return self._bin(toks, j, 0)

    _PREC = (("^",), ("&",), ("<<", ">>"), ("+", "-"), ("*", "/", "%"))

    def _bin(self, toks, j, level):
        if level == len(self._PREC):
            return self._unary(toks, j)
        value, j = self._bin(toks, j, level + 1)
        while toks[j].kind == "op" and toks[j].text in self._PREC[level]:
            op = toks[j]
            rhs, j = self._bin(toks, j + 1, level + 1)
            value = self._apply(op, value, rhs)
        return value, j

    def _apply(self, op, a, b):
        t = op.text
        if t in ("/", "%") and b == 0:
            raise _Err(op.col, "division by zero")
        if t in ("<<", ">>") and not 0 <= b < 64:
            raise _Err(op.col, f"shift count {b} out of range")
        return {"+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b,
                "/": lambda: int(a / b), "%": lambda: a - int(a / b) * b,
                "<<": lambda: a << b, ">>": lambda: a >> b, "&": lambda: a & b, "^": lambda: a ^ b}[t]()

    def _unary(self, toks, j):
        t = toks[j]
        if t.kind == "op" and t.text in ("-", "+", "~"):
            v, j = self._unary(toks, j + 1)
            return {"-": -v, "+": v, "~": ~v}[t.text], j
        if t.kind == "op" and t.text == "(":
            v, j = self._bin(toks, j + 1, 0)
            if toks[j].text != ")":
                raise _Err(toks[j].col, "')' expected")
            return v, j + 1
        if t.kind == "int":
            return t.value, j + 1
        if t.kind == "ident":
            if t.text in self.symbols:
                s = self.symbols[t.text]
                return s.address, j + 1
            if self._reg(t) is not None or t.text.lower() == "li":
                raise _Err(t.col, f"register '{t.text}' is not allowed in an expression")
            if self._pass1:
                raise _Err(t.col, f"undefined symbol '{t.text}' (constants used here must be defined earlier)")
            raise _Err(t.col, f"undefined symbol '{t.text}'")
        if t.kind == "float":
            raise _Err(t.col, "integer expected (float literals belong in .float)")
        if t.kind == "eol":
            raise _Err(t.col, "expression expected")
        raise _Err(t.col, f"unexpected '{t.text}' in expression")

    # -- registers --------------------------------------------------------------------------------------------
    def _reg(self, tok):
        if tok.kind != "ident":
            return None
        if tok.text in self.regs:
            return self.regs[tok.text]
        return _reg_number(tok.text)

    def _freg(self, toks, j, cols, fname):
        t = toks[j]
        r = self._reg(t)
        if r is None or r[0] != "f":
            raise _Err(t.col, f"f-register expected, found '{t.text or 'end of line'}'")
        if not 0 <= r[1] < isa.NUM_FREGS:
            raise _Err(t.col, f"f-register {t.text} out of range (f0..f{isa.NUM_FREGS - 1})")
        cols[fname] = t.col
        return r[1], j + 1

    def _areg(self, toks, j, cols, fname, writable=False):
        t = toks[j]
        r = self._reg(t)
        if r is None or r[0] != "a":
            raise _Err(t.col, f"address register expected, found '{t.text or 'end of line'}'")
        if not 0 <= r[1] < isa.NUM_AREGS:
            raise _Err(t.col, f"address register {t.text} out of range (ar0..ar{isa.NUM_AREGS - 1})")
        if writable and r[1] == 0:
            raise _Err(t.col, "ar0 is constant zero and cannot be written")
        cols[fname] = t.col
        return r[1], j + 1

    def _comma(self, toks, j):
        if toks[j].text != ",":
            raise _Err(toks[j].col, f"',' expected, found '{toks[j].text or 'end of line'}'")
        return j + 1

    def _imm16(self, toks, j, cols, fname, what="immediate"):
        col = toks[j].col
        v, j = self._expr(toks, j)
        if not -(1 << 15) <= v < (1 << 16):
            raise _Err(col, f"{what} {v} does not fit in 16 bits")
        cols[fname] = col
        return v & 0xFFFF, j

    # -- microinstructions ---------------------------------------------------------------------------------------
    def _instruction(self, line, toks, addr):
        """The word of one instruction line at microcode address ``addr`` (a LOOP carries its hints)."""
        fields = {}
        info = InstrInfo(line, col=toks[0].col)
        groups = [[]]
        for t in toks[:-1]:
            if t.text == "|" and t.kind == "op":
                groups.append([])
            else:
                groups[-1].append(t)
        eol = toks[-1]
        for g in groups:
            if not g:
                raise _Err(eol.col if g is groups[-1] else toks[0].col, "empty slot between '|'")
            self._slot(g + [Token("eol", "", (g[-1].col + len(g[-1].text)))], fields, info)
        fields.update(isa.loop_hints(fields, addr))
        return isa.encode(fields), info

    def _slot(self, toks, fields, info):
        head = toks[0]
        if head.kind != "ident":
            raise _Err(head.col, f"operation expected, found '{head.text}'")
        name, _, suffix = head.text.lower().partition(".")
        cols = info.cols
        if name == "nop" and not suffix:
            self._expect_end(toks, 1)
            return
        op = isa.MNEMONICS.get(name)
        if op is not None:
            self._fp_slot(op, suffix, toks, fields, info)
            return
        if suffix:
            raise _Err(head.col, f"unknown operation '{head.text}'")
        if name in MEM_MNEMONICS:
            self._claim_slot("mem", head, fields, info)
            fields["mem_op"] = MemOp.LD if name == "ld" else MemOp.ST
            fields["mem_r"], j = self._freg(toks, 1, cols, "mem_r")
            j = self._comma(toks, j)
            j = self._mem_operand(toks, j, fields, cols)
            self._expect_end(toks, j)
            return
        if name in ALU_MNEMONICS:
            self._claim_slot("alu", head, fields, info)
            aop, kinds = ALU_MNEMONICS[name]
            fields["al_op"] = aop
            j = 1
            for n, k in enumerate(kinds):
                if n:
                    j = self._comma(toks, j)
                if k == "d":
                    fields["al_d"], j = self._areg(toks, j, cols, "al_d", writable=True)
                elif k == "s":
                    fields["al_s"], j = self._areg(toks, j, cols, "al_s")
                elif k == "t":
                    t, j = self._areg(toks, j, cols, "al_imm")
                    fields["al_imm"] = t
                else:
                    fields["al_imm"], j = self._imm16(toks, j, cols, "al_imm")
            self._expect_end(toks, j)
            return
        if name in SEQ_MNEMONICS:
            self._claim_slot("seq", head, fields, info)
            sop = SEQ_MNEMONICS[name]
            fields["sq_op"] = sop
            j = 1
            if name == "br":
                t = toks[j]
                cond = COND_NAMES.get(t.text.lower()) if t.kind == "ident" else None
                if cond is None:
                    raise _Err(t.col, f"branch condition expected ({', '.join(COND_NAMES)})")
                fields["sq_cond"] = cond
                cols["sq_cond"] = t.col
                j = self._comma(toks, j + 1)
            if name in ("jmp", "br", "call"):
                fields["sq_target"], j = self._target(toks, j, cols)
            elif name == "loop":
                col = toks[j].col
                count, j = self._expr(toks, j)
                if not 1 <= count <= 0xFFFF:
                    raise _Err(col, f"loop count {count} out of range (1..65535)")
                fields["sq_count"] = count
                cols["sq_count"] = col
                j = self._comma(toks, j)
                fields["sq_target"], j = self._target(toks, j, cols)
            self._expect_end(toks, j)
            return
        raise _Err(head.col, f"unknown operation '{head.text}'")

    def _code_address(self, toks, j, what):
        """An expression naming a microcode address: a data label in it is an error."""
        col = toks[j].col
        v, k = self._expr(toks, j)
        for t in toks[j:k]:
            sym = self.symbols.get(t.text) if t.kind == "ident" else None
            if sym is not None and sym.section == "data":
                raise _Err(t.col, f"'{t.text}' is a data label (data address {sym.address}), not a microcode "
                           f"address: it cannot be {what}")
        return col, v, k

    def _target(self, toks, j, cols):
        col, v, j = self._code_address(toks, j, "a branch, call or loop target")
        if not 0 <= v < self.ucode_depth:
            raise _Err(col, f"target address {v} is outside microcode memory (0..{self.ucode_depth - 1})")
        cols["sq_target"] = col
        return v, j

    def _claim_slot(self, slot, head, fields, info):
        if slot in info.slot_cols:
            raise _Err(head.col, f"second {_SLOT_NAMES[slot]} operation in one microinstruction "
                       f"(the first is at column {info.slot_cols[slot]})")
        info.slot_cols[slot] = head.col
        info.cols[isa.SLOT_OP_FIELD[slot]] = head.col

    def _fp_slot(self, op, suffix, toks, fields, info):
        head = toks[0]
        cols = info.cols
        self._claim_slot(op.slot, head, fields, info)
        p = isa.SLOT_PREFIX[op.slot]
        if op.binary64_only and self.fmt.width != 64:
            raise _Err(head.col, f"'{op.mnemonic}' needs the binary64 build (this program is {self.fmt.name})")
        if suffix:
            if suffix not in RM_SUFFIX:
                raise _Err(head.col + len(op.mnemonic), f"unknown rounding suffix '.{suffix}' "
                           f"(use {', '.join('.' + s for s in RM_SUFFIX)})")
            if not op.rounds:
                raise _Err(head.col + len(op.mnemonic), f"'{op.mnemonic}' does not round; no suffix allowed")
            fields[f"{p}_rm"] = RM_SUFFIX[suffix]
        fields[isa.SLOT_OP_FIELD[op.slot]] = op.op
        names = []
        if op.dests >= 1:
            names.append(f"{p}_d")
        if op.dests == 2:
            names.append(f"{p}_d2")
        names += [f"{p}_s1", f"{p}_s2"][:op.srcs]
        j = 1
        for n, fname in enumerate(names):
            if n:
                j = self._comma(toks, j)
            fields[fname], j = self._freg(toks, j, cols, fname)
        self._expect_end(toks, j)

    def _mem_operand(self, toks, j, fields, cols):
        if toks[j].text != "[":
            raise _Err(toks[j].col, "memory operand expected: [arN + offset], [arN + offset]+ or [arN + offset + li]")
        j += 1
        ar = None
        li = False
        off = 0
        first = True
        off_col = toks[j].col
        while True:
            sign = 1
            t = toks[j]
            if not first:
                if t.text == "]":
                    break
                if t.text not in ("+", "-"):
                    raise _Err(t.col, f"'+', '-' or ']' expected, found '{t.text or 'end of line'}'")
                sign = -1 if t.text == "-" else 1
                j += 1
                t = toks[j]
            first = False
            r = self._reg(t)
            if r is not None or (t.kind == "ident" and t.text.lower() == "li"):
                if sign < 0:
                    raise _Err(t.col, f"'{t.text}' cannot be subtracted")
                if r is None:
                    if li:
                        raise _Err(t.col, "'li' appears twice")
                    li = True
                    j += 1
                    continue
                if r[0] != "a":
                    raise _Err(t.col, f"'{t.text}' is not an address register")
                if ar is not None:
                    raise _Err(t.col, "only one address register per memory operand")
                if not 0 <= r[1] < isa.NUM_AREGS:
                    raise _Err(t.col, f"address register {t.text} out of range")
                ar = r[1]
                cols["mem_ar"] = t.col
                j += 1
                continue
            v, j = self._term(toks, j)
            off += sign * v
        j += 1   # ']'
        post = False
        if toks[j].text == "+":
            post = True
            cols["mem_mode"] = toks[j].col
            j += 1
        if post and li:
            raise _Err(cols["mem_mode"], "post-increment and 'li' indexing cannot be combined")
        ar = 0 if ar is None else ar
        if post and ar == 0:
            raise _Err(cols["mem_mode"], "post-increment needs an address register other than ar0")
        if not -(1 << 15) <= off < (1 << 16):
            raise _Err(off_col, f"address offset {off} does not fit in 16 bits")
        if ar == 0 and not li and not 0 <= off < self.dmem_depth:
            raise _Err(off_col, f"data address {off} is outside data memory (0..{self.dmem_depth - 1})")
        fields["mem_ar"] = ar
        fields["mem_off"] = off & 0xFFFF
        fields["mem_mode"] = AddrMode.POSTINC if post else AddrMode.INDEXED if li else AddrMode.DIRECT
        cols.setdefault("mem_off", off_col)
        return j

    def _term(self, toks, j):
        self._pass1 = False
        return self._bin(toks, j, 4)


_SLOT_NAMES = {"add": "add-class", "mul": "multiply", "xfn": "divide/sqrt/CORDIC", "mem": "memory",
               "alu": "address-ALU", "seq": "sequencer"}


def _reg_number(name):
    low = name.lower()
    if low.startswith("ar") and low[2:].isdigit():
        return ("a", int(low[2:]))
    if low.startswith("f") and low[1:].isdigit():
        return ("f", int(low[1:]))
    return None


def assemble_text(text, filename="<string>", fmt=None, base_dir=None, **kw) -> Image:
    return Assembler(fmt, **kw).assemble_text(text, filename, base_dir)


def assemble_file(path, fmt=None, **kw) -> Image:
    return Assembler(fmt, **kw).assemble_file(path)
