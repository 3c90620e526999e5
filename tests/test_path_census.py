"""benchmarks/path_census.py on a hand-built yosys netlist: the levels of each register-to-register
path, a carry chain counted where it is entered, and the paths between modules."""

import json

from benchmarks import path_census


def _cell(kind, ins, outs):
    conns = {**{p: [b] for p, b in ins.items()}, **{p: [b] for p, b in outs.items()}}
    dirs = {**{p: "input" for p in ins}, **{p: "output" for p in outs}}
    return {"type": kind, "connections": conns, "port_directions": dirs}


def _ff(d, q):
    return _cell("TRELLIS_FF", {"DI": d, "CLK": 99}, {"Q": q})


def _netlist():
    """core.a (bit 2) -> 3 LUT4 -> core.fdiv.x (bit 5); core.fdiv.x -> LUT4 -> carry chain of
    three CCU2C (CIN -> COUT) -> core.fdiv.y (bit 11); core.fdiv.y -> core.fdiv.z directly; the
    wrapper's ``wrap_out`` behind a LUT4 of core.fdiv.z and core.a's first LUT."""
    core = {
        "ffa": _ff(1, 2), "l1": _cell("LUT4", {"A": 2}, {"Z": 3}), "l2": _cell("LUT4", {"A": 3}, {"Z": 4}),
        "l3": _cell("LUT4", {"A": 4, "B": 2}, {"Z": 20}),
    }
    fdiv = {
        "ffx": _ff(20, 5), "l4": _cell("LUT4", {"A": 5}, {"Z": 6}),
        "c1": _cell("CCU2C", {"A0": 6, "CIN": 30}, {"COUT": 7}), "c2": _cell("CCU2C", {"CIN": 7}, {"COUT": 8}),
        "c3": _cell("CCU2C", {"CIN": 8}, {"S0": 9}), "ffy": _ff(9, 11), "ffz": _ff(11, 12),
    }
    cells = {**core, **fdiv, "wrap": _ff(13, 14), "lw": _cell("LUT4", {"A": 12, "B": 3}, {"Z": 13})}
    names = {"core.a": 2, "core.fdiv.x": 5, "core.fdiv.y": 11, "core.fdiv.z": 12, "wrap_out": 14}
    netnames = {n: {"bits": [b], "hide_name": 0, "attributes": {"hdlname": n.replace(".", " ")}}
                for n, b in names.items()}
    return {"modules": {"top": {"attributes": {"top": 1}, "cells": cells, "netnames": netnames}}}


def _paths():
    census = path_census.Census(_netlist(), module_depth=2)
    return census, {(end, g): lv for lv, _src, g, end in census.paths()}


def test_levels_per_endpoint_and_start_module():
    census, paths = _paths()
    assert paths[("core.fdiv.x", "core")] == 3          # the longer of the two paths from core.a
    assert paths[("core.fdiv.y", "core.fdiv")] == 2     # one LUT4, then the chain entered once
    assert ("core.fdiv.z", "core.fdiv") not in paths    # a wire: no level
    assert census.group("core.fdiv.x") == "core.fdiv" and census.group("core.a") == "core"
    assert census.group("core.fdiv_tag.valid") == "core" and census.group("wrap_out") == ""
    assert paths[("wrap_out", "core.fdiv")] == 1 and paths[("wrap_out", "core")] == 2


def test_report_lists_the_path_between_modules(capsys, tmp_path):
    f = tmp_path / "top.json"
    f.write_text(json.dumps(_netlist()))
    assert path_census.main([str(f), "--top", "5"]) == 0
    out = capsys.readouterr().out
    assert "3  core.fdiv <- core: core.fdiv.x <- core.a" in out
    assert "2  core.fdiv.y <- core.fdiv.x" in out


def test_bad_input_is_one_line_and_status_2(capsys, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert path_census.main([str(bad)]) == 2
    assert path_census.main([str(tmp_path / "missing.json")]) == 2
    assert path_census.main([str(bad), "--top", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("path_census: error:") for line in err)
