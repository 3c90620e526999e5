"""Random legal RAP programs for differential testing (RTL against the ISS).

``generate(seed, fmt="binary32", size=...) -> str`` returns ``.uasm`` text that the assembler and
its static checker accept, by construction: the generator schedules every operation with the
exposed-pipeline rules of ``docs/architecture.md`` (operand readiness, write ports, one write per
register per cycle, in-order writes to a register, the busy divider, the address-ALU /
post-increment conflict, the loop-body rules) using the latencies of ``rtl.isa``.

Structure of a program (every slot kind appears):

* a prologue pointing address registers into the data section and setting strides;
* a tree of *items*: straight-line segments (random add-class / multiply / divide-sqrt-CORDIC /
  load-store / address-ALU operations, all addressing modes, every rounding suffix), hardware
  loops (nested, with ``li``-indexed accesses and ``ldli``), software loops counted down in ar6 /
  ar7 with ``br nz``, forward conditional branches on z / nz / n / nn / ft / ff / always (the
  conditions come from ``cmpi`` or FP compares), and calls to subroutines (which may call others);
* ``halt``, whose instruction may leave operations in flight (the drain is part of the cycle count).

Control-flow boundaries are *quiescent* (every result has landed), which keeps the construction
simple and exact; within a segment, operations overlap freely.  Same seed, same program.
"""

import random

from rtl import isa

__all__ = ["generate", "generate_image", "SPECIAL32", "SPECIAL64"]

SPECIAL32 = [0x00000000, 0x80000000, 0x3F800000, 0xBF800000, 0x7F800000, 0xFF800000, 0x7FC00000, 0x7FA00000,
             0x00000001, 0x807FFFFF, 0x00800000, 0x7F7FFFFF, 0x40490FDB, 0x3FC90FDB, 0x4B000000, 0x4F000000,
             0xCF000000, 0x00000007, 0xFFFFFFF9]
SPECIAL64 = [0x0, 0x8000000000000000, 0x3FF0000000000000, 0xBFF0000000000000, 0x7FF0000000000000,
             0xFFF0000000000000, 0x7FF8000000000000, 0x7FF4000000000000, 0x1, 0x800FFFFFFFFFFFFF,
             0x0010000000000000, 0x7FEFFFFFFFFFFFFF, 0x400921FB54442D18, 0x3FF921FB54442D18,
             0x41E0000000000000, 0x00000000C0000000, 0x0000000040490FDB, 0x0000000000000007, 0x00000000FFFFFFF9]

RM_SUFFIXES = ("", ".dyn", ".rne", ".rtz", ".rdn", ".rup")
COUNTERS = (6, 7)              # software-loop counters; nothing else writes them
FREE_AR = (1, 2, 3, 4, 5)      # random address-ALU destinations / post-increment registers


class _Sched:
    """Exact timing state of a straight-line run of instructions (issue cycle = index)."""

    def __init__(self, fmt):
        self.fmt = fmt
        self.t = 0
        self.ready = {}          # reg -> first cycle a read is legal (all its writes landed)
        self.lands = set()       # (reg, land cycle)
        self.ports = set()       # (port, land cycle)
        self.fcc_ready = 0
        self.fcc_lands = set()
        self.rules = isa.issue_rules(fmt.name)
        self.unit_free = {}      # unit -> first cycle it accepts an operation (units of issue_rules)

    def lat(self, unit):
        return isa.latency(unit, self.fmt.name)

    def readable(self, r):
        return self.ready.get(r, 0) <= self.t

    def can_write(self, r, port, L):
        land = self.t + L
        return ((port, land) not in self.ports and (r, land) not in self.lands
                and self.ready.get(r, 0) <= land)

    def write(self, r, port, L):
        land = self.t + L
        self.ports.add((port, land))
        self.lands.add((r, land))
        self.ready[r] = max(self.ready.get(r, 0), land)

    def quiet_at(self):
        """First cycle at which nothing is in flight."""
        return max([self.t, self.fcc_ready, *self.unit_free.values()] + list(self.ready.values()))

    def unit_ready(self, unit):
        return self.unit_free.get(unit, 0) <= self.t

    def issue(self, unit):
        if unit in self.rules:
            self.unit_free[unit] = self.t + self.rules[unit]


class Generator:
    def __init__(self, seed, fmt="binary32", size=1.0, dmem_depth=isa.DEFAULT_DMEM_DEPTH):
        self.rng = random.Random(seed)
        self.seed = seed
        self.fmt = isa.FORMATS[fmt] if isinstance(fmt, str) else fmt
        self.size = size
        self.dmem_depth = dmem_depth
        self.lines = []
        self.subs = []           # [(name, lines)]
        self.label_n = 0
        self.ndata = self.rng.choice((16, 32, 48))
        b64 = self.fmt.width == 64
        self.aops = [o for o in isa.OPS if o.slot == "add" and (b64 or not o.binary64_only)]
        self.xops = [o for o in isa.OPS if o.slot == "xfn"]

    # -- helpers ------------------------------------------------------------------------------
    def label(self, stem):
        self.label_n += 1
        return f"{stem}{self.label_n}"

    def freg(self):
        return self.rng.randrange(1, isa.NUM_FREGS) if self.rng.random() < 0.97 else 0

    def rm(self, op):
        return self.rng.choice(RM_SUFFIXES) if op.rounds else ""

    def data_words(self):
        r = self.rng
        special = SPECIAL64 if self.fmt.width == 64 else SPECIAL32
        words = []
        for _ in range(self.ndata):
            k = r.random()
            if k < 0.3:
                words.append(r.choice(special))
            elif k < 0.45:
                words.append(r.getrandbits(self.fmt.width))
            elif k < 0.55:
                words.append(r.randrange(-100, 100) & ((1 << 32) - 1))     # int32 for itof
            else:
                v = r.choice((1, -1)) * r.uniform(0.01, 8.0) * 2.0 ** r.choice((0, 0, 0, -10, 10, -130, 60))
                words.append(_float_bits(v, self.fmt))
        return words

    # -- one straight-line instruction -----------------------------------------------------------
    def instr(self, s, in_loop, allow_loads=True, density=0.6):
        """One microinstruction issued at cycle ``s.t`` (slot texts), scheduling its operations."""
        r = self.rng
        slots = []
        if r.random() < density:
            op = r.choice(self.aops)
            L = s.lat(op.unit)
            srcs = [self.freg() for _ in range(op.srcs)]
            if all(s.readable(x) for x in srcs) and s.unit_ready(op.unit):
                if op.writes_fcc:
                    land = s.t + L
                    if land not in s.fcc_lands and s.fcc_ready <= land:
                        s.fcc_lands.add(land)
                        s.fcc_ready = max(s.fcc_ready, land)
                        s.issue(op.unit)
                        slots.append(f"{op.mnemonic}{self.rm(op)} " + ", ".join(f"f{x}" for x in srcs))
                else:
                    d = self.freg()
                    if s.can_write(d, isa.WritePort.A, L):
                        s.write(d, isa.WritePort.A, L)
                        s.issue(op.unit)
                        slots.append(f"{op.mnemonic}{self.rm(op)} f{d}, " + ", ".join(f"f{x}" for x in srcs))
        if r.random() < density * 0.6:
            L = s.lat("fmul")
            a, b, d = self.freg(), self.freg(), self.freg()
            if s.readable(a) and s.readable(b) and s.unit_ready("fmul") and s.can_write(d, isa.WritePort.M, L):
                s.write(d, isa.WritePort.M, L)
                s.issue("fmul")
                op = isa.MNEMONICS["mul"]
                slots.append(f"mul{self.rm(op)} f{d}, f{a}, f{b}")
        if r.random() < density * 0.25:
            op = r.choice(self.xops)
            L = s.lat(op.unit)
            srcs = [self.freg() for _ in range(op.srcs)]
            d = self.freg()
            ok = all(s.readable(x) for x in srcs) and s.unit_ready(op.unit)
            if op.unit == "fdiv":
                ok = ok and s.can_write(d, isa.WritePort.D, L)
                if ok:
                    s.write(d, isa.WritePort.D, L)
                    s.issue(op.unit)
                    slots.append(f"{op.mnemonic}{self.rm(op)} f{d}, " + ", ".join(f"f{x}" for x in srcs))
            elif op.dests == 2:
                d2 = self.freg()
                ok = ok and d2 != d and s.can_write(d, isa.WritePort.C, L) and s.can_write(d2, isa.WritePort.C2, L)
                if ok:
                    s.write(d, isa.WritePort.C, L)
                    s.write(d2, isa.WritePort.C2, L)
                    s.issue(op.unit)
                    slots.append(f"{op.mnemonic} f{d}, f{d2}, f{srcs[0]}")
            else:
                if ok and s.can_write(d, isa.WritePort.C, L):
                    s.write(d, isa.WritePort.C, L)
                    s.issue(op.unit)
                    slots.append(f"{op.mnemonic} f{d}, " + ", ".join(f"f{x}" for x in srcs))
        post_ar = None
        if r.random() < density * 0.8:
            mode = r.choice(("direct", "abs", "post", "li" if in_loop else "direct", "li"))
            ar = r.choice(FREE_AR + (0,))
            off = r.randrange(-4, 8)
            if mode == "abs":
                ar, off = 0, r.randrange(0, self.ndata + 8)
            if mode == "post" and ar == 0:
                ar = r.choice(FREE_AR)
            base = f"ar{ar}" if ar else ""
            if mode == "abs" or (ar == 0 and mode != "li"):
                off = off % self.dmem_depth
                operand = f"[{off}]"
            else:
                parts = ([base] if base else []) + ([str(off)] if off or not base else [])
                expr = " + ".join(parts).replace("+ -", "- ")
                if mode == "li":
                    operand = f"[{expr} + li]"
                elif mode == "post":
                    operand = f"[{expr}]+"
                    post_ar = ar
                else:
                    operand = f"[{expr}]"
            if allow_loads and r.random() < 0.6:
                d = self.freg()
                L = s.lat("load")
                if s.can_write(d, isa.WritePort.L, L):
                    s.write(d, isa.WritePort.L, L)
                    slots.append(f"ld f{d}, {operand}")
                else:
                    post_ar = None
            else:
                x = self.freg()
                if s.readable(x):
                    slots.append(f"st f{x}, {operand}")
                else:
                    post_ar = None
        if r.random() < density * 0.5:
            slots.append(self.alu_op(exclude=post_ar))
        return slots

    def alu_op(self, exclude=None):
        r = self.rng
        dests = [a for a in FREE_AR if a != exclude]
        d = r.choice(dests)
        s = r.randrange(0, 8)
        k = r.random()
        if k < 0.2:
            return f"ldi ar{d}, {r.randrange(0, self.ndata)}"
        if k < 0.45:
            return f"addi ar{d}, ar{s}, {r.randrange(-3, 4)}"
        if k < 0.55:
            return f"adda ar{d}, ar{s}, ar{r.randrange(0, 8)}"
        if k < 0.65:
            return f"suba ar{d}, ar{s}, ar{r.randrange(0, 8)}"
        if k < 0.8:
            return f"cmpi ar{s}, {r.randrange(-2, 20)}"
        if k < 0.9:
            return f"stride ar{d}, {r.randrange(-2, 4)}"
        return f"ldli ar{d}"

    # -- items ------------------------------------------------------------------------------------
    def segment(self, out, n, in_loop, quiesce=True, density=0.6):
        """Append ``n`` straight-line instructions (then drain if ``quiesce``) to ``out``."""
        s = _Sched(self.fmt)
        for _ in range(n):
            slots = self.instr(s, in_loop, density=density)
            out.append(" | ".join(slots) if slots else "nop")
            s.t += 1
        if quiesce:
            self.drain(out, s)
        return s

    def drain(self, out, s):
        while s.t < s.quiet_at():
            slots = []
            if self.rng.random() < 0.3:
                slots.append(self.alu_op())
            out.append(" | ".join(slots) if slots else "nop")
            s.t += 1

    def block(self, out, depth, in_loop, loops, swloops, calls_ok, budget):
        """A sequence of items, quiescent at both ends."""
        r = self.rng
        n_items = r.randint(1, 3)
        for _ in range(n_items):
            if budget[0] <= 0:
                break
            k = r.random()
            if k < 0.35 or depth >= 3:
                n = r.randint(1, max(1, int(8 * self.size)))
                budget[0] -= n
                self.segment(out, n, in_loop)
            elif k < 0.55 and loops < isa.LOOP_DEPTH:
                self.hw_loop(out, depth, loops, swloops, calls_ok, budget)
            elif k < 0.68 and swloops < len(COUNTERS):
                self.sw_loop(out, depth, in_loop, loops, swloops, calls_ok, budget)
            elif k < 0.85:
                self.skip(out, depth, in_loop, loops, swloops, calls_ok, budget)
            elif calls_ok and self.subs_avail and (loops == 3 if self.in_sub else loops <= 2):
                out.append(f"call {r.choice(self.subs_avail)}")
            else:
                self.segment(out, r.randint(1, 4), in_loop)

    def hw_loop(self, out, depth, loops, swloops, calls_ok, budget):
        r = self.rng
        end = self.label("end")
        count = r.choice((1, 1, 2, 3, 4, 5))
        budget[0] -= 4
        out.append(f"loop {count}, {end}")
        body = []
        if r.random() < 0.5:
            self.block(body, depth + 1, True, loops + 1, swloops, calls_ok, budget)
        # the last isa.LOOP_TAIL instructions of a body are plain (NEXT); the body ends quiescent
        n = r.randint(isa.LOOP_TAIL, max(isa.LOOP_TAIL, int(6 * self.size)))
        self.segment(body, n, True)
        body[-1] = f"{end}: {body[-1]}"
        out.extend(body)

    def sw_loop(self, out, depth, in_loop, loops, swloops, calls_ok, budget):
        r = self.rng
        ctr = COUNTERS[swloops]
        top = self.label("top")
        budget[0] -= 4
        out.append(f"ldi ar{ctr}, {r.randint(1, 3)}")
        body = []
        self.block(body, depth + 1, in_loop, loops, swloops + 1, calls_ok, budget)
        if not body:
            body.append("nop")
        body[0] = f"{top}: {body[0]}"
        out.extend(body)
        out.append(f"addi ar{ctr}, ar{ctr}, -1")
        out.append(f"br nz, {top}")

    def skip(self, out, depth, in_loop, loops, swloops, calls_ok, budget):
        r = self.rng
        skip = self.label("skip")
        cond = r.choice(("z", "nz", "n", "nn", "ft", "ff", "always", "ft", "ff"))
        if cond in ("ft", "ff"):
            s = _Sched(self.fmt)
            cmp = r.choice([o for o in self.aops if o.writes_fcc])
            a, b = r.randrange(0, isa.NUM_FREGS), r.randrange(0, isa.NUM_FREGS)
            out.append(f"{cmp.mnemonic} f{a}, f{b}")
            s.t = 1
            s.fcc_ready = s.lat("fcmp")
            self.drain(out, s)
        elif r.random() < 0.7:
            out.append(f"cmpi ar{r.randrange(0, 8)}, {r.randrange(-2, 20)}")
        budget[0] -= 2
        out.append(f"jmp {skip}" if cond == "always" else f"br {cond}, {skip}")
        self.block(out, depth + 1, in_loop, loops, swloops, calls_ok, budget)
        out.append(f"{skip}: nop")

    # -- program ---------------------------------------------------------------------------------
    def program(self):
        r = self.rng
        fmt = self.fmt
        # subroutines: sub k may call only subs with a larger index (no recursion)
        nsubs = r.randint(0, 2)
        names = [f"sub{k}" for k in range(nsubs)]
        sub_bodies = []
        self.in_sub = True      # subroutines: at most one loop level, no software loops
        for k in reversed(range(nsubs)):
            self.subs_avail = names[k + 1:]
            body = []
            self.block(body, 1, False, isa.LOOP_DEPTH - 1, len(COUNTERS), True, [int(12 * self.size)])
            if not body:
                body.append("nop")
            body[0] = f"{names[k]}: {body[0]}"
            body.append("ret")
            sub_bodies.insert(0, body)
        self.subs_avail = names
        self.in_sub = False
        main = []
        for a in FREE_AR:
            main.append(f"ldi ar{a}, {r.randrange(0, self.ndata)}")
            main.append(f"stride ar{a}, {r.randrange(-1, 3)}")
        self.segment(main, r.randint(4, 10), False, density=0.9)
        budget = [int(40 * self.size)]
        while budget[0] > 0:
            self.block(main, 0, False, 0, 0, True, budget)
        # the final segment ends in a halt with operations possibly still in flight
        tail = []
        s = self.segment(tail, r.randint(1, 6), False, quiesce=False)
        del s
        tail[-1] = f"{tail[-1]} | halt" if tail[-1] != "nop" else "halt"
        main.extend(tail)
        lines = [f"; random RAP program, seed {self.seed}", f".format {fmt.name}", ".data"]
        digits = fmt.width // 4
        words = self.data_words()
        lines.append("vals: " + "\n      ".join(
            ".word " + ", ".join(f"0x{w:0{digits}x}" for w in words[i:i + 8]) for i in range(0, len(words), 8)))
        lines += [".text", ".entry start"]
        main[0] = f"start: {main[0]}"
        lines += ["        " + x if ":" not in x.split("|")[0] else x for x in main]
        for body in sub_bodies:
            lines += ["        " + x if ":" not in x.split("|")[0] else x for x in body]
        return "\n".join(lines) + "\n"


def _float_bits(v, fmt):
    import struct
    if fmt.width == 32:
        try:
            return struct.unpack("<I", struct.pack("<f", v))[0]
        except OverflowError:
            return 0x7F800000 if v > 0 else 0xFF800000
    return struct.unpack("<Q", struct.pack("<d", v))[0]


def generate(seed, fmt="binary32", size=1.0, dmem_depth=isa.DEFAULT_DMEM_DEPTH) -> str:
    """The ``.uasm`` text of random program ``seed`` (``size`` scales its length)."""
    return Generator(seed, fmt, size, dmem_depth).program()


def generate_image(seed, fmt="binary32", size=1.0, ucode_depth=isa.DEFAULT_UCODE_DEPTH,
                   dmem_depth=isa.DEFAULT_DMEM_DEPTH):
    """Generate and assemble random program ``seed``; returns ``(text, Image)``.  A program too
    long for ``ucode_depth`` is regenerated smaller (deterministically)."""
    from .assembler import assemble_text
    while True:
        text = generate(seed, fmt, size, dmem_depth)
        if text.count("\n") < ucode_depth or size < 0.05:
            img = assemble_text(text, filename=f"<random {seed}>", ucode_depth=ucode_depth, dmem_depth=dmem_depth)
            if len(img.ucode) <= ucode_depth:
                return text, img
        size *= 0.6
