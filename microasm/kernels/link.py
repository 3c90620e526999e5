"""Linking: several traced kernels (entries) compiled into ONE program with several entry points and
ONE data-memory layout.

An entry is a traced :class:`~microasm.kernels.trace.Graph` whose input and output names are
*program variables*; every variable is one data symbol (``v_<name>``), so what one entry writes
another reads in place (the Lagrange-Euler terms M, C, g written by a refresh entry and read by
the period entry), and a variable that an entry both reads and writes is state kept in RAP memory
from call to call (Seraji's integrals).  Each entry is scheduled on its own (registers do not
survive a halt), starts at its label, ends in ``halt``, and has its own constant pool
(``<label>_kconst``) and spill area (``<label>_spill``).  The compiler stores an output into the
place of an input of the same entry only after every reader of that input element has issued.

Constant output elements (structural zeros, such as most of C) are initial data of the variable;
the linker refuses a program in which such a variable is also written by the host or read and
written by one entry, or where two entries disagree on a constant, since memory might then not
hold the constant.

:class:`LinkedProgram` ``.evaluate(label, memory)`` is the bit-exact expected result of a call
(the entry's graph evaluated with the golden models); :class:`BitSession` wraps it in the
interface of :class:`microasm.host.Session`, so a sequence of calls (state carried in memory) can be
compared with the ISS or the RTL bit for bit.
"""

from dataclasses import dataclass, field

import numpy as np

from rtl import isa

from .compile import compile_graph
from .trace import evaluate_bits, float_to_bits

__all__ = ["LinkError", "EntrySpec", "LinkedEntry", "LinkedProgram", "link", "symbol_of", "BitSession",
           "SessionResult"]


class LinkError(ValueError):
    """Entries that cannot share one data layout (shapes, constants); one-line message."""


def symbol_of(var):
    """The data symbol of a program variable."""
    return f"v_{var}"


def _size(shape):
    return int(np.prod(shape)) if shape else 1


@dataclass
class EntrySpec:
    """An entry to link: its code ``label`` and its traced graph (inputs and outputs named by
    program variables)."""
    label: str
    graph: object


@dataclass
class LinkedEntry:
    label: str
    graph: object
    compiled: object          # microasm.kernels.compile.CompiledKernel
    reads: tuple              # variables read
    writes: tuple             # variables written

    @property
    def cycles(self):
        return self.compiled.cycles


@dataclass
class LinkedProgram:
    fmt: str
    uasm: str
    entries: dict             # label -> LinkedEntry
    variables: dict           # variable -> shape
    host_written: tuple       # variables the host writes
    init: dict = field(default_factory=dict)       # variable -> initial words (constant outputs)
    ucode_depth: int = isa.DEFAULT_UCODE_DEPTH     # the microcode memory the program is linked for
    _image: object = None

    @property
    def image(self):
        """The assembled image (assembled once)."""
        if self._image is None:
            from microasm.assembler import assemble_text
            self._image = assemble_text(self.uasm, "program.uasm", fmt=self.fmt, ucode_depth=self.ucode_depth)
        return self._image

    def symbol(self, var):
        return symbol_of(var)

    def evaluate(self, label, memory: dict) -> dict:
        """The bit-exact outputs of one call of ``label``: ``memory`` maps variables to flat uint64
        bit arrays (the entry's inputs); returns variable -> flat uint64 array."""
        e = self.entries[label]
        F = isa.FORMATS[self.fmt]
        bits = {v: np.asarray(memory[v], dtype=np.uint64).reshape(1, -1) for v in e.reads}
        return {k: v[0] for k, v in evaluate_bits(e.graph, F, bits).items()}


# the deepest microcode memory a branch target can address (rtl/isa.py's sq_target field)
MAX_UCODE_DEPTH = 1 << next(f.width for f in isa.FIELDS if f.name == "sq_target")


def link(entries, host_written=(), fmt="binary32", header=(), nregs=isa.NUM_FREGS,
         dmem_depth=isa.DEFAULT_DMEM_DEPTH, ucode_depth=isa.DEFAULT_UCODE_DEPTH, grow=False) -> LinkedProgram:
    """Compile and link ``entries`` (:class:`EntrySpec`, the first is the image's default entry);
    ``host_written`` names the variables the host writes (inputs, parameters, initial state).
    ``grow``: a program longer than ``ucode_depth`` words is linked for the smallest power-of-two
    microcode memory that holds it (``LinkedProgram.ucode_depth``; the RAP is built with that depth)."""
    limit = MAX_UCODE_DEPTH if grow else ucode_depth
    variables, writers = {}, {}
    for e in entries:
        for name, shape in list(e.graph.inputs.items()) + [(k, s) for k, (s, _) in e.graph.outputs.items()]:
            if variables.setdefault(name, tuple(shape)) != tuple(shape):
                raise LinkError(f"variable {name}: shape {list(shape)} in entry {e.label}, "
                                f"{list(variables[name])} elsewhere")
        for name in e.graph.outputs:
            writers.setdefault(name, []).append(e.label)
    unknown = [v for v in host_written if v not in variables]
    if unknown:
        raise LinkError(f"host-written variable {unknown[0]} is not used by any entry")
    linked, init = {}, {}
    for e in entries:
        ck = compile_graph(e.graph, name=e.label, fmt=fmt, nregs=nregs, header=header, dmem_depth=dmem_depth,
                           ucode_depth=limit, symbols={v: symbol_of(v) for v in variables},
                           label=e.label, prefix=f"{e.label}_")
        linked[e.label] = LinkedEntry(e.label, e.graph, ck, tuple(e.graph.inputs), tuple(e.graph.outputs))
        _merge_constants(e, ck, init, host_written)
    text = _program_text(fmt, linked, variables, init, header)
    words = sum(_size(s) for s in variables.values()) + sum(
        le.compiled.stats["constants"] + le.compiled.stats["spill_words"] for le in linked.values())
    if words > dmem_depth:
        raise LinkError(f"program needs {words} data words; data memory has {dmem_depth}")
    n_instr = sum(le.compiled.stats["instructions"] or 1 for le in linked.values())
    while grow and n_instr > ucode_depth and ucode_depth < MAX_UCODE_DEPTH:
        ucode_depth *= 2
    if n_instr > ucode_depth:
        raise LinkError(f"program needs {n_instr} microinstructions; microcode memory has {ucode_depth}")
    if ucode_depth != isa.DEFAULT_UCODE_DEPTH:
        text = (f"; {n_instr} microinstructions: a {ucode_depth}-word microcode memory "
                f"(assemble and run with --ucode-depth {ucode_depth})\n") + text
    return LinkedProgram(fmt=fmt, uasm=text, entries=linked, variables=variables,
                         host_written=tuple(host_written), init=init, ucode_depth=ucode_depth)


def _merge_constants(e, ck, init, host_written):
    """Collect the constant output elements of entry ``e`` as initial data; refuse the unsafe cases."""
    g = e.graph
    for name, (_shape, ids) in g.outputs.items():
        words = ck.out_init[symbol_of(name)]
        consts = {k: words[k] for k, n in enumerate(ids) if g.op[n] == "const"}
        if not consts:
            continue
        if name in host_written or name in g.inputs:
            raise LinkError(f"entry {e.label}: output {name} has constant elements but is also written by "
                            f"{'the host' if name in host_written else 'its own input'}; memory may not hold them")
        have = init.setdefault(name, {})
        for k, w in consts.items():
            if have.setdefault(k, w) != w:
                raise LinkError(f"variable {name}[{k}]: entries write different constants")


def _program_text(fmt, linked, variables, init, header):
    F = isa.FORMATS[fmt]
    digits = F.width // 4
    out = [f"; {line}" for line in header]
    out.append("; linked program: generated by the RAP kernel compiler (microasm.kernels.link); do not edit")
    for le in linked.values():
        c = le.compiled
        out.append(f"; entry {le.label}: {c.cycles} cycles (lower bound {c.lower_bound}); reads "
                   f"{', '.join(le.reads)}; writes {', '.join(le.writes)}")
    out += [f".format {F.name}", "", ".data"]
    for var, shape in variables.items():
        sym = symbol_of(var)
        if var in init:
            words = [init[var].get(k, 0) for k in range(_size(shape))]
            for k in range(0, len(words), 8):
                lab = f"{sym}:" if k == 0 else ""
                body = ", ".join(f"0x{w:0{digits}x}" for w in words[k:k + 8])
                out.append(f"{lab:<12}.float {body}" + (f"   ; {var} {list(shape)}" if k == 0 else ""))
        else:
            out.append(f"{sym + ':':<12}.space {_size(shape)}   ; {var} {list(shape)}")
    for le in linked.values():
        out.extend(le.compiled.data_lines)
    out += ["", ".text"]
    for le in linked.values():
        out.extend(le.compiled.text_lines)
    return "\n".join(out) + "\n"


@dataclass
class SessionResult:
    """What :meth:`BitSession.call` (and the float64 reference session) return: the fields of
    :class:`microasm.host.CallResult`."""
    outputs: dict
    bits: dict
    cycles: int
    halt_reason: object = isa.HaltReason.HALT
    halt_pc: int = 0
    flags: int = 0


class _MemorySession:
    """Symbols of a linked program in a dictionary memory; the Session interface."""

    def __init__(self, program: LinkedProgram):
        self.program = program
        self._by_symbol = {symbol_of(v): v for v in program.variables}
        self._labels = {le.label for le in program.entries.values()}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        pass

    def _var(self, sym):
        v = self._by_symbol.get(sym)
        if v is None:
            raise KeyError(f"no data symbol {sym!r} in the program")
        return v

    def _entry(self, entry):
        if entry not in self._labels:
            raise KeyError(f"no entry point {entry!r} (entries: {', '.join(sorted(self._labels))})")
        return self.program.entries[entry]


class BitSession(_MemorySession):
    """The bit-exact expected behaviour of a linked program, call after call: each call evaluates
    the entry's graph with the golden models on the variables' current bits and stores its outputs
    (the Session interface: ``write``, ``write_bits``, ``call``, ``read``, ``read_bits``)."""

    def __init__(self, program: LinkedProgram, image=None):
        super().__init__(program)
        image = program.image if image is None else image
        self.fmt = isa.FORMATS[program.fmt]
        data = list(image.data)
        self.mem = {}
        for v, shape in program.variables.items():
            s = image.symbols[symbol_of(v)]
            words = data[s.address:s.address + _size(shape)]
            self.mem[v] = np.array(words + [0] * (_size(shape) - len(words)), dtype=np.uint64)

    def write_bits(self, sym, bits):
        v = self._var(sym)
        b = np.asarray(bits, dtype=np.uint64).ravel()
        if b.size != self.mem[v].size:
            raise ValueError(f"{sym}: {b.size} words for a symbol of {self.mem[v].size}")
        self.mem[v] = b.copy()

    def write(self, sym, values):
        self.write_bits(sym, [float_to_bits(float(x), self.fmt) for x in np.ravel(np.asarray(values, np.float64))])

    def read_bits(self, sym):
        return self.mem[self._var(sym)].copy()

    def read(self, sym):
        return _decode(self.read_bits(sym), self.fmt)

    def call(self, entry, inputs=None, outputs=()):
        for sym, values in (inputs or {}).items():
            self.write(sym, values)
        e = self._entry(entry)
        new = self.program.evaluate(entry, self.mem)
        for v, b in new.items():
            self.mem[v] = np.asarray(b, dtype=np.uint64)
        bits = {s: self.read_bits(s) for s in outputs}
        return SessionResult(outputs={s: _decode(b, self.fmt) for s, b in bits.items()}, bits=bits,
                             cycles=e.cycles)


def _decode(bits, fmt):
    b = np.asarray(bits, dtype=np.uint64)
    if fmt.width == 64:
        return b.view(np.float64).copy()
    return b.astype(np.uint32).view(np.float32).astype(np.float64)
