"""UART host bridge: a byte protocol from a serial line to the RAP host bus (``docs/host-bridge.md``).

``HostBridge(clk_freq, baud)`` is a :class:`wiring.Component` with the serial pins (``rx`` in,
``tx`` out, idle high), a host-bus master (``bus_addr``, ``bus_wdata``, ``bus_we``, ``bus_re``,
``bus_rdata``, ``done``, wired to the same-named ports of :class:`rtl.core.RAP`) and ``core_rst``
(a one-cycle reset for the core, for a ``ResetInserter``).  It is made of three parts:

* :class:`UARTRx` / :class:`UARTTx`: 8N1 receiver and transmitter, ``divisor`` clocks per bit,
  each with an ``amaranth.lib.stream`` byte port;
* :class:`BridgeProtocol`: the command engine between the two byte streams and the bus.

The protocol constants (:data:`SYNC_REQ`, :data:`SYNC_RESP`, :class:`Cmd`, :class:`Status`,
:data:`HEADER_ARG_BYTES`) are the one definition the host driver (``microasm.serial_host``) uses.
"""

import enum

from amaranth.hdl import Cat, Module, Signal
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from . import isa

__all__ = ["SYNC_REQ", "SYNC_RESP", "Cmd", "Status", "HEADER_ARG_BYTES", "MAX_COUNT", "MAX_STRIDE",
           "divisor_for", "UARTRx", "UARTTx", "BridgeProtocol", "HostBridge"]

SYNC_REQ = 0xA5          # first byte of every request frame
SYNC_RESP = 0x5A         # first byte of every reply frame
HEADER_ARG_BYTES = 6     # after the command byte: address (3, little-endian), stride (1), count (2)
MAX_COUNT = 0xFFFF       # words per READ / WRITE frame
MAX_STRIDE = 0xFF        # address increment per word
MAX_BAUD_ERROR = 0.02    # relative bit-time error a divisor may leave
DEFAULT_TIMEOUT_BYTES = 16


class Cmd(enum.IntEnum):
    """Request commands: (code, reply data words)."""
    NOP = 0x00      # reply: no words (a ping)
    WRITE = 0x01    # count words follow the header; word i goes to address + i * stride
    READ = 0x02     # reply: count words, word i from address + i * stride
    WAIT = 0x03     # arg bytes 0..3: budget n; clock until done or n cycles; reply: done, cycles waited
    RESET = 0x04    # pulse core_rst for one cycle (registers, CSRs, flags; not the memories)


class Status(enum.IntEnum):
    """The second byte of a reply; only OK replies carry data words."""
    OK = 0x00
    BAD_CHECKSUM = 0x01
    BAD_COMMAND = 0x02


def divisor_for(clk_freq, baud):
    """Clock cycles per bit; a ValueError when the rate is not reachable within 2 %."""
    if not (isinstance(clk_freq, (int, float)) and isinstance(baud, (int, float))) or clk_freq <= 0 or baud <= 0:
        raise ValueError(f"bridge: clock {clk_freq!r} Hz and baud {baud!r} must be positive numbers")
    div = round(clk_freq / baud)
    if div < 4:
        raise ValueError(f"bridge: {baud} baud needs at least 4 clocks per bit ({clk_freq} Hz gives {div})")
    err = abs(clk_freq / (div * baud) - 1)
    if err > MAX_BAUD_ERROR:
        raise ValueError(f"bridge: {baud} baud at {clk_freq} Hz is off by {err:.1%} with divisor {div} "
                         f"(at most {MAX_BAUD_ERROR:.0%})")
    return div


class UARTRx(wiring.Component):
    """8N1 receiver: a 2-flip-flop synchroniser, start bit checked at mid-bit, data sampled at
    mid-bit, a byte with a low stop bit is dropped (``frame_error`` pulses).  A byte received while
    the previous one is still unread is dropped (``overrun`` pulses)."""

    def __init__(self, divisor):
        self.divisor = divisor
        super().__init__({"rx": In(1, init=1), "data": Out(stream.Signature(8)),
                          "frame_error": Out(1), "overrun": Out(1)})

    def elaborate(self, platform):
        m = Module()
        div = self.divisor
        s1, s2 = Signal(init=1), Signal(init=1)
        m.d.sync += [s1.eq(self.rx), s2.eq(s1)]
        timer = Signal(range(div))
        nbit = Signal(range(8))
        shift = Signal(8)
        with m.If(self.data.valid & self.data.ready):
            m.d.sync += self.data.valid.eq(0)
        with m.FSM():
            with m.State("IDLE"):
                with m.If(~s2):
                    m.d.sync += timer.eq(div // 2 - 1)
                    m.next = "START"
            with m.State("START"):
                m.d.sync += timer.eq(timer - 1)
                with m.If(timer == 0):
                    m.d.sync += [timer.eq(div - 1), nbit.eq(0)]
                    with m.If(s2):
                        m.next = "IDLE"            # a glitch, not a start bit
                    with m.Else():
                        m.next = "DATA"
            with m.State("DATA"):
                m.d.sync += timer.eq(timer - 1)
                with m.If(timer == 0):
                    m.d.sync += [timer.eq(div - 1), shift.eq(Cat(shift[1:], s2)), nbit.eq(nbit + 1)]
                    with m.If(nbit == 7):
                        m.next = "STOP"
            with m.State("STOP"):
                m.d.sync += timer.eq(timer - 1)
                with m.If(timer == 0):
                    with m.If(~s2):
                        m.d.comb += self.frame_error.eq(1)
                    with m.Elif(self.data.valid & ~self.data.ready):
                        m.d.comb += self.overrun.eq(1)
                    with m.Else():
                        m.d.sync += [self.data.payload.eq(shift), self.data.valid.eq(1)]
                    m.next = "IDLE"
        return m


class UARTTx(wiring.Component):
    """8N1 transmitter: takes a byte when idle, sends start, 8 data bits LSB first, stop."""

    def __init__(self, divisor):
        self.divisor = divisor
        super().__init__({"tx": Out(1, init=1), "data": In(stream.Signature(8))})

    def elaborate(self, platform):
        m = Module()
        div = self.divisor
        timer = Signal(range(div))
        shift = Signal(10, init=0x3FF)
        left = Signal(range(11))
        m.d.comb += [self.tx.eq(shift[0]), self.data.ready.eq(left == 0)]
        with m.If(left == 0):
            with m.If(self.data.valid):
                m.d.sync += [shift.eq(Cat(0, self.data.payload, 1)), left.eq(10), timer.eq(div - 1)]
        with m.Else():
            m.d.sync += timer.eq(timer - 1)
            with m.If(timer == 0):
                m.d.sync += [timer.eq(div - 1), shift.eq(Cat(shift[1:], 1)), left.eq(left - 1)]
        return m


def bus_members():
    """The host-bus master ports (the flipped port set of :class:`rtl.core.RAP`)."""
    return {"bus_addr": Out(isa.HOST_ADDR_BITS), "bus_wdata": Out(isa.HOST_DATA_BITS), "bus_we": Out(1),
            "bus_re": Out(1), "bus_rdata": In(isa.HOST_DATA_BITS), "done": In(1), "core_rst": Out(1)}


class BridgeProtocol(wiring.Component):
    """The command engine: request bytes on ``rx``, reply bytes on ``tx``, the host bus as master.
    ``timeout`` clock cycles without a byte inside a frame return it to hunting for SYNC_REQ."""

    def __init__(self, timeout):
        self.timeout = timeout
        super().__init__({"rx": In(stream.Signature(8)), "tx": Out(stream.Signature(8)), **bus_members()})

    def elaborate(self, platform):
        m = Module()
        self._m = m
        r = self._regs()
        m.d.comb += [self.bus_addr.eq(r["addr"]), self.bus_wdata.eq(r["word"])]
        with m.FSM():
            self._receive(r)
            self._execute(r)
            self._reply(r)
        return m

    def _regs(self):
        m = self._m
        r = {"hdr": Signal(8 * (1 + HEADER_ARG_BYTES)), "n": Signal(range(1 + HEADER_ARG_BYTES)),
             "sum": Signal(8), "word": Signal(32), "b": Signal(2), "addr": Signal(isa.HOST_ADDR_BITS),
             "stride": Signal(8), "left": Signal(16), "idle": Signal(range(self.timeout + 1)),
             "status": Signal(8), "waited": Signal(32), "budget": Signal(32), "rdone": Signal()}
        r["cmd"] = r["hdr"][:8]
        take = self.rx.valid & self.rx.ready
        r["take"] = take
        # inter-byte timeout inside a frame (HEADER/PAYLOAD/CHECK set rx.ready)
        with m.If(take | ~self.rx.ready):
            m.d.sync += r["idle"].eq(0)
        with m.Elif(r["idle"] != self.timeout):
            m.d.sync += r["idle"].eq(r["idle"] + 1)
        r["expired"] = (r["idle"] == self.timeout) & ~self.rx.valid
        return r

    def _byte_in(self, r):
        """Accept a byte into the running checksum."""
        m = self._m
        m.d.comb += self.rx.ready.eq(1)
        with m.If(r["take"]):
            m.d.sync += r["sum"].eq(r["sum"] + self.rx.payload)

    def _receive(self, r):
        m, rx = self._m, self.rx
        with m.State("HUNT"):
            m.d.comb += rx.ready.eq(1)
            with m.If(r["take"] & (rx.payload == SYNC_REQ)):
                m.d.sync += [r["sum"].eq(0), r["n"].eq(0)]
                m.next = "HEADER"
        with m.State("HEADER"):
            self._byte_in(r)
            with m.If(r["take"]):
                m.d.sync += [r["hdr"].eq(Cat(r["hdr"][8:], rx.payload)), r["n"].eq(r["n"] + 1)]
                with m.If(r["n"] == HEADER_ARG_BYTES):
                    m.next = "DISPATCH"
            with m.Elif(r["expired"]):
                m.next = "HUNT"
        with m.State("DISPATCH"):
            arg = r["hdr"][8:]
            m.d.sync += [r["addr"].eq(arg[:isa.HOST_ADDR_BITS]), r["stride"].eq(arg[24:32]),
                         r["left"].eq(arg[32:48]), r["budget"].eq(arg[:32]), r["b"].eq(0)]
            with m.If((r["cmd"] == Cmd.WRITE) & (arg[32:48] != 0)):
                m.next = "PAYLOAD"
            with m.Else():
                m.next = "CHECK"
        with m.State("PAYLOAD"):
            self._byte_in(r)
            with m.If(r["take"]):
                m.d.sync += [r["word"].eq(Cat(r["word"][8:], rx.payload)), r["b"].eq(r["b"] + 1)]
                with m.If(r["b"] == 3):
                    m.next = "PWRITE"
            with m.Elif(r["expired"]):
                m.next = "HUNT"
        with m.State("PWRITE"):
            # every word but the last is written as it arrives; the last waits for the checksum
            with m.If(r["left"] == 1):
                m.next = "CHECK"
            with m.Else():
                m.d.comb += self.bus_we.eq(1)
                m.d.sync += [r["addr"].eq(r["addr"] + r["stride"]), r["left"].eq(r["left"] - 1)]
                m.next = "PAYLOAD"
        with m.State("CHECK"):
            self._byte_in(r)
            with m.If(r["take"]):
                with m.If((r["sum"] + rx.payload)[:8] != 0):
                    m.d.sync += r["status"].eq(Status.BAD_CHECKSUM)
                    m.next = "SEND_SYNC"
                with m.Elif(r["cmd"] > int(max(Cmd))):
                    m.d.sync += r["status"].eq(Status.BAD_COMMAND)
                    m.next = "SEND_SYNC"
                with m.Else():
                    m.d.sync += [r["status"].eq(Status.OK), r["waited"].eq(0)]
                    m.next = "EXEC"
            with m.Elif(r["expired"]):
                m.next = "HUNT"

    def _execute(self, r):
        m = self._m
        with m.State("EXEC"):
            with m.If((r["cmd"] == Cmd.WRITE) & (r["left"] != 0)):
                m.d.comb += self.bus_we.eq(1)
            with m.If(r["cmd"] == Cmd.RESET):
                m.d.comb += self.core_rst.eq(1)
            with m.If(r["cmd"] == Cmd.WAIT):
                m.next = "WAIT"
            with m.Else():
                m.next = "SEND_SYNC"
        with m.State("WAIT"):
            with m.If(self.done | (r["waited"] == r["budget"])):
                m.d.sync += [r["rdone"].eq(self.done), r["left"].eq(2)]
                m.next = "SEND_SYNC"
            with m.Else():
                m.d.sync += r["waited"].eq(r["waited"] + 1)

    def _send(self, r, value, nxt, count=True):
        m, tx = self._m, self.tx
        m.d.comb += [tx.valid.eq(1), tx.payload.eq(value)]
        with m.If(tx.ready):
            if count:
                m.d.sync += r["sum"].eq(r["sum"] + value)
            m.next = nxt

    def _reply(self, r):
        m = self._m
        ok = r["status"] == Status.OK
        with m.State("SEND_SYNC"):
            m.d.sync += r["sum"].eq(0)
            self._send(r, SYNC_RESP, "SEND_STATUS", count=False)
        with m.State("SEND_STATUS"):
            self._send(r, r["status"], "NEXT_WORD")
        with m.State("NEXT_WORD"):
            m.d.sync += r["b"].eq(0)
            with m.If(ok & (r["cmd"] == Cmd.READ) & (r["left"] != 0)):
                m.d.comb += self.bus_re.eq(1)
                m.next = "READ_DATA"
            with m.Elif(ok & (r["cmd"] == Cmd.WAIT) & (r["left"] != 0)):
                m.d.sync += r["word"].eq(r["rdone"])
                with m.If(r["left"] == 1):
                    m.d.sync += r["word"].eq(r["waited"])
                m.next = "SEND_WORD"
            with m.Else():
                m.next = "SEND_CHECK"
        with m.State("READ_DATA"):
            m.d.sync += [r["word"].eq(self.bus_rdata), r["addr"].eq(r["addr"] + r["stride"])]
            m.next = "SEND_WORD"
        with m.State("SEND_WORD"):
            self._send(r, r["word"].word_select(r["b"], 8), "SEND_WORD")
            with m.If(self.tx.ready):
                m.d.sync += r["b"].eq(r["b"] + 1)
                with m.If(r["b"] == 3):
                    m.d.sync += r["left"].eq(r["left"] - 1)
                    m.next = "NEXT_WORD"
        with m.State("SEND_CHECK"):
            self._send(r, -r["sum"], "HUNT", count=False)


class HostBridge(wiring.Component):
    """UART pins to host-bus master: :class:`UARTRx` -> :class:`BridgeProtocol` -> :class:`UARTTx`.
    ``timeout_bytes`` byte times of silence inside a frame abandon it."""

    def __init__(self, clk_freq, baud, timeout_bytes=DEFAULT_TIMEOUT_BYTES):
        self.divisor = divisor_for(clk_freq, baud)
        self.clk_freq, self.baud = clk_freq, baud
        self.timeout = timeout_bytes * 10 * self.divisor
        super().__init__({"rx": In(1, init=1), "tx": Out(1, init=1), "frame_error": Out(1), "overrun": Out(1),
                          **bus_members()})

    def elaborate(self, platform):
        m = Module()
        m.submodules.urx = urx = UARTRx(self.divisor)
        m.submodules.utx = utx = UARTTx(self.divisor)
        m.submodules.proto = proto = BridgeProtocol(self.timeout)
        wiring.connect(m, urx.data, proto.rx)
        wiring.connect(m, proto.tx, utx.data)
        m.d.comb += [urx.rx.eq(self.rx), self.tx.eq(utx.tx), self.frame_error.eq(urx.frame_error),
                     self.overrun.eq(urx.overrun)]
        for name in bus_members():
            if name in ("bus_rdata", "done"):
                m.d.comb += getattr(proto, name).eq(getattr(self, name))
            else:
                m.d.comb += getattr(self, name).eq(getattr(proto, name))
        return m
