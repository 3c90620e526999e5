"""Every kernel for the four built-in robots on the Verilator build of the RAP core: the same bits and the same
cycle count as the ISS (one batch, one process launch).  Slow: ~6 s with the Verilator build
cached (rtl/sim/verilator.py), a few minutes when it must be built."""

import numpy as np
import pytest

from golden.iss import ISS
from golden.robots import load_robot
from microasm.kernels.kernels import KERNELS, compile_kernel, sample_inputs
from microasm.kernels.runner import assemble, to_bits
from rtl import isa

pytestmark = pytest.mark.slow


def _image_with_inputs(ck, values):
    img = assemble(ck)
    F = isa.FORMATS[ck.fmt]
    data = list(img.data)
    for k, (sym, _shape) in ck.inputs.items():
        s = img.symbols[sym]
        b = [int(x) for x in to_bits(values[k], F)]
        if len(data) < s.address + len(b):
            data.extend([0] * (s.address + len(b) - len(data)))
        data[s.address:s.address + len(b)] = b
    img.data = data
    return img


def test_kernels_on_verilator_match_iss():
    from microasm import engines
    images = []
    for rname in ("puma560", "stanford", "planar2", "planar3"):
        rb = load_robot(rname)
        for name in KERNELS:
            ck = compile_kernel(name, rb)
            v = sample_inputs(name, rb, np.random.default_rng(3))
            images.append((f"{rname}/{name}", ck, _image_with_inputs(ck, v)))
    results = engines.run_batch([img for _, _, img in images])     # an engine error fails the test
    for (label, ck, img), res in zip(images, results):
        want = ISS(img).run()
        assert res.halt_reason == isa.HaltReason.HALT, label
        assert res.cycles == want.cycles == ck.cycles, label
        for _k, (sym, _shape) in ck.outputs.items():
            s = img.symbols[sym]
            assert res.dmem[s.address:s.address + s.size] == want.dmem[s.address:s.address + s.size], label
