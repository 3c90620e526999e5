"""A census of the register-to-register paths of a yosys ECP5 netlist by logic levels: for every
flip-flop (and block-RAM input) the longest combinational path into it (LUT4, PFUMX, L6MUX21,
a MULT18X18D and a distributed-RAM read one level each, a carry chain one where it is entered) and
the register it starts at, also the longest one that starts in another module (a path between a
unit and the core, which crosses the chip when the two are placed apart).  Used on the
``top.json`` that ``microasm synth`` leaves in its build folder, e.g.

    python -m benchmarks.path_census sim_out/synth/core-binary32-LFE5U-85F/top.json

prints a histogram of the endpoints by depth, the deepest endpoints (grouped by register name)
and the deepest paths between modules (a module is a net's ``hdlname`` path, at most
``--module-depth`` name components: ``core.fdiv`` at 2).  The synthesis wrapper's output registers
(``wrap_q``, one per output bit; ``sout`` behind their XOR) are endpoints like any other."""

import argparse
import re
import sys
from collections import Counter

from benchmarks.bram_depth import LOGIC, _module, run_on_netlist

# cells through which a path continues: (type, input ports that reach the outputs; None: all)
THROUGH = {t: None for t in LOGIC} | {"MULT18X18D": None, "TRELLIS_DPR16X4": ("RAD",)}


def _is_output(cell, port):
    return cell["port_directions"].get(port) == "output"


# the suffixes yosys' techmapping builds net names from (``x_TRELLIS_FF_Q_3_DI_LUT4_Z_D``): a net
# keeps such a name of a cell it no longer drives, so a register's own name is one without them
_MAPPED = re.compile(r"_(TRELLIS_FF|LUT4|PFUMX|L6MUX21|CCU2C|DPR16X4|DP16KD|MULT18X18D)_")


def _net_names(mod):
    """{bit: name}: of a bit's visible names, one without techmap suffixes if it has one, the
    shortest of those."""
    names = {}
    for name, n in mod.get("netnames", {}).items():
        key = (n.get("hide_name", 0), bool(_MAPPED.search(name)), len(name))
        for b in n["bits"]:
            if isinstance(b, int) and (b not in names or key < names[b][0]):
                names[b] = (key, name)
    return {b: name for b, (_key, name) in names.items()}


def _reg_name(names, bit, cname):
    name = names.get(bit, cname)
    return re.sub(r"(_TRELLIS_FF_Q.*|\[\d+\])$", "", name)


class Census:
    """The longest path into every endpoint bit, by start module (:meth:`paths`)."""

    def __init__(self, netlist, module_depth=2):
        self.mod = _module(netlist)
        self.names = _net_names(self.mod)
        self.depth_k = module_depth
        self.driver = {}
        for cname, c in self.mod["cells"].items():
            for port, bits in c["connections"].items():
                if _is_output(c, port):
                    for b in bits:
                        if isinstance(b, int):
                            self.driver[b] = (cname, c)
        self.memo = {}
        self.modules = {".".join(n["attributes"]["hdlname"].split()[:-1])
                        for n in self.mod.get("netnames", {}).values() if "hdlname" in n.get("attributes", {})}

    def group(self, name):
        """The module of register ``name``: the longest module path (by the ``hdlname`` that
        yosys' flatten leaves on the nets: ``core fdiv i_a``) that it starts with, at most
        ``module_depth`` components; "" for the wrapper's own registers."""
        parts = name.split(".")
        for k in range(min(self.depth_k, len(parts) - 1), 0, -1):
            if ".".join(parts[:k]) in self.modules:
                return ".".join(parts[:k])
        return ""

    def _inputs(self, c):
        """[(input bit, levels it adds)]: a carry chain's CIN -> COUT adds none (the carry path is
        about a tenth of a LUT; a chain counts as one level, where it is entered)."""
        ports = THROUGH[c["type"]]
        return [(b, 0 if p == "CIN" else 1) for p, bits in c["connections"].items() if not _is_output(c, p)
                and (ports is None or p.startswith(ports)) for b in bits if isinstance(b, int)]

    def arrival(self, bit):
        """{start module: (levels, start register)} of the longest paths that end at net ``bit``."""
        stack, memo = [bit], self.memo
        while stack:
            b = stack[-1]
            if b in memo:
                stack.pop()
                continue
            drv = self.driver.get(b)
            if drv is None or drv[1]["type"] not in THROUGH:
                name = _reg_name(self.names, b, drv[0] if drv else str(b))
                memo[b] = {self.group(name): (0, name)}
                stack.pop()
                continue
            ins = self._inputs(drv[1])
            todo = [i for i, _w in ins if i not in memo]
            if todo:
                stack.extend(todo)
                continue
            best = {}
            for i, w in ins:
                for g, (lv, src) in memo[i].items():
                    if lv + w > best.get(g, (-1, ""))[0]:
                        best[g] = (lv + w, src)
            memo[b] = best
            stack.pop()
        return memo[bit]

    def paths(self):
        """[(levels, start register, start module, end register)] per endpoint register and
        start module: the longest path from that module into the register."""
        best = {}
        for cname, c in self.mod["cells"].items():
            if c["type"] in THROUGH and c["type"] != "TRELLIS_DPR16X4":
                continue
            q = next((b for p, bits in c["connections"].items() if _is_output(c, p)
                      for b in bits if isinstance(b, int)), None)
            end = _reg_name(self.names, q, cname) if q is not None else cname
            ports = ("RAD",) if c["type"] == "TRELLIS_DPR16X4" else ()
            for p, bits in c["connections"].items():
                if _is_output(c, p) or (ports and p.startswith(ports)):
                    continue
                for b in bits:
                    if isinstance(b, int):
                        for g, (lv, src) in self.arrival(b).items():
                            if lv > best.get((end, g), (0,))[0]:
                                best[(end, g)] = (lv, src, g, end)
        return sorted(best.values(), key=lambda t: -t[0])


def report(paths, group, top):
    """The census's text: histogram, deepest endpoints, deepest paths between modules."""
    deepest = {}
    for lv, src, g, end in paths:
        if lv > deepest.get(end, (0,))[0]:
            deepest[end] = (lv, src, g, end)
    hist = Counter(t[0] for t in deepest.values())
    lines = ["levels  endpoints (register names)"]
    lines += [f"{lv:6d}  {n}" for lv, n in sorted(hist.items(), reverse=True)]
    lines += ["", "deepest endpoints: levels  end <- start"]
    lines += [f"{lv:3d}  {end} <- {src}" for lv, src, _g, end in sorted(deepest.values(), key=lambda t: -t[0])[:top]]
    cross = {}
    for lv, src, g, end in paths:                 # per endpoint, its deepest path from another module
        if g != group(end) and lv > cross.get(end, (0,))[0]:
            cross[end] = (lv, src, g, end)
    lines += ["", "deepest paths between modules: levels  end module <- start module: end <- start"]
    lines += [f"{lv:3d}  {group(end) or '(top)'} <- {g or '(top)'}: {end} <- {src}"
              for lv, src, g, end in sorted(cross.values(), key=lambda t: -t[0])[:top]]
    return "\n".join(lines)


def _census_text(netlist, args):
    census = Census(netlist, args.module_depth)
    return report(census.paths(), census.group, args.top)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("netlist", help="yosys write_json netlist (top.json of a microasm synth build folder)")
    ap.add_argument("--module-depth", type=int, default=2, help="name components that form a module (default 2)")
    ap.add_argument("--top", type=int, default=20, help="lines per list (default 20)")
    args = ap.parse_args(argv)
    if args.module_depth < 1 or args.top < 1:
        print("path_census: error: --module-depth and --top must be at least 1", file=sys.stderr)
        return 2
    text, status = run_on_netlist("path_census", args.netlist, lambda n: _census_text(n, args))
    if status:
        return status
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
