"""Running compiled kernels: input validation, data-memory placement, engines, output decoding."""

import math

import numpy as np

from rtl import isa

from .trace import bits_to_float, evaluate_bits, float_to_bits

__all__ = ["InputError", "check_inputs", "to_bits", "assemble", "run_compiled", "expected_bits", "decode"]


class InputError(ValueError):
    """Bad kernel inputs (missing, unknown, wrong shape, not finite numbers); one-line message."""


def check_inputs(kernel, spec, shapes, inputs: dict, allow_matrix_gains=False) -> dict:
    """Validate a JSON-style dict against the kernel's inputs; returns name -> float64 array."""
    if not isinstance(inputs, dict):
        raise InputError("inputs must be a JSON object of named arrays")
    missing = [k for k in spec.inputs if k not in inputs]
    if missing:
        raise InputError(f"kernel '{kernel}': missing input(s) {', '.join(missing)}")
    unknown = [k for k in inputs if k not in spec.inputs and k not in spec.optional]
    if unknown:
        raise InputError(f"kernel '{kernel}': unknown input(s) {', '.join(unknown)} "
                         f"(expects {', '.join(spec.inputs + spec.optional)})")
    out = {}
    for k, v in inputs.items():
        bad = _non_number(v)
        if bad is not None:
            raise InputError(f"input {k}: must be a number or a (nested) array of numbers, found {bad}")
        try:
            a = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"input {k}: must be a number or a (nested) array of numbers (ragged arrays "
                             "are not)") from None
        want = shapes[k]
        if a.shape != want and not (allow_matrix_gains and k in ("A", "B", "E") and a.shape == (6, 6)):
            raise InputError(f"input {k}: expected shape {list(want)}, got {list(a.shape)}")
        if not np.all(np.isfinite(a)):
            raise InputError(f"input {k}: values must be finite")
        out[k] = a
    return out


def _non_number(v):
    """None if ``v`` is a number or a nested list of numbers (JSON ``true`` is not a number), else a
    short description of the first thing that is not."""
    if isinstance(v, bool):
        return f"{str(v).lower()} (a boolean)"
    if isinstance(v, (int, float, np.integer, np.floating)):
        return None
    if isinstance(v, (list, tuple)):
        for item in v:
            bad = _non_number(item)
            if bad is not None:
                return bad
        return None
    if isinstance(v, np.ndarray) and v.dtype.kind in "iuf":
        return None
    return repr(v)[:40]


def to_bits(a, fmt) -> np.ndarray:
    return np.array([float_to_bits(float(x), fmt) for x in np.ravel(a)], dtype=np.uint64)


def decode(bits, fmt, shape):
    vals = [bits_to_float(int(b), fmt) for b in np.ravel(bits)]
    return np.array(vals, dtype=np.float64).reshape(shape)


def assemble(ck):
    from microasm.assembler import assemble_text
    return assemble_text(ck.uasm, f"{ck.name}.uasm", fmt=ck.fmt)


def expected_bits(ck, values: dict) -> dict:
    """The bit-exact expected outputs (one sample): name -> uint64 array (flat)."""
    F = isa.FORMATS[ck.fmt]
    bits = {k: to_bits(values[k], F).reshape(1, -1) for k in ck.inputs}
    return {k: v[0] for k, v in evaluate_bits(ck.graph, F, bits).items()}


def run_compiled(ck, values: dict, engine="iss", image=None):
    """Run on a program engine (``iss``, ``amaranth`` or ``verilator``): (outputs name -> flat uint64
    bits, RunResult)."""
    from microasm.engines import run_image
    F = isa.FORMATS[ck.fmt]
    image = assemble(ck) if image is None else image
    data = list(image.data)
    for k, (sym, _shape) in ck.inputs.items():
        s = image.symbols[sym]
        b = to_bits(values[k], F)
        end = s.address + len(b)
        if len(data) < end:
            data.extend([0] * (end - len(data)))
        data[s.address:end] = [int(x) for x in b]
    image.data = data
    res = run_image(image, engine, rounding=isa.RoundingMode.RNE, ftz=False, cycle_limit=0)
    outs = {}
    for k, (sym, shape) in ck.outputs.items():
        s = image.symbols[sym]
        size = int(np.prod(shape)) if shape else 1
        outs[k] = np.array(res.dmem[s.address:s.address + size], dtype=np.uint64)
    return outs, res


def json_value(x):
    if isinstance(x, np.ndarray):
        return [json_value(v) for v in x] if x.ndim else json_value(x.item())
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x
