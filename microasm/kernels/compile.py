"""Compile a traced kernel (:class:`microasm.kernels.trace.Graph`) to straight-line RAP microcode.

Pipeline: dead-code elimination -> lowering to machine operations (``sin`` and ``cos`` of one
argument become one ``sincos``) -> an integrated list scheduler and register allocator ->
``.uasm`` text.

Scheduler (cycle by cycle, one microinstruction per cycle):

* every value has a latency-weighted *height* (longest path to the end of the program, the final
  store included); ready operations whose height is within a window of the remaining resource
  time are issued highest first, the others in trace order less a multiple of their height
  (``STRATEGIES``: several windows and multiples are tried, the shortest schedule is kept);
* per cycle at most one operation per slot (add-class, multiply, divide/sqrt/CORDIC) and one memory
  transfer (load or store); an operation issues only when each operand's producer latency has
  elapsed (``rtl.isa`` latencies, never hard-coded); write port A (add 4, sign ops 1, compare 2,
  convert 3) is reserved per landing cycle so no two results share it; a unit with an issue
  interval above 1 (``rtl.isa.issue_rules``: the divide/sqrt unit, a folded CORDIC) is not issued
  again before its interval has passed;
* registers: a destination is allocated at issue and held from then (the static checker forbids
  reading a register while a write to it is in flight) until the value's last reader issues; a
  register freed by a reader in cycle t may be the destination of an operation issued in cycle t
  (operands are read at issue);
* inputs and constants live in data memory and are loaded when a consumer is about to become ready
  (a load that does not complete an operation's operands is held back while few registers are
  free, unless no operation issues in that cycle); when an operation or load is blocked for lack
  of registers, a victim (the value whose next use is least urgent) is dropped if it has a memory
  copy (input, constant, earlier spill) or stored to a spill slot otherwise, and reloaded when needed;
* outputs are stored when ready (an input that is an output as it is, loaded when the memory slot
  is free); constant outputs are placed in the output array's initial data;
* an output element stored to the place of an input element (the same symbol and offset, as a
  linked program's state read and written by one entry) is stored only once every reader of that
  input element has issued, so no load or reload sees the new value.

The emitted program assembles without diagnostics: the assembler's static checker re-proves every
timing rule.  Rounding is explicit (``.rne``) so results do not depend on the MODE CSR.
"""

from dataclasses import dataclass, field

import numpy as np

from rtl import isa

from .trace import Graph, float_to_bits, op_counts

__all__ = ["CompileError", "CompiledKernel", "compile_graph", "MachineOp"]

# graph operation -> assembler mnemonic (slot, unit and latency come from rtl.isa.MNEMONICS/UNITS)
_MNEMONIC = {"add": "add", "sub": "sub", "mul": "mul", "div": "div", "sqrt": "sqrt", "neg": "neg",
             "sin": "sin", "cos": "cos", "atan2": "atan2"}
_ROUNDS = {m for m, o in isa.MNEMONICS.items() if o.rounds}
LOAD_RESERVE_FRACTION = 0.05     # keep this fraction of the registers free for results when loading
# scheduling strategies (window, beta) tried in turn (the shortest schedule wins): operations whose
# height is within the window of the remaining resource time are scheduled by height, the others by
# trace order - beta * height (a window of None schedules everything by height).  The set was chosen
# on the PUMA 560 kernels and the control program's entries, binary32 and binary64, CORDIC issue
# interval 1 and 11 (docs/kernels.md)
STRATEGIES = ((24, 0.25), (0, 0.5), (48, 0.25), (12, 1), (24, 0), (0, 0))
MIN_REGS = 3                    # two operands and a result (sincos: one operand, two results)
MAX_IDLE = 200                  # cycles without issuing an operation or storing an output: give up
GOOD_ENOUGH = 1.05              # stop trying strategies once within this factor of the lower bound


class CompileError(Exception):
    """The kernel cannot be compiled (no progress with the registers given, memory too small)."""


@dataclass
class MachineOp:
    mnemonic: str
    srcs: tuple          # node ids read
    dests: tuple         # node ids written (2 for sincos: sin, cos)
    slot: str
    unit: str
    latency: int
    height: int = 0
    index: int = 0
    order: int = 0       # position in trace order (a neg right after its operand)


@dataclass
class CompiledKernel:
    name: str
    fmt: str
    uasm: str
    graph: Graph
    inputs: dict                 # name -> (symbol, shape)
    outputs: dict                # name -> (symbol, shape)
    counts: dict                 # operation counts by class
    cycles: int                  # predicted cycle count (pipeline fill + instructions)
    lower_bound: int
    bounds: dict                 # the parts of the lower bound
    stats: dict = field(default_factory=dict)
    label: str = "start"         # the code label of the first instruction
    out_init: dict = field(default_factory=dict)     # output symbol -> initial words (constant elements)
    data_lines: list = field(default_factory=list)   # the constant pool and spill area (.data lines)
    text_lines: list = field(default_factory=list)   # the .text lines (ending in halt)


def _lower(g: Graph, live):
    """Machine operations for the live compute nodes (sin+cos pairs fused into sincos)."""
    sin_of, cos_of = {}, {}
    for n in live:
        if g.op[n] == "sin":
            sin_of[g.args[n][0]] = n
        elif g.op[n] == "cos":
            cos_of[g.args[n][0]] = n
    ops = []
    for n in live:
        op = g.op[n]
        if op in ("input", "const"):
            continue
        if op == "sin" and g.args[n][0] in cos_of:
            a = g.args[n][0]
            mn, srcs, dests = "sincos", (a,), (n, cos_of[a])
        elif op == "cos" and g.args[n][0] in sin_of:
            continue
        else:
            mn, srcs, dests = _MNEMONIC[op], g.args[n], (n,)
        info = isa.MNEMONICS[mn]
        ops.append(MachineOp(mn, tuple(srcs), dests, info.slot, info.unit, 0))
    return ops


def compile_graph(g: Graph, name="kernel", fmt="binary32", nregs=isa.NUM_FREGS, header=(),
                  dmem_depth=isa.DEFAULT_DMEM_DEPTH, ucode_depth=isa.DEFAULT_UCODE_DEPTH, symbols=None,
                  label="start", prefix="", progress=None) -> CompiledKernel:
    """Compile ``g``.  ``symbols`` maps input and output names to data symbols (default ``in_<name>``
    and ``out_<name>``; an output may share an input's symbol); ``label`` names the first instruction;
    ``prefix`` is put before the constant pool's and spill area's symbols (``kconst``, ``spill``).
    ``progress(k, n, strategy, instructions)``, if given, is called before (``instructions`` None)
    and after each of the ``n`` scheduling strategies (the time of a large compile)."""
    F = isa.FORMATS[fmt]
    symbols = {} if symbols is None else symbols
    if not MIN_REGS <= nregs <= isa.NUM_FREGS:
        raise CompileError(f"register count must be {MIN_REGS}..{isa.NUM_FREGS}")
    lat = {u: isa.latency(u, fmt) for u in isa.UNITS}
    L_LD = lat["load"]
    rules = isa.issue_rules(fmt)
    live = g.live()
    ops = _lower(g, live)
    for k, o in enumerate(ops):
        o.latency = lat[o.unit]
        o.index = k
    pos = {}
    for o in ops:
        for d in o.dests:
            pos[d] = o.index
    for o in ops:
        # sign operations are created when an output is declared (late in the trace): order them
        # right after their operand instead of at the end
        o.order = pos.get(o.srcs[0], -1) if o.mnemonic == "neg" else o.index
    producer = {}
    for o in ops:
        for d in o.dests:
            producer[d] = o
    consumers = {n: [] for n in live}
    for o in ops:
        for s in set(o.srcs):
            consumers[s].append(o)
    # outputs: (node, symbol address offset) per stored element; constants baked in data
    stores = {}               # node -> list of (symbol, offset)
    out_init = {}
    inputs_layout, outputs_layout = {}, {}
    for iname, shape in g.inputs.items():
        inputs_layout[iname] = (symbols.get(iname, f"in_{iname}"), shape)
    for oname, (shape, ids) in g.outputs.items():
        sym = symbols.get(oname, f"out_{oname}")
        outputs_layout[oname] = (sym, shape)
        init = [0] * len(ids)
        for k, n in enumerate(ids):
            if g.op[n] == "const":
                init[k] = float_to_bits(g.extra[n], F)
            else:
                stores.setdefault(n, []).append((sym, k))
        out_init[sym] = init
    # memory values: inputs and constants read by operations
    const_index = {}
    home = {}
    for n in live:
        if (consumers[n] or n in stores) and g.op[n] == "input":
            iname, k = g.extra[n]
            home[n] = (inputs_layout[iname][0], k)
        elif consumers[n] and g.op[n] == "const":
            const_index[n] = len(const_index)
            home[n] = (f"{prefix}kconst", const_index[n])
    memvals = set(home)
    # an output element in the place of an input element waits for that input's readers
    wait = {place: n for n, place in home.items() if g.op[n] == "input"}
    wait = {place: wait[place] for node, places in stores.items() for place in places
            if place in wait and wait[place] != node}
    # heights: latency-weighted longest path from a value's availability to the end of the program
    h_avail = {}
    op_h = {}
    for n in reversed(live):
        best = 1 if n in stores else 0
        for c in consumers[n]:
            best = max(best, op_h[c.index])
        h_avail[n] = best
        p = producer.get(n)
        if p is not None and n == min(p.dests):     # all of p's destinations are done (larger ids)
            op_h[p.index] = p.latency + max(h_avail[d] for d in p.dests)
    for o in ops:
        o.height = op_h[o.index]
    counts = op_counts(g)
    # ----- lower bound -----
    n_loads = len(memvals)
    n_stores = sum(len(v) for v in stores.values())
    slot_ops = {"add": 0, "mul": 0, "xfn": 0}
    per_unit = {}
    for o in ops:
        slot_ops[o.slot] += 1
        per_unit.setdefault(o.unit, [o.slot, 0])[1] += 1
    cp = max([L_LD + h_avail[n] for n in memvals] + [0])
    bounds = {"memory": n_loads + n_stores, "add": slot_ops["add"], "mul": slot_ops["mul"],
              "xfn": slot_ops["xfn"], "critical_path": cp}
    for u, ii in rules.items():             # a unit's operations issue at least ii cycles apart
        if u in per_unit:
            slot, count = per_unit[u]
            bounds[slot] = max(bounds[slot], (count - 1) * ii + 1)
    lower = isa.PIPELINE_FILL + max(bounds.values())
    refined = isa.PIPELINE_FILL + _release_bound(ops, memvals, stores, h_avail, L_LD, rules)
    in_syms = {sym: int(np.prod(s)) if s else 1 for sym, s in inputs_layout.values()}
    fixed_words = sum(in_syms.values()) + sum(len(v) for k, v in out_init.items() if k not in in_syms) + \
        len(const_index)
    if fixed_words > dmem_depth:
        raise CompileError(f"kernel needs {fixed_words} data words; data memory has {dmem_depth}")
    best = None
    for k, strategy in enumerate(STRATEGIES, 1):
        window, beta = strategy
        how = ("height" if window is None else f"slack {window}") + (f", order - {beta} height" if beta else "")
        if progress:
            progress(k, len(STRATEGIES), how, None)
        sched = _Scheduler(g, ops, consumers, stores, home, set(memvals), lat, rules, nregs, strategy,
                           wait, f"{prefix}spill")
        try:
            instrs, sstats = sched.run()
        except CompileError:
            if strategy is STRATEGIES[-1] and best is None:
                raise
            continue
        if progress:
            progress(k, len(STRATEGIES), how, len(instrs))
        if best is None or len(instrs) < len(best[1]):
            best = (sched, instrs, dict(sstats, strategy=how))
        if len(instrs) + isa.PIPELINE_FILL <= lower * GOOD_ENOUGH:
            break
    sched, instrs, sstats = best
    # ----- data layout and text -----
    data_lines = _pool_lines(g, F, const_index, sched.spill_size, prefix)
    text_lines = _text_lines(instrs, label)
    text = _emit(name, F, inputs_layout, outputs_layout, out_init, data_lines, text_lines, header, counts,
                 bounds, lower, max(refined, lower), isa.PIPELINE_FILL + len(instrs))
    words = fixed_words + sched.spill_size
    if words > dmem_depth:
        raise CompileError(f"kernel needs {words} data words; data memory has {dmem_depth}")
    if len(instrs) > ucode_depth:
        raise CompileError(f"kernel needs {len(instrs)} microinstructions; microcode memory has {ucode_depth}")
    stats = dict(sstats, lower_bound_release=max(refined, lower), loads=n_loads, stores=n_stores,
                 constants=len(const_index), instructions=len(instrs), data_words=words)
    return CompiledKernel(name=name, fmt=fmt, uasm=text, graph=g, inputs=inputs_layout, outputs=outputs_layout,
                          counts=counts, cycles=isa.PIPELINE_FILL + len(instrs), lower_bound=lower, bounds=bounds,
                          stats=stats, label=label, out_init=out_init, data_lines=data_lines, text_lines=text_lines)


def _release_bound(ops, memvals, stores, h_avail, L_LD, rules):
    """A tighter lower bound on the instruction count that accounts for release times: for every
    unit, the operations that cannot start before r (their as-soon-as-possible time, from loads at
    cycle 0 and the latencies) need r + (count - 1) * interval + (their smallest height) cycles, and
    symmetrically for the operations whose height is at least h."""
    avail = {n: L_LD for n in memvals}
    groups = {"add": [], "mul": [], "xfn": [], "mem": [], **{u: [] for u in rules}}
    for o in ops:                                  # ops are in topological order
        a = max((avail[s] for s in o.srcs), default=0)
        for d in o.dests:
            avail[d] = a + o.latency
        groups[o.slot].append((a, o.height))
        if o.unit in rules:
            groups[o.unit].append((a, o.height))
    groups["mem"] = [(0, L_LD + h_avail[n]) for n in memvals] + \
        [(avail[n], 1) for n, places in stores.items() for _ in places]
    best = 0
    for name, items in groups.items():
        if not items:
            continue
        ii = rules.get(name, 1)
        for key in (0, 1):
            items.sort(key=lambda x: -x[key])
            cnt, lo = 0, None
            for a, h in items:
                cnt += 1
                other = h if key == 0 else a
                lo = other if lo is None else min(lo, other)
                b = (a + (cnt - 1) * ii + lo) if key == 0 else (lo + (cnt - 1) * ii + h)
                best = max(best, b)
    return best


class _Scheduler:
    def __init__(self, g, ops, consumers, stores, home, memvals, lat, rules, nregs, strategy, wait, spill):
        self.g = g
        self.wait = wait          # (symbol, offset) of a store -> the input node that must be consumed first
        self.spill = spill        # the spill area's symbol
        self.ops = ops
        self.consumers = consumers
        self.stores = {n: list(v) for n, v in stores.items()}
        self.home = dict(home)
        self.memvals = memvals
        self.lat = lat
        self.rules = rules        # unit -> issue interval, for the units whose interval is above 1
        self.nregs = nregs
        self.spill_size = 0
        self.window, self.beta = strategy

    def run(self):
        ops, consumers = self.ops, self.consumers
        L_LD = self.lat["load"]
        nregs = self.nregs
        reserve = max(1, int(nregs * LOAD_RESERVE_FRACTION))
        rem_slot = {"add": 0, "mul": 0, "xfn": 0}
        for o in ops:
            rem_slot[o.slot] += self.rules.get(o.unit, 1)
        remaining = {}
        for n, cs in consumers.items():
            remaining[n] = len(cs) + len(self.stores.get(n, ()))
        pending_prod = [sum(1 for s in set(o.srcs) if s not in self.memvals) for o in ops]
        frontier = {o.index for o in ops if pending_prod[o.index] == 0}
        unissued = len(ops)
        unissued_set = set(range(len(ops)))
        stores_left = sum(len(v) for v in self.stores.values())
        reg_of, ready = {}, {}
        free = set(range(nregs))
        port_a = set()
        unit_free = {}            # unit -> first cycle it accepts an operation (units of self.rules)
        free_spill = []
        spill_of = {}
        instrs = []
        t = 0
        idle = 0
        before = (unissued, stores_left)
        n_spill_st = n_drop = n_reload = 0
        peak = 0
        while unissued or stores_left:
            slots = {}
            freed_now = []
            blocked = False
            # -- compute slots ------------------------------------------------------------------
            # priority: operations that may lie on the critical path (height close to the remaining
            # resource time) by height; the others in trace order (a sequential evaluation order,
            # which keeps few values live)
            mem_left = stores_left + sum(1 for v in self.memvals if v not in reg_of and remaining[v] > 0)
            horizon = max(max(rem_slot.values()), mem_left) - self.window if self.window is not None else -1

            def prio(o, horizon=horizon):
                return (0, -o.height, o.index) if o.height >= horizon else (1, o.order - self.beta * o.height, o.index)
            cand = [ops[i] for i in frontier
                    if all(s in reg_of and ready[s] <= t for s in ops[i].srcs)]
            cand.sort(key=prio)
            for o in cand:
                if o.slot in slots:
                    continue
                land = t + o.latency - 1
                if o.slot == "add" and land in port_a:
                    continue
                if t < unit_free.get(o.unit, 0):
                    continue
                srcs = set(o.srcs)
                frees = [s for s in srcs if remaining[s] == 1]
                if len(free) + len(frees) < len(o.dests):
                    blocked = True
                    continue
                sregs = [reg_of[s] for s in o.srcs]
                for s in srcs:
                    remaining[s] -= 1
                    if remaining[s] == 0:
                        self._release(s, reg_of, free, spill_of, free_spill)
                dregs = []
                for d in o.dests:
                    r = min(free)
                    free.discard(r)
                    reg_of[d] = r
                    ready[d] = t + o.latency
                    dregs.append(r)
                    for c in consumers[d]:
                        pending_prod[c.index] -= 1
                        if pending_prod[c.index] == 0:
                            frontier.add(c.index)
                if o.slot == "add":
                    port_a.add(land)
                if o.unit in self.rules:
                    unit_free[o.unit] = t + self.rules[o.unit]
                frontier.discard(o.index)
                unissued -= 1
                unissued_set.discard(o.index)
                rem_slot[o.slot] -= self.rules.get(o.unit, 1)
                slots[o.slot] = _fmt_op(o, dregs, sregs)
            # -- memory slot -----------------------------------------------------------------------
            store_c = [n for n in self.stores if self.stores[n] and n in reg_of and ready[n] <= t
                       and remaining.get(self.wait.get(self.stores[n][0]), 0) == 0]
            load_c = {}
            for i in frontier:
                o = ops[i]
                missing = [s for s in set(o.srcs) if s not in reg_of]
                if not missing:
                    continue
                urgent = len(missing) == 1
                key = (prio(o), not urgent)
                for s in missing:
                    cur = load_c.get(s)
                    if cur is None or key < cur:
                        load_c[s] = key
            mem = None
            pressure = len(free) <= reserve
            store_c.sort(key=lambda n: (remaining[n] != 1, n))      # stores that free a register first
            if load_c:
                s, (_, not_urgent) = min(load_c.items(), key=lambda kv: (kv[1], kv[0]))
                urgent = not not_urgent
            if store_c and (pressure or not load_c):
                mem = ("st", store_c[0])
            elif load_c:
                # a load that does not complete an operation's operands is held back while few registers
                # are free, unless no operation issues this cycle (the registers would idle anyway)
                if free and (len(free) > reserve or urgent or not slots):
                    mem = ("ld", s)
                elif store_c:
                    mem = ("st", store_c[0])
                else:
                    blocked = True
            if mem is None and free:          # an input that is an output as it is: load it to store it
                copy = [n for n in self.stores if self.stores[n] and n not in reg_of and n in self.home]
                if copy:
                    mem = ("ld", min(copy))
            if mem is not None:
                kind, n = mem
                if kind == "st":
                    sym, off = self.stores[n].pop(0)
                    slots["mem"] = f"st f{reg_of[n]}, [{sym} + {off}]"
                    stores_left -= 1
                    remaining[n] -= 1
                    if remaining[n] == 0:
                        self._release(n, reg_of, free, spill_of, free_spill)
                else:
                    r = min(free)
                    free.discard(r)
                    reg_of[n] = r
                    ready[n] = t + L_LD
                    sym, off = self.home[n]
                    slots["mem"] = f"ld f{r}, [{sym} + {off}]"
                    if n in spill_of:
                        n_reload += 1
            # -- relieve register pressure ----------------------------------------------------------
            if blocked and not free:
                victims = [n for n in reg_of if ready[n] <= t and remaining[n] > 0 and not self.stores.get(n)]
                if victims:
                    def next_use(n):      # the most urgent unissued consumer
                        return min(prio(c) for c in consumers[n] if c.index in unissued_set)
                    v = max(victims, key=lambda n: (next_use(n), n in self.home, n))
                    if v in self.home:
                        r = reg_of.pop(v)
                        freed_now.append(r)
                        n_drop += 1
                    elif "mem" not in slots:
                        if free_spill:
                            k = free_spill.pop()
                        else:
                            k = self.spill_size
                            self.spill_size += 1
                        spill_of[v] = k
                        self.home[v] = (self.spill, k)
                        self.memvals.add(v)
                        r = reg_of.pop(v)
                        slots["mem"] = f"st f{r}, [{self.spill} + {k}]"
                        freed_now.append(r)
                        n_spill_st += 1
            free.update(freed_now)
            peak = max(peak, nregs - len(free))
            instrs.append(slots)
            if (unissued, stores_left) != before:
                idle = 0
                before = (unissued, stores_left)
            else:          # spills and reloads alone are no progress
                idle += 1
                if idle > MAX_IDLE:
                    raise CompileError(f"no progress at cycle {t} with {nregs} registers "
                                       f"({unissued} operations and {stores_left} stores left)")
            t += 1
        return instrs, {"spill_stores": n_spill_st, "drops": n_drop, "reloads": n_reload,
                        "spill_words": self.spill_size, "peak_registers": peak, "registers": nregs}

    def _release(self, n, reg_of, free, spill_of, free_spill):
        r = reg_of.pop(n, None)
        if r is not None:
            free.add(r)
        k = spill_of.pop(n, None)
        if k is not None:
            free_spill.append(k)


def _fmt_op(o, dregs, sregs):
    sfx = ".rne" if o.mnemonic in _ROUNDS else ""
    regs = [f"f{r}" for r in dregs] + [f"f{r}" for r in sregs]
    return f"{o.mnemonic}{sfx} " + ", ".join(regs)


def _words(label, vals, digits, comment=""):
    """``.float`` lines of ``vals`` (8 a line), the first labelled."""
    out = []
    for k in range(0, len(vals), 8):
        lab = f"{label}:" if k == 0 else ""
        body = ", ".join(f"0x{v:0{digits}x}" for v in vals[k:k + 8])
        out.append(f"{lab:<12}.float {body}" + (f"   ; {comment}" if comment and k == 0 else ""))
    return out


def _pool_lines(g, F, const_index, spill_size, prefix):
    """The constant pool (``kconst``, hex bit patterns with their values) and the spill area."""
    digits = F.width // 4
    out = []
    for k, (n, _) in enumerate(sorted(const_index.items(), key=lambda kv: kv[1])):
        lab = f"{prefix}kconst:" if k == 0 else ""
        out.append(f"{lab:<12}.float 0x{float_to_bits(g.extra[n], F):0{digits}x}   ; [{k}] {g.extra[n]!r}")
    if spill_size:
        out.append(f"{prefix + 'spill:':<12}.space {spill_size}")
    return out


def _text_lines(instrs, label):
    """One line per cycle, ``label`` on the first, ``halt`` riding on the last."""
    out = []
    for k, slots in enumerate(instrs):
        parts = [slots[s] for s in ("add", "mul", "xfn", "mem") if s in slots]
        if k == len(instrs) - 1:
            parts.append("halt")
        line = " | ".join(parts) if parts else "nop"
        lab = f"{label}:" if k == 0 else ""
        out.append(f"{lab:<8}{line}")
    if not instrs:
        out.append(f"{label}:  halt")
    return out


def _emit(name, F, inputs_layout, outputs_layout, out_init, data_lines, text_lines, header, counts, bounds,
          lower, refined, cycles):
    digits = F.width // 4
    out = [f"; {line}" for line in header]
    out.append(f"; kernel {name}: generated by the RAP kernel compiler (microasm.kernels); do not edit")
    out.append("; operations: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    out.append(f"; cycles {cycles} (lower bound {lower}: " +
               ", ".join(f"{k} {v}" for k, v in bounds.items()) + f"; with release times {refined})")
    out.append(f".format {F.name}")
    out.append("")
    out.append(".data")
    in_syms = set()
    for iname, (sym, shape) in inputs_layout.items():
        size = int(np.prod(shape)) if shape else 1
        out.append(f"{sym + ':':<12}.space {size}   ; input {iname} {list(shape)}")
        in_syms.add(sym)
    for oname, (sym, shape) in outputs_layout.items():
        if sym in in_syms:
            continue
        out.extend(_words(sym, out_init[sym], digits, f"output {oname} {list(shape)}"))
        if not out_init[sym]:
            out.append(f"{sym + ':':<12}.space 1   ; output {oname} (empty)")
    out.extend(data_lines)
    out.append("")
    out.append(".text")
    out.extend(text_lines)
    return "\n".join(out) + "\n"
