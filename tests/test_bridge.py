"""The UART host bridge (rtl/bridge.py) end to end in the Amaranth simulator: the host driver
(microasm.serial_host.SerialBridge) talks through a serial-line model to the bridge and a RAP core,
loads the examples, runs them and reads back the same results as the ISS; bad frames behave as
docs/host-bridge.md says.  One test runs at the bit level through the UART pins, the others at the
byte level through the protocol engine's streams (the same protocol engine, faster)."""

from collections import deque

import pytest
from amaranth.hdl import ClockDomain, Module, ResetInserter
from amaranth.sim import Simulator

from golden.iss import run as run_iss
from microasm.assembler import assemble_file
from microasm.serial_host import BridgeError, SerialBridge, reply_frame, request_frame, run_image
from rtl import isa
from rtl.bridge import BridgeProtocol, Cmd, HostBridge, Status, divisor_for
from rtl.core import RAP
from rtl.isa import CSR

from .conftest import EXAMPLES

CSR_BASE = isa.HOST_REGION["csr"][0]
TIMEOUT = 64                 # protocol engine: idle cycles inside a frame before it is abandoned
READ_TIMEOUT = 2_000         # serial-line model: cycles a read() waits (pyserial's timeout); more than
                             # any program here runs, so a WAIT's reply is never cut short
DIVISOR = 4                  # bit-level test: clocks per bit


def _pow2(n):
    return 1 << max(1, (n - 1).bit_length())


class SimLine:
    """A pyserial-like port on a simulated bridge + RAP: ``write`` queues bytes for the bridge,
    ``read(n)`` advances the simulation until n bytes came back or READ_TIMEOUT cycles passed.
    ``level="byte"`` drives the protocol engine's streams, ``"bit"`` the UART pins (8N1)."""

    def __init__(self, level="byte", fmt="binary32", ucode_depth=64, dmem_depth=256):
        self.inq, self.outq, self.cycles = deque(), deque(), 0
        self.rap = RAP(fmt, ucode_depth=ucode_depth, dmem_depth=dmem_depth)
        if level == "byte":
            self.bridge = BridgeProtocol(TIMEOUT)
            self.timeout = TIMEOUT
        else:
            self.bridge = HostBridge(clk_freq=DIVISOR * 1_000_000, baud=1_000_000, timeout_bytes=2)
            self.timeout = self.bridge.timeout
        top = Module()
        top.domains.sync = ClockDomain("sync")
        top.submodules.bridge = b = self.bridge
        top.submodules.rap = ResetInserter(b.core_rst)(self.rap)
        top.d.comb += [self.rap.bus_addr.eq(b.bus_addr), self.rap.bus_wdata.eq(b.bus_wdata),
                       self.rap.bus_we.eq(b.bus_we), self.rap.bus_re.eq(b.bus_re),
                       b.bus_rdata.eq(self.rap.bus_rdata), b.done.eq(self.rap.done)]
        self.sim = Simulator(top)
        self.sim.add_clock(1e-8, domain="sync")
        if level == "byte":
            self.sim.add_testbench(self._streams)
        else:
            self.sim.add_testbench(self._send_bits)
            self.sim.add_testbench(self._receive_bits)

    async def _streams(self, ctx):
        rx, tx = self.bridge.rx, self.bridge.tx
        ctx.set(tx.ready, 1)
        cur = None
        while True:
            if cur is None and self.inq:
                cur = self.inq.popleft()
                ctx.set(rx.payload, cur)
                ctx.set(rx.valid, 1)
            sent = cur is not None and ctx.get(rx.ready)
            if ctx.get(tx.valid):
                self.outq.append(ctx.get(tx.payload))
            await ctx.tick()
            self.cycles += 1
            if sent:
                cur = None
                ctx.set(rx.valid, 0)

    async def _send_bits(self, ctx):
        ctx.set(self.bridge.rx, 1)
        while True:
            if not self.inq:
                await ctx.tick()
                continue
            b = self.inq.popleft()
            for bit in [0, *((b >> i) & 1 for i in range(8)), 1]:
                ctx.set(self.bridge.rx, bit)
                for _ in range(DIVISOR):
                    await ctx.tick()

    async def _receive_bits(self, ctx):
        async def ticks(n):
            for _ in range(n):
                await ctx.tick()
                self.cycles += 1

        while True:
            await ticks(1)
            if ctx.get(self.bridge.tx):
                continue
            await ticks(DIVISOR // 2)
            bits = []
            for _ in range(9):
                await ticks(DIVISOR)
                bits.append(ctx.get(self.bridge.tx))
            assert bits[8] == 1, "bridge sent a byte without a stop bit"
            self.outq.append(sum(v << i for i, v in enumerate(bits[:8])))

    # ---- the pyserial-like interface ----
    def write(self, data):
        self.inq.extend(data)

    def read(self, n):
        """The timeout counts from the moment the last queued byte went out (a blocking write)."""
        start = self.cycles
        while len(self.outq) < n and self.cycles - start < READ_TIMEOUT:
            if self.inq:
                start = self.cycles
            self.sim.advance()
        return bytes(self.outq.popleft() for _ in range(min(n, len(self.outq))))

    def idle(self, cycles):
        start = self.cycles
        while self.cycles - start < cycles:
            self.sim.advance()

    def reset_input_buffer(self):
        """Model of a host that waits out the bridge's frame timeout, then flushes its input."""
        self.idle(self.timeout + 16)
        self.outq.clear()


def _image(name, fmt="binary32"):
    """The example in the smallest power-of-two memories that hold it (its length follows the ISA's
    latencies)."""
    probe = assemble_file(EXAMPLES / name, fmt=fmt)
    return assemble_file(EXAMPLES / name, fmt=fmt, ucode_depth=_pow2(len(probe.ucode)),
                         dmem_depth=_pow2(len(probe.data)))


def _same(res, ref):
    for field in ("cycles", "halt_reason", "halt_pc", "flags", "fregs", "aregs", "strides", "zflag", "nflag",
                  "fcc", "dmem"):
        assert getattr(res, field) == getattr(ref, field), field


def _line_for(img, level="byte"):
    return SimLine(level, img.format, img.ucode_depth, img.dmem_depth)


@pytest.mark.parametrize("name", ["matvec6.uasm", pytest.param("norm3.uasm", marks=pytest.mark.slow),
                                  pytest.param("dot64.uasm", marks=pytest.mark.slow),
                                  pytest.param("matmul4.uasm", marks=pytest.mark.slow),
                                  pytest.param("vecwalk.uasm", marks=pytest.mark.slow)])
def test_examples_over_bridge_match_iss(name):
    img = _image(name)
    line = _line_for(img)
    bridge = SerialBridge(line, resync_seconds=0)
    _same(run_image(bridge, img), run_iss(img))
    assert bridge.stats()["retries"] == 0


@pytest.mark.slow
def test_binary64_over_bridge_matches_iss():
    """Two 32-bit lanes per word: data bursts of stride 1, registers read lane by lane."""
    img = _image("matvec6.uasm", fmt="binary64")
    _same(run_image(SerialBridge(_line_for(img), resync_seconds=0), img), run_iss(img))


@pytest.mark.slow
def test_two_programs_one_session_reset_between():
    """The RESET command makes a second program on the same board start from the ISS's state."""
    a, b = (assemble_file(EXAMPLES / n, ucode_depth=64, dmem_depth=64) for n in ("norm3.uasm", "matvec6.uasm"))
    line = _line_for(a)
    bridge = SerialBridge(line, resync_seconds=0)
    run_image(bridge, a)
    _same(run_image(bridge, b), run_iss(b))


@pytest.mark.slow
def test_bit_level_uart_pins():
    """The whole UART path (receiver, protocol, transmitter) at 4 clocks per bit: identification,
    a burst write and read back, a bad frame, the CONFIG the build reports."""
    line = SimLine("bit", ucode_depth=16, dmem_depth=32)
    bridge = SerialBridge(line, resync_seconds=0)
    assert bridge.read(CSR_BASE | CSR.ID) == isa.MAGIC | 32
    bridge.write_burst(CSR_BASE | CSR.MODE, 1, [3, 0x1F, 0xDEADBEEF])     # MODE, START_PC, CYCLE_LIMIT
    assert bridge.read_burst(CSR_BASE | CSR.MODE, 1, 3) == [3, 0x1F, 0xDEADBEEF]
    config = bridge.read(CSR_BASE | CSR.CONFIG)
    assert isa.csr_field(CSR.CONFIG, "log2_dmem_depth").get(config) == 5
    assert _raw(line, request_frame(0x55), 3) == reply_frame(Status.BAD_COMMAND)


@pytest.fixture(scope="module")
def line():
    """One small byte-level bridge + core for the frame-level tests; each starts with RESET."""
    return SimLine(ucode_depth=32, dmem_depth=128)


@pytest.fixture
def fresh(line):
    assert _raw(line, request_frame(Cmd.RESET), 3) == reply_frame(Status.OK)
    return line


def _raw(line, frame, nbytes):
    line.write(frame)
    return line.read(nbytes)


def test_bad_checksum_is_reported_and_does_not_write(fresh):
    line = fresh
    good = request_frame(Cmd.WRITE, CSR_BASE | CSR.START_PC, 0, 1, [5])
    bad = good[:-1] + bytes([(good[-1] + 1) & 0xFF])
    assert _raw(line, bad, 3) == reply_frame(Status.BAD_CHECKSUM)
    read = request_frame(Cmd.READ, CSR_BASE | CSR.START_PC, 0, 1)
    assert _raw(line, read, 7) == reply_frame(Status.OK, [0])
    assert _raw(line, good, 3) == reply_frame(Status.OK)
    assert _raw(line, read, 7) == reply_frame(Status.OK, [5])


def test_unknown_command_and_garbage(fresh):
    line = fresh
    assert _raw(line, b"\x00\x13\xff" + request_frame(0x7F), 3) == reply_frame(Status.BAD_COMMAND)
    assert _raw(line, request_frame(Cmd.NOP), 3) == reply_frame(Status.OK)
    with pytest.raises(BridgeError, match="BAD_COMMAND"):
        SerialBridge(line, resync_seconds=0).transact(0x7F)


def test_truncated_frame_times_out_then_next_frame_works(fresh):
    line = fresh
    line.write(request_frame(Cmd.READ, CSR_BASE | CSR.ID, 0, 1)[:5])
    line.idle(TIMEOUT + 8)
    assert not line.outq
    assert _raw(line, request_frame(Cmd.READ, CSR_BASE | CSR.ID, 0, 1), 7) == reply_frame(Status.OK,
                                                                                          [isa.MAGIC | 32])


class _Corrupting:
    """Flips one bit of the n-th byte written (a line error), then behaves."""

    def __init__(self, line, n):
        self.line, self.n = line, n

    def write(self, data):
        data = bytearray(data)
        if 0 <= self.n < len(data):
            data[self.n] ^= 0x10
        self.n -= len(data)
        self.line.write(bytes(data))

    def read(self, n):
        return self.line.read(n)

    def reset_input_buffer(self):
        self.line.reset_input_buffer()


def test_driver_retries_a_corrupted_frame(fresh):
    for where in (0, 3, 9, 14):   # the sync byte, the address, a data byte, the last data word
        bridge = SerialBridge(_Corrupting(fresh, where), resync_seconds=0)
        bridge.write_burst(CSR_BASE | CSR.START_PC, 1, [7 + where, 9])       # START_PC, CYCLE_LIMIT
        assert bridge.read_burst(CSR_BASE | CSR.START_PC, 1, 2) == [7 + where, 9]
        assert bridge.stats()["retries"] == 1


def test_wait_reports_done_and_budget(fresh):
    img = assemble_file(EXAMPLES / "vecwalk.uasm", ucode_depth=32, dmem_depth=128)
    bridge = SerialBridge(fresh, resync_seconds=0)
    bridge.write_burst(isa.HOST_REGION["ucode"][0], 1, [(w >> (32 * k)) & 0xFFFFFFFF for w in img.ucode
                                                        for k in range(8)])
    bridge.write_burst(isa.HOST_REGION["dmem"][0], 2, img.data)
    bridge.write(CSR_BASE | CSR.CTRL, isa.csr_field(CSR.CTRL, "start").put())
    assert bridge.run(10) == (False, 10)
    done, waited = bridge.run(100_000)
    assert done and 0 < waited < run_iss(img).cycles
    assert bridge.read(CSR_BASE | CSR.CYCLES) == run_iss(img).cycles


def test_divisor_checks():
    assert divisor_for(25_000_000, 1_000_000) == 25
    assert divisor_for(25_000_000, 115_200) == 217
    with pytest.raises(ValueError, match="off by"):
        divisor_for(25_000_000, 3_000_000)
    with pytest.raises(ValueError, match="at least 4"):
        divisor_for(10_000_000, 5_000_000)
