"""Host sessions (microasm.host): the same calls on the ISS, the Amaranth simulator and Verilator
give the same bits, cycle counts, halt reasons and flags as each other and as the one-shot path
(microasm.engines.run_image); state persists across calls; faults, hangs and a crashed harness
are clear errors and (faults, hangs) leave the session usable."""

import dataclasses
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from microasm.assembler import assemble_file
from microasm.engines import EngineError, run_image
from microasm.host import BusTransport, PipeTransport, Session, SessionFault, decode, encode, host_command
from rtl import isa
from rtl.isa import CSR, HaltReason, RoundingMode

from .conftest import EXAMPLES

ASM = Path(__file__).resolve().parent / "asm"
STATE = ASM / "host_state.uasm"
F32 = np.float32


def data_symbols(img):
    return [n for n, s in img.symbols.items() if s.section == "data"]


def one_shot(img, writes, entry, engine="iss", **kw):
    """The one-shot path on an image whose initial data holds ``writes`` (name -> bits)."""
    data = list(img.data) + [0] * (img.dmem_depth - len(img.data))
    for name, bits in writes.items():
        s = img.symbols[name]
        data[s.address:s.address + s.size] = [int(b) for b in bits]
    pc = img.symbols[entry].address
    img2 = dataclasses.replace(img, data=data, entry=pc)
    return run_image(img2, engine, rounding=kw.get("rounding", RoundingMode.RNE), ftz=kw.get("ftz", False),
                     cycle_limit=kw.get("cycle_limit", 0))


def session_run(img, engine, writes, entry):
    """One call of ``entry`` after ``writes``; (CallResult, every data symbol's bits)."""
    with Session(img, engine) as s:
        for name, bits in writes.items():
            s.write_bits(name, bits)
        r = s.call(entry, outputs=data_symbols(img))
    return r


def random_writes(img, rng):
    """Random binary32 inputs for every data symbol of more than one word."""
    F = img.fmt
    return {n: encode(rng.standard_normal(s.size), F) for n, s in img.symbols.items()
            if s.section == "data" and s.size > 1}


EXAMPLE_FILES = sorted(p.name for p in EXAMPLES.glob("*.uasm"))


@pytest.mark.parametrize("engine", ["iss", "verilator"])
@pytest.mark.parametrize("example", EXAMPLE_FILES)
def test_examples_match_one_shot(example, engine):
    img = assemble_file(EXAMPLES / example)
    entry = next(n for n, s in img.symbols.items() if s.section == "text" and s.address == img.entry)
    writes = random_writes(img, np.random.default_rng(len(example)))
    ref = one_shot(img, writes, entry)
    r = session_run(img, engine, writes, entry)
    assert (r.cycles, r.halt_reason, r.halt_pc, r.flags) == (ref.cycles, ref.halt_reason, ref.halt_pc, ref.flags)
    for name in data_symbols(img):
        s = img.symbols[name]
        assert r.bits[name].tolist() == ref.dmem[s.address:s.address + s.size], name
        assert np.array_equal(r.outputs[name], decode(r.bits[name], img.fmt), equal_nan=True)


@pytest.mark.slow
@pytest.mark.parametrize("example", EXAMPLE_FILES)
def test_example_amaranth_matches_one_shot(example):
    img = assemble_file(EXAMPLES / example)
    entry = next(n for n, s in img.symbols.items() if s.section == "text" and s.address == img.entry)
    ref = one_shot(img, {}, entry)
    r = session_run(img, "amaranth", {}, entry)
    assert (r.cycles, r.halt_reason, r.halt_pc, r.flags) == (ref.cycles, ref.halt_reason, ref.halt_pc, ref.flags)
    for name in data_symbols(img):
        s = img.symbols[name]
        assert r.bits[name].tolist() == ref.dmem[s.address:s.address + s.size], name


# ---------------------------------------------------------------------------------------------
# A program with several entries and state in memory (tests/asm/host_state.uasm)
# ---------------------------------------------------------------------------------------------

def script(s):
    """A fixed sequence of calls, faults included; the record of everything observable."""
    rec = []

    def note(r):
        rec.append((r.cycles, int(r.halt_reason), r.halt_pc, r.flags, {k: v.tolist() for k, v in r.bits.items()}))

    note(s.call("init", inputs={"x": 2.0}, outputs=["acc", "calls"]))
    for x in (1.0, -0.3, 1e-3):
        note(s.call("step", inputs={"x": x}, outputs=["y", "acc", "calls"]))
    note(s.call("peek", outputs=["reg20"]))
    for entry, kw, reason in (("spin", {"cycle_limit": 77}, HaltReason.CYCLE_LIMIT),
                              ("bad", {}, HaltReason.RET_UNDERFLOW)):
        with pytest.raises(SessionFault) as e:
            s.call(entry, **kw)
        f = e.value
        assert f.entry == entry and f.halt_reason == reason
        assert entry in str(f) and reason.name in str(f)
        rec.append((f.cycles, int(f.halt_reason), f.halt_pc, f.flags))
    s.write("gain", [0.25])
    note(s.call("step", inputs={"x": 0.5}, outputs=["y", "acc", "calls"]))
    rec.append(s.read_bits("acc").tolist())
    return rec


def expected_state():
    """acc, calls and y after init(2.0) and steps, in binary32 with numpy (one rounding per op)."""
    acc, calls, gain, decay = F32(2.0), F32(0), F32(0.5), F32(0.75)
    ys = []
    for x in (1.0, -0.3, 1e-3):
        acc = F32(F32(acc * decay) + F32(x))
        calls = F32(calls + F32(1))
        ys.append((F32(gain * acc), acc, calls))
    return ys


def test_state_iss_values():
    img = assemble_file(STATE)
    with Session(img, "iss") as s:
        rec = script(s)
    for (_, reason, _, _, bits), (y, acc, calls) in zip(rec[1:4], expected_state()):
        assert reason == HaltReason.HALT
        assert bits == {"y": [int(F32(y).view(np.uint32))], "acc": [int(acc.view(np.uint32))],
                        "calls": [int(calls.view(np.uint32))]}
    assert rec[4][4]["reg20"] == [int(F32(0.5).view(np.uint32))]     # f20, left by init
    assert rec[5][0] == 77                                              # CYCLE_LIMIT counts exactly N
    # the first call equals the one-shot path
    ref = one_shot(img, {"x": encode([2.0], img.fmt)}, "init")
    assert rec[0][:4] == (ref.cycles, int(ref.halt_reason), ref.halt_pc, ref.flags)


@pytest.mark.parametrize("engine", ["amaranth", "verilator"])
def test_state_engines_agree(engine):
    img = assemble_file(STATE)
    with Session(img, "iss") as s:
        want = script(s)
    with Session(img, engine) as s:
        got = script(s)
    assert got == want


def test_first_call_of_each_entry_matches_one_shot():
    img = assemble_file(STATE)
    for entry in ("init", "step"):
        w = {"x": encode([1.5], img.fmt)}
        ref = one_shot(img, w, entry)
        r = session_run(img, "iss", w, entry)
        assert (r.cycles, r.halt_pc, r.flags) == (ref.cycles, ref.halt_pc, ref.flags)


class Recorder(BusTransport):
    """A transport that passes every batch on to another and keeps it."""

    def __init__(self, inner):
        self.inner, self.name, self.zeroed = inner, inner.name, inner.zeroed
        self.batches = []

    def execute(self, ops):
        self.batches.append(list(ops))
        return self.inner.execute(ops)

    def close(self):
        self.inner.close()


def region_of(addr):
    for name, (base, bits) in isa.HOST_REGION.items():
        if base <= addr < base + (1 << bits):
            return name, addr - base
    raise AssertionError(f"address {addr:#x} is in no host region")


def test_bus_traffic_verilator():
    """A call is one batch (one pipe round trip) of host-bus operations: data-window writes and
    reads, CSR writes of CYCLE_LIMIT/START_PC/CTRL, CSR reads of STATUS/CYCLES/HALT_PC/FLAGS."""
    img = assemble_file(STATE)
    rec = Recorder(PipeTransport(host_command(img.fmt)))
    with Session(img, rec) as s:
        assert s.engine == "verilator"
        load = rec.batches[0]
        assert {region_of(op[1])[0] for op in load if op[0] in "wW"} == {"ucode", "dmem", "csr"}
        for k in range(3):
            n = len(rec.batches)
            r = s.call("step", inputs={"x": 1.0}, outputs=["y", "acc"], cycle_limit=1000 + k)
            assert r.halt_reason == HaltReason.HALT and len(rec.batches) == n + 1
            ops = rec.batches[-1]
            csr_w = [CSR(region_of(op[1])[1]) for op in ops if op[0] == "w"]
            assert csr_w == [CSR.CYCLE_LIMIT, CSR.START_PC, CSR.CTRL]
            csr_r = [CSR(region_of(op[1])[1]) for op in ops if op[0] == "r"]
            assert csr_r == [CSR.STATUS, CSR.CYCLES, CSR.HALT_PC, CSR.FLAGS]
            bursts = [(op[0], region_of(op[1])) for op in ops if op[0] in "WR"]
            addr = {n: img.symbols[n].address << 1 for n in ("x", "y", "acc")}
            assert bursts == [("W", ("dmem", addr["x"])), ("R", ("dmem", addr["y"])), ("R", ("dmem", addr["acc"]))]
            assert [op[0] for op in ops].count("g") == 1


def test_hang_aborted_and_session_usable_verilator():
    img = assemble_file(STATE)
    budget = 5000
    with Session(img, "verilator", max_cycles=budget) as s:
        s.call("init", inputs={"x": 2.0})
        with pytest.raises(SessionFault) as e:
            s.call("spin")
        f = e.value
        assert f.halt_reason == HaltReason.ABORT and "spin" in str(f) and f"{budget} cycles" in str(f)
        assert f.cycles >= budget and f.halt_pc == img.symbols["spin"].address
        r = s.call("step", inputs={"x": 1.0}, outputs=["y", "calls"])
    y, _, calls = expected_state()[0]
    assert r.outputs["y"].tolist() == [float(y)] and r.outputs["calls"].tolist() == [float(calls)]


def test_hang_on_iss_is_an_abort():
    img = assemble_file(STATE)
    with Session(img, "iss", max_cycles=300) as s:
        with pytest.raises(SessionFault) as e:
            s.call("spin")
        assert e.value.halt_reason == HaltReason.ABORT and e.value.cycles == 300
        assert s.call("init", inputs={"x": 1.0}).halt_reason == HaltReason.HALT


@pytest.mark.parametrize("sig", [signal.SIGSEGV, signal.SIGKILL], ids=["SIGSEGV", "SIGKILL"])
def test_crashed_harness_is_an_engine_error(sig):
    img = assemble_file(STATE)
    s = Session(img, "verilator", timeout=10)
    s.call("init", inputs={"x": 2.0})
    os.kill(s._b.t.proc.pid, sig)
    with pytest.raises(EngineError, match=sig.name):
        s.call("step", inputs={"x": 1.0}, outputs=["y"])
    with pytest.raises(EngineError):       # and stays failed, it does not hang
        s.read("acc")
    s.close()


def test_silent_harness_times_out():
    img = assemble_file(STATE)
    s = Session(img, "verilator", timeout=1.0)
    os.kill(s._b.t.proc.pid, signal.SIGSTOP)
    try:
        with pytest.raises(EngineError, match="no answer within 1 s"):
            s.call("init", inputs={"x": 2.0})
    finally:
        s.close()
    assert s._b.t.proc.poll() is not None


def vcd_session(tmp_path, engine):
    img = assemble_file(STATE)
    vcd = tmp_path / "w" / "host.vcd"
    with Session(img, engine, vcd=vcd) as s:
        s.call("init", inputs={"x": 2.0})
        y = s.call("step", inputs={"x": 1.0}, outputs=["y"]).outputs["y"]
    assert y.tolist() == [float(expected_state()[0][0])]
    text = vcd.read_text()
    assert "$enddefinitions" in text and "bus_addr" in text and "done" in text
    return vcd


def test_vcd_verilator(tmp_path):
    vcd_session(tmp_path, "verilator")


@pytest.mark.slow
def test_vcd_amaranth(tmp_path):
    assert vcd_session(tmp_path, "amaranth").with_suffix(".gtkw").exists()


def test_bad_arguments():
    img = assemble_file(STATE)
    with pytest.raises(ValueError, match="unknown engine 'gpu'"):
        Session(img, "gpu")
    with pytest.raises(ValueError, match="unknown rounding mode 'up'"):
        Session(img, "iss", rounding="up")
    with pytest.raises(ValueError, match="vcd needs"):
        Session(img, "iss", vcd="x.vcd")
    with pytest.raises(ValueError, match="cycle_limit"):
        Session(img, "iss", cycle_limit=-1)
    with Session(img, "iss") as s:
        with pytest.raises(ValueError, match="unknown entry point .*'acc'"):
            s.call("acc")
        with pytest.raises(ValueError, match="unknown data symbol 'init'"):
            s.write("init", [1.0])
        with pytest.raises(ValueError, match="holds 1 words, got 2"):
            s.call("step", inputs={"x": [1.0, 2.0]})
        with pytest.raises(ValueError, match="overflows binary32"):
            s.write("x", [1e39])
        with pytest.raises(ValueError, match="fit in 32 bits"):
            s.write_bits("x", [1 << 32])
    with pytest.raises(RuntimeError, match="closed"):
        s.read("x")


@pytest.mark.parametrize("engine", ["iss", "verilator"])
def test_rounding_and_ftz_reach_the_engine(engine):
    """MODE is written once at open: the same calls under RNE, RTZ and fast mode give the one-shot
    path's bits, and differ where they must."""
    img = assemble_file(STATE)
    out = {}
    for rm, ftz, x in (("rne", False, 0.1), ("rtz", False, 0.1), ("rne", False, 1e-39), ("rne", True, 1e-39)):
        with Session(img, engine, rounding=rm, ftz=ftz) as s:
            s.call("init", inputs={"x": x})
            r = s.call("step", inputs={"x": x}, outputs=["acc"])
        w = {"x": encode([x], img.fmt), "acc": encode([x], img.fmt)}
        ref = one_shot(img, w, "step", rounding=RoundingMode[rm.upper()], ftz=ftz)
        assert r.bits["acc"].tolist() == [ref.dmem[img.symbols["acc"].address]] and r.flags == ref.flags
        out[rm, ftz, x] = r.bits["acc"].tolist()
    assert out["rne", False, 0.1] != out["rtz", False, 0.1]
    assert out["rne", False, 1e-39] != out["rne", True, 1e-39] == [0]


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["amaranth", "verilator"])
def test_state_binary64(engine):
    img = assemble_file(STATE, fmt="binary64")
    assert img.fmt.width == 64
    with Session(img, "iss") as s:
        want = script(s)
    with Session(img, engine) as s:
        got = script(s)
    assert got == want


def test_encoding():
    F32F, F64F = isa.FORMATS["binary32"], isa.FORMATS["binary64"]
    x = np.array([0.1, -2.5, np.inf, 1e-45])
    assert encode(x, F32F).tolist() == [int(v) for v in x.astype(F32).view(np.uint32)]
    assert decode(encode(x, F64F), F64F).tolist() == x.tolist()
    assert decode(encode(x, F32F), F32F).tolist() == x.astype(F32).astype(np.float64).tolist()



def test_transport_operations():
    """The BusTransport primitives on their own: CSR and data-window accesses by isa address."""
    fmt = isa.FORMATS["binary32"]
    t = PipeTransport(host_command(fmt))
    try:
        assert t.read(isa.HOST_REGION["csr"][0] | CSR.ID) == isa.MAGIC | fmt.width
        base = isa.HOST_REGION["dmem"][0]
        t.write_burst(base | (5 << 1), 2, [7, 8, 9])
        assert t.read_burst(base | (4 << 1), 2, 5) == [0, 7, 8, 9, 0]
        assert t.run(10) == (False, 10)          # never started: not done
        # answers that begin with the hex digit e are numbers, not the harness's "e MESSAGE"
        t.write_burst(base | (5 << 1), 2, [0xE0B, 0xE, 0x1F])
        assert t.read(base | (5 << 1)) == 0xE0B
        assert t.read_burst(base | (6 << 1), 2, 2) == [0xE, 0x1F]
    finally:
        t.close()
