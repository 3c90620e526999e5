"""The ULX3S board top and ``microasm build``: the Amaranth build plan (pins, script with the
yowasp tools' relative paths), and the command's misuse and missing-tool errors.  The bitstream
build itself takes tens of minutes on the 2-core machine: it is the slow ``fpga`` test."""

import os

import pytest

from microasm.cli import main
from rtl import isa
from rtl.boards import ulx3s


def test_build_plan_has_bridge_pins_and_relative_script(tmp_path):
    plan = ulx3s.platform("LFE5U-25F").build(ulx3s.ULX3STop("binary32", 16, 32), name=ulx3s.NAME,
                                             build_dir=str(tmp_path), do_build=False)
    plan.extract(str(tmp_path))
    lpf = (tmp_path / f"{ulx3s.NAME}.lpf").read_text()
    for pin in ("M1", "L4", "G2", "B2"):          # uart rx, uart tx, clk25, led 0
        assert f'"{pin}"' in lpf, pin
    script = (tmp_path / f"build_{ulx3s.NAME}.sh").read_text()
    assert "--25k" in script and "/" not in script.split("set -e", 1)[1].replace("#!/bin/sh", "")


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
        pytest.skip("a full-core bitstream build takes about an hour on 2 cores: opt in with RAP_BITSTREAM=1")
    if ulx3s.missing_tools():
        pytest.skip(f"{', '.join(ulx3s.missing_tools())} not installed (pip install 'rap[fpga]')")
    bit, _ = ulx3s.build(tmp_path / "b", device="LFE5U-85F", ucode_depth=isa.DEFAULT_UCODE_DEPTH,
                         dmem_depth=isa.DEFAULT_DMEM_DEPTH)
    assert bit.stat().st_size > 100_000
