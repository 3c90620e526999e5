"""Linked control programs (issue 9 item 2): one image, several entry points, one data layout.

For each controller and robot, a sequence of periods runs on the ISS through ``microasm.host.Session``
with the state carried in RAP memory (M, C, g from ``refresh`` read by ``period``; Seraji's integrals
read and written by ``period``); after every call every output and state variable equals, bit for
bit, the evaluation of the traced graphs in the same order (``BitSession``), the cycle count is the
compiled one, and the float64 reference of the same program (``ReferenceSession``) agrees within
float32 bounds.  About 10 s (the PUMA 560 programs and the tool frame, slow: 40 s more)."""

import zlib

import numpy as np
import pytest

from golden import robot as ref
from golden.robots import load_robot
from microasm.host import Session
from microasm.kernels.compile import CompileError
from microasm.kernels.kernels import sample_inputs
from microasm.kernels.link import BitSession, EntrySpec, LinkError, link, symbol_of
from microasm.kernels.programs import CONTROLLERS, OPTIONS, ProgramError, ReferenceSession, build, damped_solve
from microasm.kernels.trace import Graph
from rtl import isa

# the PUMA 560 programs take ~10 s each (compiling le_terms, evaluating its graph): slow tier
ROBOTS = ("planar2", "planar3", pytest.param("puma560", marks=pytest.mark.slow))
U32 = 2.0 ** -isa.FORMATS["binary32"].precision


def period_inputs(p, rng, q=None):
    """Realistic inputs of one period: a configuration away from singularities, a desired pose near
    the actual one, small velocities; the measured wrench for the force loop."""
    rb = p.robot
    v = sample_inputs("controller", rb, rng)
    if q is not None:
        v["q"] = q
    out = {"q": v["q"], "qd": v["qd"], "Td": v["Td"], "vd": v["vd"], "xdd_ff": rng.uniform(-0.5, 0.5, rb.m),
           "F": rng.uniform(-5, 5, 6)}
    x = ref.fk(rb, v["q"])["x"]
    out.update(R=x + rng.uniform(-0.02, 0.02, rb.m), Rd=rng.uniform(-0.2, 0.2, rb.m),
               Rdd=rng.uniform(-0.5, 0.5, rb.m))
    return {k: out[k] for k in p.inputs}


def params(p, rng):
    m = p.robot.m
    vals = {"A": rng.uniform(20, 60, m), "B": rng.uniform(8, 15, m), "Fd": rng.uniform(-5, 5, 6),
            "Rc": ref.R_from_rpy(rng.uniform(-1, 1, 3)), "S": rng.integers(0, 2, 6).astype(float),
            "E": rng.uniform(500, 2000, 6), "dt": 1e-3, "w_p": rng.uniform(1, 10, m), "w_v": rng.uniform(0.5, 2, m),
            "h_tau": rng.uniform(1e-3, 3e-3), "h_le": rng.uniform(1e-3, 1e-2)}
    for k in p.params:
        vals.setdefault(k, rng.uniform(0.1, 5))
    return {k: np.ravel(vals[k]) for k in p.params}


def tolerance(name, want, p, v):
    """The program's format against float64 for one output: 1024 u of the output's scale (at least 1
    for the small differences x_e), widened by kappa(J)^2 for the solve and what the solve feeds."""
    u = 2.0 ** -isa.FORMATS[p.fmt].precision
    scale = max(float(np.max(np.abs(want))), 1.0 if name.startswith("x") else 1e-30)
    tol = 1024 * u * scale
    if name in ("qdd", "tau"):
        s = np.linalg.svd(ref.jacobian(p.robot, v["q"], v["qd"])["J"], compute_uv=False)
        tol += 64 * u * (s[0] / s[-1]) ** 2 * scale
    return tol


@pytest.mark.parametrize("rname", ROBOTS)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_program_sequence_on_iss(controller, rname):
    run_sequence(controller, rname, "binary32")


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_program_sequence_binary64(controller):
    run_sequence(controller, "planar2", "binary64")


def test_program_sequence_without_midpoint():
    """Option midpoint off: the model at the sample (no h_tau, h_le parameters)."""
    p = run_sequence("prescribed", "planar3", "binary32", midpoint=False)
    assert set(p.params) == {"A", "B"}


def run_sequence(controller, rname, fmt, **options):
    rb = load_robot(rname)
    p = build(controller, rb, fmt=fmt, k=2, **options)
    assert set(p.entries) == ({"period", "refresh", "period_refresh"} if controller != "seraji" else {"period"})
    assert not p.image.warnings
    for label in p.entries.values():
        assert p.image.symbols[label].section == "text"
    rng = np.random.default_rng(zlib.crc32(f"{controller}/{rname}".encode()))
    gains = params(p, rng)
    watch = [s for s, _ in p.outputs.values()] + [s for s, _ in p.state.values()]
    q = None
    with Session(p.image, engine="iss") as iss, BitSession(p.linked) as bits, ReferenceSession(p) as f64:
        for s in (iss, bits, f64):
            for k, val in gains.items():
                s.write(p.params[k][0], val)
            for k, val in p.initial_state().items():
                s.write(p.state[k][0], val)
        for i in range(3):
            v = period_inputs(p, rng, q)
            ins = {p.inputs[k][0]: np.ravel(val) for k, val in v.items()}
            roles = p.calls(i)
            assert roles == (["period_refresh"] if controller != "seraji" and i % 2 == 0 else ["period"])
            for role in roles:
                r = iss.call(p.entries[role], inputs=ins, outputs=watch)
                e = bits.call(p.entries[role], inputs=ins, outputs=watch)
                f = f64.call(p.entries[role], inputs=ins, outputs=watch)
                assert r.halt_reason == isa.HaltReason.HALT and r.cycles == p.cycles[role] == e.cycles
                for sym in watch:
                    assert np.array_equal(r.bits[sym], e.bits[sym]), f"period {i} {role}: {sym} differs"
            for name, (sym, _) in p.outputs.items():
                tol = tolerance(name, f.outputs[sym], p, v)
                err = float(np.max(np.abs(r.outputs[sym] - f.outputs[sym])))
                assert err <= tol, f"period {i}: {name} error {err:.3g} > {tol:.3g}"
            q = v["q"] + 0.01 * v["qd"]         # the next period near this one (M, C, g one period old)
    return p


def test_le_terms_stay_in_memory():
    """The period entry reads M, C, g where refresh wrote them: no host round trip, and a stale
    refresh (k > 1) gives the torque of the old terms (those of q + h_le q', option midpoint)."""
    rb = load_robot("planar2")
    p = build("prescribed", rb, k=3)
    assert p.calls(0) == ["period_refresh"] and p.calls(1) == p.calls(2) == ["period"] and p.calls(3) == p.calls(0)
    assert p.worst_case_cycles == max(p.cycles["period_refresh"], p.cycles["period"])
    period = p.linked.entries["period"]
    assert {"M", "C", "g"} <= set(period.reads) and not {"M", "C", "g"} & set(p.inputs)
    rng = np.random.default_rng(3)
    v0, v1 = period_inputs(p, rng), period_inputs(p, rng)
    gains = params(p, rng)
    with Session(p.image, engine="iss") as s:
        for k, val in gains.items():
            s.write(p.params[k][0], val)
        s.call("refresh", inputs={p.inputs["q"][0]: v0["q"], p.inputs["qd"][0]: v0["qd"]})
        s.call("period", inputs={p.inputs[k][0]: np.ravel(x) for k, x in v1.items()})
        M = s.read("v_M").reshape(2, 2)
    want = ref.le_terms(rb, v0["q"] + gains["h_le"] * v0["qd"])["M"]
    assert np.max(np.abs(M - want)) <= 1024 * U32 * np.max(np.abs(want))
    assert not np.allclose(want, ref.le_terms(rb, v1["q"])["M"])        # the terms of v0, not of v1


@pytest.mark.parametrize("controller", ["prescribed", "force"])
def test_fused_refresh_equals_refresh_then_period(controller):
    """period_refresh (le_terms, the controller and the accumulation in one schedule) gives the bits
    of refresh followed by period, outputs and stored M, C, g alike, in fewer cycles."""
    p = build(controller, load_robot("planar3"))
    assert p.cycles["period_refresh"] < p.cycles["refresh"] + p.cycles["period"]
    rng = np.random.default_rng(7)
    gains = params(p, rng)
    ins = {p.inputs[k][0]: np.ravel(x) for k, x in period_inputs(p, rng).items()}
    watch = [s for s, _ in p.outputs.values()] + [s for s, _ in p.state.values()]
    with Session(p.image, engine="iss") as a, Session(p.image, engine="iss") as b:
        for s in (a, b):
            for k, val in gains.items():
                s.write(p.params[k][0], val)
        a.call("refresh", inputs=ins)
        ra = a.call("period", outputs=watch)
        rb = b.call("period_refresh", inputs=ins, outputs=watch)
    for sym in watch:
        assert np.array_equal(ra.bits[sym], rb.bits[sym]), sym


def test_seraji_state_persists():
    """Calling the Seraji period twice with the same inputs gives different torques (the integrals
    advanced in RAP memory), and restoring the state restores the torque."""
    p = build("seraji", load_robot("planar2"))
    rng = np.random.default_rng(5)
    v = period_inputs(p, rng)
    ins = {p.inputs[k][0]: np.ravel(x) for k, x in v.items()}
    with Session(p.image, engine="iss") as s:
        for k, val in params(p, rng).items():
            s.write(p.params[k][0], val)
        for k, val in p.initial_state().items():
            s.write(p.state[k][0], val)
        t1 = s.call("period", inputs=ins, outputs=["v_tau"]).bits["v_tau"]
        t2 = s.call("period", inputs=ins, outputs=["v_tau"]).bits["v_tau"]
        assert not np.array_equal(t1, t2)
        for k, val in p.initial_state().items():
            s.write(p.state[k][0], val)
        assert np.array_equal(s.call("period", inputs=ins, outputs=["v_tau"]).bits["v_tau"], t1)


def test_alias_safe_store():
    """An entry whose output replaces its input in place (x <- x + c * x) gives the graph's bits even
    with few registers, where the scheduler must reload inputs late."""
    g = Graph()
    x = g.input("x", (12,))
    w = g.input("w", (12,))
    g.output("x", [x[i] * w[(i + 5) % 12] + x[(i + 1) % 12] * w[i] for i in range(12)])
    prog = link([EntrySpec("step", g)], host_written=("x", "w"), nregs=6)
    rng = np.random.default_rng(0)
    with Session(prog.image, engine="iss") as s, BitSession(prog) as b:
        for sess in (s, b):
            sess.write("v_x", rng.uniform(-1, 1, 12) if sess is s else s.read("v_x"))
            sess.write("v_w", np.linspace(0.5, 1.5, 12))
        for _ in range(3):
            got, want = (x.call("step", outputs=["v_x"]).bits["v_x"] for x in (s, b))
            assert np.array_equal(got, want)


def test_link_errors():
    g1, g2 = Graph(), Graph()
    g1.output("y", [g1.input("a", (2,))[0] * 2.5])
    g2.output("z", g2.input("y", (2,)))
    with pytest.raises(LinkError, match="variable y: shape"):
        link([EntrySpec("e1", g1), EntrySpec("e2", g2)])
    g3 = Graph()
    a = g3.input("a", (2,))
    g3.output("a", [a[0] * 3.0, 0.0])
    with pytest.raises(LinkError, match="constant elements"):
        link([EntrySpec("e3", g3)], host_written=("a",))
    with pytest.raises(LinkError, match="not used"):
        link([EntrySpec("e1", g1)], host_written=("b",))
    assert symbol_of("q") == "v_q"


def test_link_grows_the_microcode_memory():
    """``grow``: a program longer than the microcode memory is linked for the smallest power-of-two
    depth that holds it; the image, the ISS run and the text's header follow that depth."""
    g = Graph()
    x = g.input("a", (4,))
    g.output("y", [x[0] * x[1] + x[2] * x[3]])
    small = link([EntrySpec("e", g)], host_written=("a",))
    n = sum(e.compiled.stats["instructions"] for e in small.entries.values())
    depth = 1 << max(n - 1, 0).bit_length()            # the smallest power of two >= n
    assert small.ucode_depth == isa.DEFAULT_UCODE_DEPTH and n > depth // 2
    too_small = f"needs {n} microinstructions; microcode memory has {depth // 2}"
    with pytest.raises((LinkError, CompileError), match=too_small):
        link([EntrySpec("e", g)], host_written=("a",), ucode_depth=depth // 2)
    big = link([EntrySpec("e", g)], host_written=("a",), ucode_depth=depth // 2, grow=True)
    assert big.ucode_depth == depth and big.image.ucode_depth == depth
    assert big.uasm.startswith(f"; {n} microinstructions: a {depth}-word microcode memory")
    with Session(big.image, engine="iss") as iss:
        r = iss.call("e", inputs={"v_a": [1.5, 2.0, -0.5, 4.0]}, outputs=["v_y"])
    assert r.outputs["v_y"].tolist() == [1.0]


@pytest.mark.slow
def test_binary64_puma_program_grows_and_runs():
    """The binary64 PUMA 560 prescribed program is longer than 4096 words (the folded CORDIC): it is
    linked for an 8192-word microcode memory and runs on the ISS as the graph predicts."""
    p = run_sequence("prescribed", "puma560", "binary64")
    n = sum(e.compiled.stats["instructions"] for e in p.linked.entries.values())
    assert p.linked.ucode_depth >= n and p.image.ucode_depth == p.linked.ucode_depth
    assert p.linked.ucode_depth // 2 < max(n, isa.DEFAULT_UCODE_DEPTH + 1)


def test_program_options_and_errors():
    rb = load_robot("puma560")
    with pytest.raises(ProgramError, match="unknown controller"):
        build("pid", rb)
    with pytest.raises(ProgramError, match="k must be"):
        build("prescribed", rb, k=9)
    with pytest.raises(ProgramError, match="unknown option 'gains'"):
        build("prescribed", rb, gains=True)
    with pytest.raises(ProgramError, match="option frame"):
        build("prescribed", rb, frame="world")
    p = build("prescribed", load_robot("planar2"), feedforward=False)
    assert "xdd_ff" not in p.inputs and p.options == {"feedforward": False, "frame": "base", "midpoint": True}
    assert set(OPTIONS) == set(CONTROLLERS)


@pytest.mark.parametrize("rname", ["planar3", pytest.param("puma560", marks=pytest.mark.slow)])
def test_tool_frame_program(rname):
    """The tool-frame error (eq. 9-11): bit-exact on the ISS and equal to the float64 reference; for
    isotropic gains it commands the same acceleration as the base-frame law (for a planar arm the
    task rows are closed under the tool's rotation about z)."""
    rb = load_robot(rname)
    pt, pb = build("prescribed", rb, frame="tool"), build("prescribed", rb)
    rng = np.random.default_rng(9)
    v = period_inputs(pt, rng)
    ins = {pt.inputs[k][0]: np.ravel(x) for k, x in v.items()}
    gains = {"v_A": np.full(rb.m, 30.0), "v_B": np.full(rb.m, 11.0)}
    out = {}
    for name, p in (("tool", pt), ("base", pb)):
        with Session(p.image, engine="iss") as s, BitSession(p.linked) as b, ReferenceSession(p) as f:
            for sess in (s, b, f):
                for k, val in gains.items():
                    sess.write(k, val)
                sess.call("refresh", inputs=ins)
            r, e, fr = (x.call("period", inputs=ins, outputs=["v_xdd", "v_tau"]) for x in (s, b, f))
            assert np.array_equal(r.bits["v_tau"], e.bits["v_tau"])
            scale = np.max(np.abs(fr.outputs["v_xdd"]))
            assert np.max(np.abs(r.outputs["v_xdd"] - fr.outputs["v_xdd"])) <= 1e-3 * scale
            out[name] = fr.outputs["v_xdd"]
    assert np.allclose(out["tool"], out["base"], rtol=1e-2, atol=1e-3 * np.max(np.abs(out["base"])))


def test_damped_solve_matches_normal_equations():
    J = np.array([[1.0, 0.2], [0.1, 0.9]])
    rhs = np.array([0.3, -0.4])
    x = damped_solve(J, rhs, 1e-6)
    assert np.allclose((J.T @ J + 1e-6 * np.eye(2)) @ x, J.T @ rhs, atol=1e-14)


@pytest.mark.slow
@pytest.mark.parametrize("controller, rname", [("prescribed", "puma560"), ("force", "planar3"),
                                                ("seraji", "planar3"), ("seraji", "puma560")])
def test_program_sequence_on_verilator(controller, rname):
    """The linked program in one Verilator session (the real host bus, state carried across calls):
    the ISS's bits and cycle counts call after call."""
    p = build(controller, load_robot(rname), k=2)
    rng = np.random.default_rng(zlib.crc32(f"verilator/{controller}/{rname}".encode()))
    gains = params(p, rng)
    watch = [s for s, _ in p.outputs.values()] + [s for s, _ in p.state.values()]
    with Session(p.image, engine="iss") as iss, Session(p.image, engine="verilator") as rtl:
        for s in (iss, rtl):
            for k, val in gains.items():
                s.write(p.params[k][0], val)
            for k, val in p.initial_state().items():
                s.write(p.state[k][0], val)
        for i in range(4):
            ins = {p.inputs[k][0]: np.ravel(val) for k, val in period_inputs(p, rng).items()}
            for role in p.calls(i):
                a = iss.call(p.entries[role], inputs=ins, outputs=watch)
                b = rtl.call(p.entries[role], inputs=ins, outputs=watch)
                assert a.cycles == b.cycles and a.flags == b.flags
                for sym in watch:
                    assert np.array_equal(a.bits[sym], b.bits[sym]), f"period {i} {role}: {sym}"


def test_seraji_gains_option():
    """gains=True stores the adapted gains: bit-exact, and equal to k2 y + k1 I of the stored state
    (zero initial gains) in float64 within float32 rounding."""
    p = build("seraji", load_robot("planar2"), gains=True)
    m = p.robot.m
    assert p.outputs["gain_Kp"][1] == (m, m) and p.outputs["gain_f"][1] == (m,)
    rng = np.random.default_rng(11)
    gains = params(p, rng)
    ins = {p.inputs[k][0]: np.ravel(x) for k, x in period_inputs(p, rng).items()}
    watch = [s for s, _ in p.outputs.values()] + [s for s, _ in p.state.values()]
    with Session(p.image, engine="iss") as s, BitSession(p.linked) as b:
        for x in (s, b):
            for k, val in gains.items():
                x.write(p.params[k][0], val)
            for k, val in p.initial_state().items():
                x.write(p.state[k][0], val)
        for _ in range(2):
            r, e = (x.call("period", inputs=ins, outputs=watch) for x in (s, b))
            assert all(np.array_equal(r.bits[k], e.bits[k]) for k in watch)
    k1, k2 = gains["alpha1"][0], gains["alpha2"][0]
    want = k2 * r.outputs["v_y_Kp"] + k1 * r.outputs["v_I_Kp"]
    assert np.max(np.abs(r.outputs["v_gain_Kp"] - want)) <= 1024 * U32 * np.max(np.abs(want))
