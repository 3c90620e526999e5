"""ISS speed: microinstructions per second on the example programs and on a long loop.

    python benchmarks/bench_iss.py

Prints microinstructions/s and cycles/s per program (best of a few runs; the machine is noisy)."""

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from golden.iss import ISS  # noqa: E402
from microasm.assembler import assemble_file, assemble_text  # noqa: E402

# the add-slot operations of the loop body are all fadd operations (add, sub, add): one latency,
# so their results land on write port A in distinct cycles of the 4-cycle body at any fadd latency
LONG = """
.data
a: .float 1.5, 2.5, 3.5, 4.5
out: .space 4
.text
        ld f1, [a] | ldi ar1, out
        stride ar1, 0
        loop 20000, e
        ld f2, [a + 1] | add f3, f1, f1 | mul f4, f1, f1
        ld f5, [a + 2] | sub f6, f1, f1 | mul f7, f1, f1 | ldi ar2, 7
        st f1, [ar1 + 1]+ | add f10, f1, f2 | mul f9, f1, f1
e:      st f2, [out + li]
        halt
"""


def bench(name, image, repeat=3):
    iss = ISS(image)
    best = None
    for _ in range(repeat):
        t = time.perf_counter()
        r = iss.run()
        dt = time.perf_counter() - t
        best = dt if best is None or dt < best else best
    print(f"{name:<16} {r.issued:>8} instr {r.cycles:>8} cycles  {r.issued / best:>10,.0f} instr/s "
          f"{r.cycles / best:>10,.0f} cycles/s")
    return r.issued / best


def main():
    for p in sorted((ROOT / "examples").glob("*.uasm")):
        bench(p.stem, assemble_file(p))
    rate = bench("fp-loop", assemble_text(LONG, "long"))
    print(f"target >= 100,000 microinstructions/s: {'met' if rate >= 100_000 else 'NOT met'}")


if __name__ == "__main__":
    main()
