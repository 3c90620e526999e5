"""Logic levels behind a block RAM in a yosys ECP5 netlist: for every flip-flop (and block-RAM
input) that a combinational path from the chosen DP16KD outputs reaches, the number of cells on
the longest such path (LUT4, PFUMX, L6MUX21, CCU2C each count one level, as in nextpnr's path
reports).  Used on the ``top.json`` that ``microasm synth`` leaves in its build folder, e.g.

    python -m benchmarks.bram_depth sim_out/synth/core-binary32-LFE5U-85F/top.json --ram ucode

prints the deepest endpoints (grouped by register name) behind the microcode memory."""

import argparse
import json
import re
import sys
from collections import defaultdict

LOGIC = {"LUT4", "PFUMX", "L6MUX21", "CCU2C"}
OUTPUTS = {"Z", "S0", "S1", "COUT", "OFX"}


def _module(netlist):
    mods = netlist["modules"]
    tops = [m for m in mods.values() if m.get("attributes", {}).get("top")]
    return tops[0] if tops else max(mods.values(), key=lambda m: len(m.get("cells", {})))


def _net_names(mod):
    names = {}
    for name, n in mod.get("netnames", {}).items():
        for b in n["bits"]:
            if isinstance(b, int) and (b not in names or n.get("hide_name", 0) == 0):
                names[b] = name
    return names


def depths(netlist, ram):
    """{endpoint name: levels} for the endpoints behind the DP16KD cells whose name contains ``ram``."""
    mod = _module(netlist)
    drivers, sinks = {}, defaultdict(list)
    for cname, c in mod["cells"].items():
        for port, bits in c["connections"].items():
            out = c["port_directions"].get(port) == "output"
            for b in bits:
                if isinstance(b, int):
                    (drivers.__setitem__(b, (cname, c)) if out else sinks[b].append((cname, c, port)))
    level = {}
    start = [b for cname, c in mod["cells"].items() if c["type"] == "DP16KD" and ram in cname
             for port, bits in c["connections"].items() if c["port_directions"].get(port) == "output"
             for b in bits if isinstance(b, int)]
    frontier = {b: 0 for b in start}
    ends = {}
    names = _net_names(mod)
    while frontier:
        nxt = {}
        for b, lv in frontier.items():
            for cname, c, _port in sinks[b]:
                if c["type"] in LOGIC:
                    for p, bits in c["connections"].items():
                        if p in OUTPUTS or c["port_directions"].get(p) == "output":
                            for ob in bits:
                                if isinstance(ob, int) and level.get(ob, -1) < lv + 1:
                                    level[ob] = nxt[ob] = lv + 1
                else:
                    q = c["connections"].get("Q", [None])[0]
                    key = re.sub(r"(_TRELLIS_FF_Q.*|\[\d+\])$", "", names.get(q, cname)) if q is not None else cname
                    ends[key] = max(ends.get(key, 0), lv)
        frontier = nxt
    return ends


def run_on_netlist(tool, path, analyse):
    """``analyse(netlist)`` on the yosys JSON netlist at ``path``; (result, None), or (None, 2)
    after a one-line error on stderr (a missing or malformed file)."""
    try:
        with open(path) as f:
            return analyse(json.load(f)), None
    except (OSError, ValueError, KeyError) as exc:
        print(f"{tool}: error: {exc}", file=sys.stderr)
        return None, 2


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("netlist", help="yosys write_json netlist (top.json of a microasm synth build folder)")
    ap.add_argument("--ram", default="ucode", help="part of the DP16KD cell names (default ucode)")
    ap.add_argument("--top", type=int, default=15, help="endpoints to list (default 15)")
    args = ap.parse_args(argv)
    ends, status = run_on_netlist("bram_depth", args.netlist, lambda n: depths(n, args.ram))
    if status:
        return status
    if not ends:
        print(f"bram_depth: error: no DP16KD output named *{args.ram}* drives anything", file=sys.stderr)
        return 2
    for name, lv in sorted(ends.items(), key=lambda kv: -kv[1])[:args.top]:
        print(f"{lv:3d}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
