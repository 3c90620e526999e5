"""Disassembler: microcode words (and optionally a bundle's data and symbols) back to ``.uasm``
text that assembles to the identical image.  A word that has no canonical assembly form (non-zero
bits in fields its operations ignore, reserved values) is written as ``.raw 0x...``."""

from rtl import isa
from rtl.isa import AddrMode, AluOp, Cond, MemOp, MOp, SeqOp, XOp

from .syntax import ALU_BY_OP, COND_BY_VALUE, RM_BY_VALUE

__all__ = ["disassemble_word", "disassemble"]


def _fp(slot, f, fmt):
    opfield = isa.SLOT_OP_FIELD[slot]
    enum = {"add": isa.AOp, "mul": MOp, "xfn": XOp}[slot]
    v = f[opfield]
    if v == 0:
        return None, set()
    if v >= len(enum):
        raise ValueError
    info = isa.OP_BY_SLOT[(slot, enum(v))]
    if info.binary64_only and fmt.width != 64:
        raise ValueError
    p = isa.SLOT_PREFIX[slot]
    used = {opfield}
    name = info.mnemonic
    if info.rounds:
        rm = f[f"{p}_rm"]
        if rm not in RM_BY_VALUE:
            raise ValueError
        if rm:
            name += "." + RM_BY_VALUE[rm]
        used.add(f"{p}_rm")
    regs = []
    if info.dests >= 1:
        regs.append(f"{p}_d")
    if info.dests == 2:
        regs.append(f"{p}_d2")
    regs += [f"{p}_s1", f"{p}_s2"][:info.srcs]
    used |= set(regs)
    return f"{name} " + ", ".join(f"f{f[r]}" for r in regs), used


def _mem(f):
    op = f["mem_op"]
    if op == MemOp.NOP:
        return None, set()
    if op >= len(MemOp) or f["mem_mode"] >= len(AddrMode):
        raise ValueError
    ar, off, mode = f["mem_ar"], f["mem_off"], f["mem_mode"]
    parts = []
    if ar:
        parts.append(f"ar{ar}")
    if off or not parts:
        parts.append(str(off))
    if mode == AddrMode.INDEXED:
        parts.append("li")
    if mode == AddrMode.POSTINC and ar == 0:
        raise ValueError
    text = f"{'ld' if op == MemOp.LD else 'st'} f{f['mem_r']}, [{' + '.join(parts)}]"
    if mode == AddrMode.POSTINC:
        text += "+"
    return text, {"mem_op", "mem_r", "mem_ar", "mem_off", "mem_mode"}


def _alu(f):
    op = f["al_op"]
    if op == AluOp.NOP:
        return None, set()
    if op >= len(AluOp):
        raise ValueError
    name, kinds = ALU_BY_OP[AluOp(op)]
    args = []
    used = {"al_op"}
    for k in kinds:
        if k == "d":
            args.append(f"ar{f['al_d']}")
            used.add("al_d")
        elif k == "s":
            args.append(f"ar{f['al_s']}")
            used.add("al_s")
        elif k == "t":
            if f["al_imm"] > 7:
                raise ValueError
            args.append(f"ar{f['al_imm']}")
            used.add("al_imm")
        else:
            args.append(str(f["al_imm"]))
            used.add("al_imm")
    if "al_d" in used and f["al_d"] == 0:
        raise ValueError
    return f"{name} " + ", ".join(args), used


def _seq(f, label, pc):
    op = f["sq_op"]
    if op == SeqOp.NEXT:
        return None, set()
    if op >= len(SeqOp):
        raise ValueError
    op = SeqOp(op)
    t = f["sq_target"]
    if op == SeqOp.BR:
        if f["sq_cond"] >= len(Cond):
            raise ValueError
        if f["sq_cond"] == Cond.ALWAYS:
            return f"jmp {label(t)}", {"sq_op", "sq_cond", "sq_target"}
        return f"br {COND_BY_VALUE[f['sq_cond']]}, {label(t)}", {"sq_op", "sq_cond", "sq_target"}
    if op == SeqOp.CALL:
        return f"call {label(t)}", {"sq_op", "sq_target"}
    if op == SeqOp.LOOP:
        # the assembler derives the hints from the address: canonical only where they agree with it
        if f["sq_count"] == 0 or pc is None or isa.loop_hint_errors(isa.encode(f), pc):
            raise ValueError
        return f"loop {f['sq_count']}, {label(t)}", {"sq_op", "sq_count", "sq_target", *isa.LOOP_HINTS}
    return {SeqOp.RET: "ret", SeqOp.HALT: "halt"}[op], {"sq_op"}


def disassemble_word(word, fmt=isa.BINARY32, label=str, pc=None):
    """Return the assembly text of one microinstruction at microcode address ``pc`` (``.raw`` when
    it has no canonical form; a LOOP also when ``pc`` is None, its hints depending on it)."""
    f = isa.decode(word)
    try:
        parts = []
        used = set()
        for slot in ("add", "mul", "xfn"):
            text, u = _fp(slot, f, fmt)
            if text:
                parts.append(text)
                used |= u
        for text, u in (_mem(f), _alu(f), _seq(f, label, pc)):
            if text:
                parts.append(text)
                used |= u
        if any(v for k, v in f.items() if k not in used):
            raise ValueError
    except ValueError:
        return f".raw 0x{word:0{isa.HEX_DIGITS}x}"
    return " | ".join(parts) if parts else "nop"


def disassemble(image) -> str:
    """A whole image: ``.format``, the data section (as hex bit patterns, with the bundle's data
    labels), ``.entry`` and the microcode with labels at every branch, call and loop target."""
    fmt = image.fmt
    targets = {}
    for s in image.symbols.values():
        if s.section == "text" and 0 <= s.address < len(image.ucode):
            targets.setdefault(s.address, s.name)
    for w in image.ucode:
        f = isa.decode(w)
        if f["sq_op"] in (SeqOp.BR, SeqOp.CALL, SeqOp.LOOP):
            targets.setdefault(f["sq_target"], f"L{f['sq_target']}")
    names = set(targets.values())

    def label(t):
        return targets.get(t, str(t))

    out = [f"; disassembled RAP image ({fmt.name}, {len(image.ucode)} microinstructions)", f".format {fmt.name}"]
    if image.data:
        out += ["", ".data"]
        data_labels = {}
        for s in image.symbols.values():
            if s.section == "data" and s.name not in names:
                data_labels.setdefault(s.address, s.name)
        digits = fmt.width // 4
        a = 0
        while a < len(image.data):
            lab = data_labels.get(a)
            if lab is not None:
                out.append(f"{lab}:")
            run = [image.data[a]]
            b = a + 1
            while b < len(image.data) and b not in data_labels and len(run) < 8:
                run.append(image.data[b])
                b += 1
            out.append("        .float " + ", ".join(f"0x{v:0{digits}x}" for v in run))
            a = b
    out += ["", ".text"]
    if image.entry:
        out.append(f".entry {image.entry}")
    for addr, w in enumerate(image.ucode):
        text = disassemble_word(w, fmt, label, addr)
        lab = targets.get(addr)
        out.append(f"{lab + ':':<12}{text}" if lab else f"{'':12}{text}")
    return "\n".join(out) + "\n"
