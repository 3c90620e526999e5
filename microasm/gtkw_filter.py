#!/usr/bin/env python3
"""GTKWave translate-filter process (``^>N`` lines in the ``.gtkw`` files that ``microasm.waves``
writes): GTKWave starts it once per filter, writes one value per line (the trace's hex digits)
and reads one line of display text back.  Standard library only, so GTKWave can start it with
any Python 3.  GTKWave passes everything after the program name as one argument, so the mode
and its table are one word:

    gtkw_filter.py float              # IEEE binary32 (8 hex digits) or binary64 (16) as a number
    gtkw_filter.py enum:0=NOP,1=ADD   # an ISA field or CSR shown by member name
    gtkw_filter.py flags:1=NV,2=DZ    # a flag set shown as NAME|NAME (0 shows as "-")

A value that is not plain hex (``x``/``z`` bits) is passed through unchanged.
"""

import math
import struct
import sys


def float_text(digits):
    """The shortest decimal that reads back as the same binary32/binary64 value."""
    fmt, n = (">f", 8) if len(digits) <= 8 else (">d", 16)
    raw = bytes.fromhex(digits.rjust(n, "0")[-n:])
    x = struct.unpack(fmt, raw)[0]
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "+inf" if x > 0 else "-inf"
    for prec in range(1, 18):
        text = f"{x:.{prec}g}"
        try:
            if struct.pack(fmt, float(text)) == raw:
                return text
        except OverflowError:        # rounded past the largest finite binary32
            continue
    return repr(x)


def parse_members(spec):
    members = {}
    for item in spec.split(","):
        value, _, name = item.partition("=")
        members[int(value)] = name
    return members


def translator(argv):
    mode, _, spec = (argv[0] if argv else "float").partition(":")
    if mode == "float":
        return float_text
    members = parse_members(spec) if spec else {}
    if mode == "enum":
        return lambda digits: members.get(int(digits, 16), f"?{int(digits, 16)}")
    if mode == "flags":
        def flags(digits):
            v = int(digits, 16)
            names = [name for bit, name in sorted(members.items()) if v & bit]
            return "|".join(names) or "-"
        return flags
    raise SystemExit(f"gtkw_filter.py: unknown mode {mode!r} (float, enum or flags)")


def main(argv=None):
    translate = translator(sys.argv[1:] if argv is None else argv)
    for line in sys.stdin:
        digits = line.strip()
        try:
            text = translate(digits)
        except (ValueError, OverflowError):
            text = digits
        sys.stdout.write(text + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
