"""The ULX3S board top and ``microasm build``: the Amaranth build plan (pins, script with the
yowasp tools' relative paths), and the command's misuse and missing-tool errors.  The bitstream
build itself takes about 75 minutes on the 2-core machine: it is the slow, opt-in ``fpga`` test."""

import json
import os

import pytest

from microasm import cmd_build
from microasm.cli import main
from rtl import isa, synth
from rtl.boards import ulx3s


def _fake_tools(ran, fmax):
    """A stand-in for ``ulx3s._run_step``: records each tool line and writes what the tool would
    (yosys' stat, nextpnr's report with an achieved clock of ``fmax`` MHz, the bitstream)."""
    def run_step(step, line, build_dir, nice):
        ran.append((step, line))
        if step == "yosys":
            (build_dir / ulx3s.STAT).write_text(json.dumps({"design": {"num_cells_by_type": {"LUT4": 7, "CCU2C": 2}}}))
            (build_dir / f"{ulx3s.NAME}.rpt").write_text("mapping memory rap.ucode.mem via $__ECP5_DP16KD_\n")
        elif step == "nextpnr":
            (build_dir / ulx3s.REPORT).write_text(json.dumps({
                "fmax": {"$glbnet$clk25_0__io": {"achieved": fmax, "constraint": 25.0}},
                "utilization": {"TRELLIS_COMB": {"used": 9, "available": 24288}}}))
        else:
            (build_dir / f"{ulx3s.NAME}.bit").write_bytes(b"bit")
        return 1.0
    return run_step


@pytest.mark.slow
def test_build_plan_has_bridge_pins_and_relative_script(tmp_path, monkeypatch):
    ran = []
    monkeypatch.setattr(ulx3s, "_run_step", _fake_tools(ran, 30.0))
    made = ulx3s.build(tmp_path, device="LFE5U-25F", ucode_depth=16, dmem_depth=32,
                       synth_options="-noflatten -nowidelut", pnr_options="--seed 3")
    lpf = (tmp_path / f"{ulx3s.NAME}.lpf").read_text()
    for pin in ("M1", "L4", "G2", "B2"):          # uart rx, uart tx, clk25, led 0
        assert f'"{pin}"' in lpf, pin
    script = (tmp_path / f"build_{ulx3s.NAME}.sh").read_text()
    assert "--25k" in script and "/" not in script.split("set -e", 1)[1].replace("#!/bin/sh", "")
    assert [step for step, _ in ran] == list(ulx3s.STEPS)
    ys = (tmp_path / f"{ulx3s.NAME}.ys").read_text()
    halves = [x.strip() for x in ys.splitlines() if x.strip().startswith("synth_ecp5")]
    assert len(halves) == 2 and all("-noflatten -nowidelut" in x for x in halves)
    assert halves[0].index(synth.TO_MEMORY_MAP) and halves[1].endswith(synth.FROM_MEMORY_MAP)
    assert all(c in ys for c in synth.no_rw_check_commands())
    assert "--seed 3" in ran[1][1] and f"--report {ulx3s.REPORT}" in ran[1][1]
    assert made.seconds == {step: 1.0 for step in ulx3s.STEPS} and made.cells["LUT4"] == 7
    lines = cmd_build.summary(made, "LFE5U-25F")
    assert "LUT cells 11 " in lines[1] and lines[-2].endswith(": met") and "DP16KD" in lines[-1]


def test_build_summary_says_when_the_board_clock_is_missed():
    report = {"fmax": 24.0, "constraint": 25.0, "utilisation": {}, "path": None}
    made = ulx3s.BoardBuild(bitstream=None, seconds={"yosys": 2.0}, cells={"LUT4": 1, "CCU2C": 0, "DPR16X4": 0},
                            report=report, memories=[])
    assert cmd_build.summary(made, "LFE5U-12F")[-1].endswith("NOT met")


def test_build_tool_failure_is_one_line(monkeypatch, capsys):
    def fail(*args, **kwargs):
        raise RuntimeError("board build: nextpnr failed (status 255) after 9 s: ERROR: Max frequency not met")
    monkeypatch.setattr(ulx3s, "missing_tools", lambda: [])
    monkeypatch.setattr(ulx3s, "build", fail)
    assert main(["build", "--board", "ulx3s", "--synth-options", "", "--pnr-options", "--seed 2"]) == 2
    err = capsys.readouterr().err
    assert "nextpnr failed" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv, message", [
    (["build", "--board", "ulx3s", "--device", "LFE5U-99F"], "unknown device"),
    (["build", "--board", "ulx3s", "--ucode-depth", "1000"], "power of two"),
    (["build", "--board", "ulx3s", "--baud", "3000000"], "off by"),
    (["build", "--board", "nexys"], "invalid choice"),
])
def test_build_misuse(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_build_missing_tools(monkeypatch, capsys):
    monkeypatch.setattr(ulx3s, "missing_tools", lambda: ["yowasp-ecppack"])
    assert main(["build", "--board", "ulx3s"]) == 2
    err = capsys.readouterr().err
    assert "yowasp-ecppack not found" in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.fpga
def test_board_bitstream(tmp_path):
    if os.environ.get("RAP_BITSTREAM") != "1":
        pytest.skip("a full-core bitstream build takes about 75 min on 2 cores: opt in with RAP_BITSTREAM=1")
    if ulx3s.missing_tools():
        pytest.skip(f"{', '.join(ulx3s.missing_tools())} not installed (pip install 'rap[fpga]')")
    made = ulx3s.build(tmp_path / "b", device="LFE5U-85F", ucode_depth=isa.DEFAULT_UCODE_DEPTH,
                       dmem_depth=isa.DEFAULT_DMEM_DEPTH)
    assert made.bitstream.stat().st_size > 100_000
    assert made.report["fmax"] >= made.report["constraint"]
