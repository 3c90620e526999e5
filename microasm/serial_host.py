"""Host-side driver of the UART host bridge (``rtl/bridge.py``, ``docs/host-bridge.md``).

``SerialBridge(port)`` speaks the bridge protocol over any pyserial-like object: ``port.write(bytes)``
and ``port.read(n) -> bytes`` (fewer than ``n`` bytes on a timeout, as pyserial does with
``timeout=`` set); ``port.reset_input_buffer()`` is used when present.  On a real board::

    import serial                                   # pyserial
    from microasm.serial_host import SerialBridge, run_image
    bridge = SerialBridge(serial.Serial("/dev/ttyUSB0", 1_000_000, timeout=0.5))
    result = run_image(bridge, image)               # a golden.iss.RunResult, as the engines return

The simulation tests drive the same class over a serial-line model of the Amaranth simulation.

Bus operations (the ``BusTransport`` interface of the host-session module ``microasm.host``:
``execute(ops)`` with ``("w", addr, value)``, ``("W", addr, stride, values)``, ``("r", addr)``,
``("R", addr, stride, n)``, ``("g", n)``), so ``Session(image, engine=SerialBridge(port))`` runs a
session on a board.  ``g`` is the bridge's WAIT command: the bridge clocks until ``done`` or ``n``
cycles and answers ``(done, cycles waited)``.

Errors: a reply with a bad checksum, a missing or short reply (the port's timeout) or a BAD_CHECKSUM
status are retried ``retries`` times (the driver first waits out the bridge's frame timeout and
flushes its input); BAD_COMMAND and exhausted retries raise :class:`BridgeError`.
"""

import time

from rtl import isa
from rtl.bridge import HEADER_ARG_BYTES, MAX_COUNT, MAX_STRIDE, SYNC_REQ, SYNC_RESP, Cmd, Status
from rtl.isa import CSR

from .host import BusTransport

__all__ = ["SerialBridge", "BridgeError", "run_image", "request_frame", "reply_frame"]

CSR_BASE = isa.HOST_REGION["csr"][0]
DMEM_BASE = isa.HOST_REGION["dmem"][0]
UCODE_BASE = isa.HOST_REGION["ucode"][0]
DEBUG_BASE = isa.HOST_REGION["debug"][0]
UCODE_STRIDE = 8          # host words per microcode address ((address << 3) | lane)
WORD_MASK = (1 << isa.HOST_DATA_BITS) - 1


class BridgeError(RuntimeError):
    pass


def _checksum(data):
    return -sum(data) & 0xFF


def request_frame(cmd, addr=0, stride=0, count=0, words=()):
    """The bytes of one request (the header argument bytes are address, stride, count; a WAIT
    puts its 32-bit budget where address and stride are)."""
    body = bytes([int(cmd)]) + (addr & 0xFFFFFF).to_bytes(3, "little") + bytes([stride & 0xFF])
    body += (count & 0xFFFF).to_bytes(2, "little")
    body += b"".join((int(w) & WORD_MASK).to_bytes(4, "little") for w in words)
    assert len(body) >= 1 + HEADER_ARG_BYTES
    return bytes([SYNC_REQ]) + body + bytes([_checksum(body)])


def reply_frame(status, words=()):
    """The bytes of one reply (what the bridge sends)."""
    body = bytes([int(status)]) + b"".join((int(w) & WORD_MASK).to_bytes(4, "little") for w in words)
    return bytes([SYNC_RESP]) + body + bytes([_checksum(body)])


class _Retry(Exception):
    pass


class SerialBridge(BusTransport):
    """The bridge protocol over a pyserial-like ``port`` (see the module docstring)."""

    name = "serial"
    zeroed = False           # a board's memories hold whatever the last program left

    def __init__(self, port, retries=3, resync_seconds=0.01):
        self.port = port
        self.retries = retries
        self.resync_seconds = resync_seconds
        self.counters = {"frames": 0, "retries": 0, "bytes_out": 0, "bytes_in": 0}

    # ---- frames -----------------------------------------------------------------------------

    def _read(self, n):
        data = self.port.read(n)
        self.counters["bytes_in"] += len(data)
        if len(data) != n:
            raise _Retry(f"reply timed out ({len(data)} of {n} bytes)")
        return data

    def _exchange(self, frame, nwords):
        self.port.write(frame)
        self.counters["bytes_out"] += len(frame)
        sync, status = self._read(2)
        if sync != SYNC_RESP:
            raise _Retry(f"reply starts with 0x{sync:02X}, not 0x{SYNC_RESP:02X}")
        if status == Status.BAD_COMMAND:
            self._read(1)
            raise BridgeError(f"bridge: BAD_COMMAND for command 0x{frame[1]:02X}")
        if status != Status.OK:
            self._read(1)
            raise _Retry(f"bridge answered status 0x{status:02X}")
        rest = self._read(4 * nwords + 1)
        if _checksum(bytes([status]) + rest[:-1]) != rest[-1]:
            raise _Retry("reply checksum mismatch")
        return [int.from_bytes(rest[4 * i:4 * i + 4], "little") for i in range(nwords)]

    def _resync(self):
        time.sleep(self.resync_seconds)
        flush = getattr(self.port, "reset_input_buffer", None)
        if flush is not None:
            flush()

    def transact(self, cmd, addr=0, stride=0, count=0, words=(), nwords=0):
        """Send one request, return the reply's data words (retrying as the module docstring says)."""
        frame = request_frame(cmd, addr, stride, count, words)
        last = None
        for attempt in range(self.retries + 1):
            if attempt:
                self.counters["retries"] += 1
                self._resync()
            try:
                out = self._exchange(frame, nwords)
                self.counters["frames"] += 1
                return out
            except _Retry as e:
                last = e
        raise BridgeError(f"bridge: {last} (after {self.retries + 1} attempts)")

    # ---- bus operations ---------------------------------------------------------------------

    @staticmethod
    def _check(addr, stride):
        if not 0 <= addr < 1 << isa.HOST_ADDR_BITS:
            raise ValueError(f"bridge: address 0x{addr:X} is outside the {isa.HOST_ADDR_BITS}-bit host bus")
        if not 0 <= stride <= MAX_STRIDE:
            raise ValueError(f"bridge: stride {stride} is outside 0..{MAX_STRIDE}")

    def write_burst(self, addr, stride, values):
        values = list(values)
        self._check(addr, stride)
        for k in range(0, len(values), MAX_COUNT):
            chunk = values[k:k + MAX_COUNT]
            self.transact(Cmd.WRITE, addr + k * stride, stride, len(chunk), chunk)

    def read_burst(self, addr, stride, n):
        self._check(addr, stride)
        out = []
        for k in range(0, n, MAX_COUNT):
            c = min(MAX_COUNT, n - k)
            out += self.transact(Cmd.READ, addr + k * stride, stride, c, nwords=c)
        return out

    def write(self, addr, value):
        self.write_burst(addr, 0, [value])

    def read(self, addr):
        return self.read_burst(addr, 0, 1)[0]

    def run(self, n):
        """Clock until ``done`` or ``n`` cycles (the WAIT command): (done, cycles waited)."""
        if not 0 <= n <= WORD_MASK:
            raise ValueError(f"bridge: wait budget {n} does not fit in 32 bits")
        done, waited = self.transact(Cmd.WAIT, n & 0xFFFFFF, n >> 24, nwords=2)
        return bool(done), waited

    def reset_core(self):
        self.transact(Cmd.RESET)

    def ping(self):
        self.transact(Cmd.NOP)

    def execute(self, ops):
        """A batch of ``microasm.host`` bus operations; the answers of r, R and g in order."""
        answers = []
        for op in ops:
            kind = op[0]
            if kind == "w":
                self.write(op[1], op[2])
            elif kind == "W":
                self.write_burst(op[1], op[2], op[3])
            elif kind == "r":
                answers.append(self.read(op[1]))
            elif kind == "R":
                answers.append(self.read_burst(op[1], op[2], op[3]))
            elif kind == "g":
                answers.append(self.run(op[1]))
            else:
                raise ValueError(f"unknown bus operation {kind!r}")
        return answers

    def stats(self):
        return dict(self.counters)

    def close(self):
        close = getattr(self.port, "close", None)
        if close is not None:
            close()


def _lanes(words, n):
    return [(int(w) >> (32 * k)) & WORD_MASK for w in words for k in range(n)]


def run_image(bridge, image, *, rounding=isa.RoundingMode.RNE, ftz=False, cycle_limit=0, start_pc=None,
              max_cycles=10_000_000, clear=True):
    """Run ``image`` through ``bridge`` as ``microasm.engines`` does on a simulator: reset the core,
    load microcode and data (``clear``: the whole memories, zeros beyond the image), set MODE,
    START_PC, CYCLE_LIMIT, start, wait, and read CSRs, registers and the whole data memory back.
    Returns a :class:`golden.iss.RunResult`."""
    from .engines import EngineError, _check_image, _result, _settings
    _check_image(image)
    mode, pc, limit = _settings(image, rounding, ftz, cycle_limit, start_pc)
    lanes = image.fmt.width // 32
    ucode = list(image.ucode) + [0] * ((image.ucode_depth - len(image.ucode)) if clear else 0)
    data = list(image.data) + [0] * ((image.dmem_depth - len(image.data)) if clear else 0)
    bridge.reset_core()
    bridge.write_burst(UCODE_BASE, 1, _lanes(ucode, UCODE_STRIDE))
    bridge.write_burst(DMEM_BASE, 2 // lanes, _lanes(data, lanes))
    for csr, value in ((CSR.MODE, mode), (CSR.START_PC, pc), (CSR.CYCLE_LIMIT, limit)):
        bridge.write(CSR_BASE | csr, value)
    bridge.write(CSR_BASE | CSR.CTRL, isa.csr_field(CSR.CTRL, "start").put())
    done, _ = bridge.run(max_cycles)
    if not done:
        raise EngineError(f"serial bridge: no halt within {max_cycles} cycles")
    cycles, status, halt_pc, flags = (bridge.read(CSR_BASE | c) for c in (CSR.CYCLES, CSR.STATUS, CSR.HALT_PC,
                                                                           CSR.FLAGS))
    regs = bridge.read_burst(DEBUG_BASE, 2 // lanes, isa.NUM_FREGS * lanes)
    misc = bridge.read_burst(DEBUG_BASE | 0x80, 1, 16) + [bridge.read(DEBUG_BASE | 0x90)]
    mem = bridge.read_burst(DMEM_BASE, 2 // lanes, image.dmem_depth * lanes)

    def join(vals):
        return [sum(vals[i + j] << (32 * j) for j in range(lanes)) for i in range(0, len(vals), lanes)]

    return _result(cycles, status, halt_pc, flags, join(regs), misc[:8], misc[8:16], misc[16], join(mem))
