"""Every kernel, the four built-in robots (two spatial, two planar with m = 2 and 3): compiled,
assembled (the static checker proves the timing), run on the ISS; the outputs must equal the
bit-exact evaluation of the traced graph, and the float64 reference within the float32 bounds
derived in docs/kernels.md.  About 40 s (le_terms and seraji dominate); the binary64 builds of a
few kernels are checked too."""

import zlib
from functools import cache

import numpy as np
import pytest

from golden import robot as ref
from golden.robots import load_robot
from microasm.kernels.kernels import DLS_LAMBDA2, KERNELS, TABLE1, c_zero_pattern, compile_kernel, sample_inputs
from microasm.kernels.runner import assemble, decode, expected_bits, run_compiled
from rtl import isa

ROBOTS = ("puma560", "stanford", "planar2", "planar3")
NAMES = tuple(KERNELS)
SOLVED = {"qdd"}                              # outputs of the damped solve
DIFFERENCES = {"xe", "xe_base", "X_es"}        # small differences of O(1) poses: scale >= 1


@cache
def robot(name):
    return load_robot(name)


@cache
def compiled(kernel, rname, fmt="binary32"):
    ck = compile_kernel(kernel, robot(rname), fmt)
    return ck, assemble(ck)


def reference(kernel, rb, v):
    if kernel == "kinematics":
        return {**ref.fk(rb, v["q"]), **ref.jacobian(rb, v["q"], v["qd"])}
    return ref.evaluate(kernel, rb, v)


def check_against_reference(kernel, rb, ck, outs, v, fmt):
    F = isa.FORMATS[fmt]
    u = 2.0 ** -F.precision
    rtol = 1024 * u                     # 6e-5 for binary32, 1.1e-13 for binary64
    r = reference(kernel, rb, v)
    checked = 0
    for k, bits in outs.items():
        if k not in r or k == "lambda2":
            continue
        ours = decode(bits, F, ck.outputs[k][1])
        want = np.asarray(r[k], dtype=np.float64)
        scale = max(float(np.max(np.abs(want))), 1.0 if k in DIFFERENCES else 1e-300)
        tol = rtol * scale
        if k in SOLVED:
            s = np.linalg.svd(ref.jacobian_matrix(rb, v["q"]), compute_uv=False)
            kappa = s[0] / s[-1]
            tol = (64 * u * kappa ** 2 + DLS_LAMBDA2 / s[-1] ** 2) * scale
        err = float(np.max(np.abs(ours - want)))
        assert err <= tol, f"{kernel}.{k}: error {err:.3g} > {tol:.3g}"
        checked += 1
    assert checked


# the quick tier runs every kernel on every robot but the Stanford arm (a second six-joint arm
# after the PUMA 560), which the slow tier adds
@pytest.mark.parametrize("rname", [pytest.param(r, marks=pytest.mark.slow) if r == "stanford" else r for r in ROBOTS])
@pytest.mark.parametrize("kernel", NAMES)
def test_kernel_iss_bit_exact_and_reference(kernel, rname):
    ck, img = compiled(kernel, rname)
    assert not img.warnings
    rng = np.random.default_rng(zlib.crc32(f"{kernel}/{rname}".encode()))
    for _ in range(2):
        v = sample_inputs(kernel, robot(rname), rng)
        outs, res = run_compiled(ck, v, image=img)
        assert res.halt_reason == isa.HaltReason.HALT
        assert res.cycles == ck.cycles
        exp = expected_bits(ck, v)
        for k in outs:
            assert list(outs[k]) == list(exp[k]), f"{kernel}.{k} differs from the graph evaluation"
        check_against_reference(kernel, robot(rname), ck, outs, v, "binary32")
    assert ck.lower_bound <= ck.cycles


@pytest.mark.parametrize("kernel", ["fk", "jacobian", "rnea", "le_accumulate", "controller"])
def test_binary64_kernels(kernel):
    ck, img = compiled(kernel, "puma560", "binary64")
    v = sample_inputs(kernel, robot("puma560"), np.random.default_rng(11))
    outs, res = run_compiled(ck, v, image=img)
    exp = expected_bits(ck, v)
    assert all(list(outs[k]) == list(exp[k]) for k in outs)
    check_against_reference(kernel, robot("puma560"), ck, outs, v, "binary64")


def test_puma_counts_against_table1():
    """Operation counts at or below the RAP paper's Table 1 (PUMA 560) where a kernel covers a row."""
    rows = {"kinematics": "kinematics", "accumulation": "le_accumulate", "dynamics_terms": "le_terms"}
    for term, kernel in rows.items():
        c = compiled(kernel, "puma560")[0].counts
        t = TABLE1[term]
        assert c["mul"] <= t["mul"] and c["add"] <= t["add"], (term, c)
        if t["transcendental"] is not None:
            assert c["sincos"] + c["atan2"] + c["sqrt"] <= t["transcendental"]
    c = compiled("rnea", "puma560")[0].counts
    assert c["mul"] <= 300 and c["add"] <= 250, c
    from microasm.kernels.cli import report_data
    data = report_data(robot("puma560"), kernels=("kinematics", "controller"))
    law = {t["term"]: t for t in data["table1"]}["controller"]
    assert law["mul"] <= TABLE1["controller"]["mul"] and law["add"] <= TABLE1["controller"]["add"], law


@pytest.mark.parametrize("rname", ROBOTS)
def test_mass_matrix_scalar_formulation(rname):
    """golden.robot_scalar.mass_matrix (composite rigid bodies) equals the Uicker-Kahn M in float64."""
    from golden.robot_scalar import mass_matrix
    rb = robot(rname)
    v = sample_inputs("rnea", rb, np.random.default_rng(4))
    M = np.asarray(mass_matrix(rb, list(v["q"])))
    want = ref.le_terms(rb, v["q"])["M"]
    assert np.max(np.abs(M - want)) <= 1e-12 * np.max(np.abs(want))
    assert np.array_equal(M, M.T)


def test_le_accumulate_structural_zeros():
    """C_iik = 1/2 dM_ii/dq_k is zero for k <= i in every serial arm; the traced le_terms proves it."""
    for rname in ROBOTS:
        z = c_zero_pattern(robot(rname))
        for i in range(robot(rname).n):
            for k in range(i + 1):
                assert (i, i, k) in z and (i, k, i) in z


def test_controller_near_singularity_is_bounded():
    """At the PUMA's wrist singularity (q5 = 0) the damped solve stays finite and bounded:
    |q''| <= |rhs| / (2 lambda) exactly; float32 rounding of J^T J (~1e-7) perturbs lambda^2 = 1e-6 by
    up to ~10 %, so the test allows a factor 2."""
    rb = robot("puma560")
    ck, img = compiled("controller", "puma560")
    v = sample_inputs("controller", rb, np.random.default_rng(2))
    v["q"][4] = 0.0
    outs, _ = run_compiled(ck, v, image=img)
    qdd = decode(outs["qdd"], isa.FORMATS["binary32"], (6,))
    assert np.all(np.isfinite(qdd))
    r = ref.evaluate("controller", rb, v)
    rhs = np.asarray(r["xdd"]) - ref.jdot_qd(rb, v["q"], v["qd"])
    bound = np.linalg.norm(rhs) / (2 * DLS_LAMBDA2 ** 0.5)
    assert np.linalg.norm(qdd) <= 2 * bound
    print(f"|qdd| = {np.linalg.norm(qdd):.4g}, bound {bound:.4g}")
