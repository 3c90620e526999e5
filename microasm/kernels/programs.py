"""Control programs: the kernels a Cartesian controller needs, linked into one RAP image.

``build(controller, robot, fmt="binary32", k=1, **options) -> ControlProgram``; controllers
(:data:`CONTROLLERS`) and their options (:data:`OPTIONS`):

* ``prescribed`` — prescribed error dynamics (RAP paper eq. 21-22) and the Lagrange-Euler torque
  tau = M q'' + q'^T C q' + g.  Entries: ``period`` (kinematics, Cartesian error, the commanded
  acceleration A x_e + B x'_e (+ x''_ff), the damped solve for q'', the accumulation of tau, in one
  schedule), ``refresh`` (``le_terms``: M, C, g at the current q, kept in RAP memory for the
  period entry) and ``period_refresh`` (both in one schedule: the bits of ``refresh`` then
  ``period``, in fewer cycles).  Options: ``feedforward`` (default True: the desired acceleration ``xdd_ff`` is
  an input added to the feedback), ``frame`` ("base", default, or "tool": the error and the gains
  in the end-effector frame as eq. 9-11 form it, the gains on its task rows).  The base frame is the
  default because the trajectories, the gains and the measured responses are all per base axis:
  with the tool frame the gain matrix seen from the base rotates with the tool, and a non-isotropic
  A or B couples the base axes.  ``midpoint`` (default True): the torque is held over the period
  while the arm moves, so the model is evaluated at the state predicted to the middle of that hold:
  J and J' q' at q + h q' + h^2/2 q''_0, q' + h q''_0 (q''_0 the solve at the sample, then solved
  again), the velocity terms of the torque at q' + h q'', M, C, g at q + h_le q'; the horizons
  ``h_tau`` = h (delay + t_p / 2) and ``h_le`` (delay + k t_p / 2) are parameters.  The error is
  still that of the sample, so the prescribed (sampled) dynamics are unchanged; the cross-axis
  coupling of a step drops from first to second order in t_p (docs/loop.md).
* ``force`` — the force/compliance loop (eq. 23-28) with the same torque and refresh, plus the
  contact wrench J^T F (option ``contact``, default True: so the force settles to F_d with the
  prescribed compliance dynamics instead of being resisted by the arm's inertia).
* ``seraji`` — Seraji's adaptive controller (Seraji eq. 23, 39-51): the kinematics on RAP give the
  errors E (the task rows of the base-frame pose error, as the prescribed controller forms it from
  the desired pose Td: p_d - p and vee(skew(R_d R^T)), so E = R - X to first order without any
  coordinates of the orientation) and E' = R' - J q', one adaptation step (trapezoidal integrals,
  kept in RAP memory between periods: the state variables are read and written by ``period``), the
  control law F and tau = J^T F.  R, R' (the desired twist), R'' are the reference signals of the
  feedforward terms.  Option ``gains`` (default False) also stores the adapted gains
  (``gain_f``, ``gain_Kp``, ... ``gain_A``) every period; they are G0 + k2 y + k1 I of the state.

Per-period protocol (what the host does; see ``docs/kernels.md``):

1. Once: write every ``params`` variable (gains) and every ``initial_state()`` variable.
2. Period i: write the ``inputs`` of that period (sensors q, q'; desired pose, twist, acceleration;
   the measured wrench for ``force``), call the entries ``calls(i)`` in order (``["period_refresh"]``
   when i % k == 0, else ``["period"]``; Seraji: ``["period"]``), read ``outputs`` (tau and what
   the loop reports).  The cycles of period i are the sum of those calls'
   (``period_cycles(i)``; ``worst_case_cycles``).

Variables are data symbols ``v_<name>`` (``inputs``, ``params``, ``outputs``, ``state`` map a name to
(symbol, shape)).  Cartesian vectors have the robot's task dimension m (``robot.task`` rows of
[v; w]; 6 for a spatial arm); the force loop's wrench, S, E stay 6-vectors (frame C).

:class:`ReferenceSession` runs the same program's mathematics in float64 (:mod:`golden.robot`, the
same damped normal equations (J^T J + lambda^2 I) q'' = J^T rhs with lambda^2 = ``DLS_LAMBDA2``,
the same refresh of M, C, g) behind the interface of :class:`microasm.host.Session`;
:class:`microasm.kernels.link.BitSession` gives the bit-exact expected results of the ISS.
"""

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from golden import robot as ref
from golden import robot_scalar as rs
from rtl import isa

from . import kernels as K
from .kernels import DLS_LAMBDA2, le_terms_traced, trace_kernel
from .link import BitSession, EntrySpec, LinkError, SessionResult, _MemorySession, link, symbol_of
from .trace import Graph

__all__ = ["CONTROLLERS", "OPTIONS", "ControlProgram", "ProgramError", "build", "ReferenceSession",
           "BitSession", "damped_solve", "SERAJI_SCALARS", "link_kernels", "summary"]

CONTROLLERS = ("prescribed", "force", "seraji")
# controller -> option -> (default, allowed values or a type)
OPTIONS = {
    "prescribed": {"feedforward": (True, bool), "frame": ("base", ("base", "tool")), "midpoint": (True, bool)},
    "force": {"feedforward": (False, bool), "contact": (True, bool)},
    "seraji": {"gains": (False, bool)},
}
K_RANGE = (1, 8)                 # the refresh interval k (periods)
SERAJI_SCALARS = ("dt",) + K._SERAJI_GAINS
SERAJI_STATE = K._SERAJI_STATE


class ProgramError(ValueError):
    """An unknown controller or option, a bad k, or a robot the controller cannot serve."""


@dataclass
class ControlProgram:
    """A linked control program; see the module docstring for the per-period protocol."""
    controller: str
    robot: object
    fmt: str
    k: int
    options: dict
    linked: object                  # microasm.kernels.link.LinkedProgram
    entries: dict                   # role -> code label
    inputs: dict                    # name -> (symbol, shape): written every period
    params: dict                    # name -> (symbol, shape): written once
    outputs: dict                   # name -> (symbol, shape): read every period
    state: dict                     # name -> (symbol, shape): kept in RAP memory
    cycles: dict = field(default_factory=dict)    # role -> cycles of one call

    @property
    def image(self):
        return self.linked.image

    @property
    def uasm(self):
        return self.linked.uasm

    @property
    def m(self):
        return self.robot.m

    @property
    def task(self):
        return self.robot.task

    def calls(self, i):
        """The roles to call in period ``i`` (from 0), in order: ``period_refresh`` (M, C, g at the
        current q, then the period with them, in one schedule: the same bits as ``refresh`` followed by
        ``period``) when i % k == 0, else ``period``."""
        if "refresh" in self.entries and i % self.k == 0:
            return ["period_refresh"]
        return ["period"]

    def period_cycles(self, i):
        return sum(self.cycles[r] for r in self.calls(i))

    @property
    def worst_case_cycles(self):
        return max(self.period_cycles(i) for i in range(self.k))

    def initial_state(self):
        """name -> float64 array to write once before period 0 (zero integrals for Seraji; the
        refresh of period 0 writes M, C, g)."""
        if self.controller != "seraji":
            return {}
        return {k: np.zeros(shape) for k, (_, shape) in self.state.items()}


def _check_options(controller, k, options):
    if controller not in CONTROLLERS:
        raise ProgramError(f"unknown controller '{controller}' (known: {', '.join(CONTROLLERS)})")
    if not isinstance(k, int) or not K_RANGE[0] <= k <= K_RANGE[1]:
        raise ProgramError(f"k must be an integer from {K_RANGE[0]} to {K_RANGE[1]}, not {k!r}")
    spec = OPTIONS[controller]
    bad = [o for o in options if o not in spec]
    if bad:
        raise ProgramError(f"controller '{controller}': unknown option '{bad[0]}' "
                           f"(options: {', '.join(spec) or 'none'})")
    out = {}
    for name, (default, allowed) in spec.items():
        v = options.get(name, default)
        if (isinstance(allowed, type) and not isinstance(v, allowed)) or \
                (isinstance(allowed, tuple) and v not in allowed):
            want = allowed.__name__ if isinstance(allowed, type) else " or ".join(allowed)
            raise ProgramError(f"option {name}: expected {want}, not {v!r}")
        out[name] = v
    return out


# ----------------------------------------------------------------------------------------------
# traced entries
# ----------------------------------------------------------------------------------------------

def _inputs(g, robot, names):
    shapes = K.input_shapes(robot, "controller")
    return {k: g.input(k, shapes[k]) for k in names}


def _predicted(x, xd, h):
    """x + h x' (traced): a joint quantity predicted ``h`` seconds ahead."""
    return [x[i] + h * xd[i] for i in range(len(x))]


def _le_terms(robot, g, q, qd=None, h_le=None):
    """M, C, g at q or, given the horizon ``h_le``, at q + h_le q' (the middle of the periods the
    terms serve, see :func:`_accumulate`)."""
    if h_le is None:
        return le_terms_traced(robot, g, q)
    return le_terms_traced(robot, g, _predicted(q, qd, h_le), wrt=q)


def _refresh_graph(robot, midpoint=False):
    g = Graph()
    inp = _inputs(g, robot, ["q", "qd", "h_le"] if midpoint else ["q"])
    M, C, gv = _le_terms(robot, g, inp["q"], inp.get("qd"), inp.get("h_le"))
    g.output("M", M)
    g.output("C", C)
    g.output("g", gv)
    return g


def _tool_frame_law(robot, g, inp):
    """Eq. 9-11 in the end-effector frame: x_e from T^-1 T_d, x'_e = diag(R^T, R^T)(v_d - J q'), the
    gains on the task rows of those, A x_e + B x'_e rotated into the base frame (+ x''_ff, base);
    for m < 6 the desired twist's other rows are zero and the gains' other rows are zero."""
    T, _, J, jdq, xe, _, xde = K._error(robot, g, inp["q"], inp["qd"], inp["Td"], K._full6(robot, inp["vd"]))
    R = [row[:3] for row in T]
    xde_t = K._mtv(R, xde[:3]) + K._mtv(R, xde[3:])
    A, B = inp["A"], inp["B"]
    a = [0.0] * 6
    for k, i in enumerate(robot.task):
        a[i] = A[k] * xe[i] + B[k] * xde_t[i]
    xdd = K.task_rows(robot, K._mv(R, a[:3]) + K._mv(R, a[3:]))
    if "xdd_ff" in inp:
        xdd = [xdd[k] + inp["xdd_ff"][k] for k in range(robot.m)]
    qdd = K.dls_solve(K.task_rows(robot, J), [xdd[k] - jdq[i] for k, i in enumerate(robot.task)])
    return {"qdd": qdd, "xdd": xdd, "xe": K.task_rows(robot, xe), "xde": K.task_rows(robot, xde_t)}


def _midpoint_solve(robot, g, inp, xdd, qdd0):
    """Option midpoint, kinematics: q'' again from J q'' = x''_cmd - J' q' with J and J' q' at the
    state predicted to the middle of the torque's hold with the q'' of the sample, q + h q' +
    h^2/2 q''_0 and q' + h q''_0 (h = h_tau), so that the Cartesian acceleration averaged over the
    hold is x''_cmd to second order in t_p."""
    q, qd, h = inp["q"], inp["qd"], inp["h_tau"]
    half = h * h * 0.5
    qm = [q[i] + h * qd[i] + half * qdd0[i] for i in range(robot.n)]
    J, jdq = rs.jacobian(robot, qm, _predicted(qd, qdd0, h), g.ops)
    return K.dls_solve(K.task_rows(robot, J), [xdd[k] - jdq[i] for k, i in enumerate(robot.task)])


def _accumulate(robot, g, inp, qdd, fused, midpoint=False):
    """tau = M q'' + q'^T C q' + g with M, C, g read from memory, or (``fused``: the period that
    refreshes them) traced from ``le_terms`` in the same schedule and stored for the later periods.

    ``midpoint``: the torque is held while the arm moves, so the model is evaluated at the state
    predicted to the middle of the interval it acts over (docs/loop.md): q' + h_tau q'' in the
    velocity terms (h_tau = delay + t_p / 2) and M, C, g at q + h_le q' (h_le = delay + k t_p / 2,
    the middle of the k periods they serve)."""
    n = robot.n
    q, qd = inp["q"], inp["qd"]
    if fused:
        M, C, gv = _le_terms(robot, g, q, qd, inp["h_le"] if midpoint else None)
        for name, v in (("M", M), ("C", C), ("g", gv)):
            g.output(name, v)
    else:
        M, C, gv = g.input("M", (n, n)), g.input("C", (n, n, n)), g.input("g", (n,))
    if midpoint:
        qd = _predicted(qd, qdd, inp["h_tau"])
    return trace_kernel("le_accumulate", robot, g, {"M": M, "C": C, "g": gv, "qd": qd, "qdd": qdd})["tau"]


def _prescribed_graph(robot, opts, fused=False):
    g = Graph()
    names = ["q", "qd", "Td", "vd", "A", "B"] + (["xdd_ff"] if opts["feedforward"] else [])
    if opts["midpoint"]:
        names += ["h_tau", "h_le"] if fused else ["h_tau"]
    inp = _inputs(g, robot, names)
    if opts["frame"] == "tool":
        c = _tool_frame_law(robot, g, inp)
    else:
        c = trace_kernel("controller", robot, g, inp)
    if opts["midpoint"]:
        c["qdd"] = _midpoint_solve(robot, g, inp, c["xdd"], c["qdd"])
    tau = _accumulate(robot, g, inp, c["qdd"], fused, opts["midpoint"])
    for name, v in (("tau", tau), ("qdd", c["qdd"]), ("xe", c["xe"]), ("xde", c["xde"]), ("xdd", c["xdd"])):
        g.output(name, v)
    return g


def _force_graph(robot, opts, fused=False):
    g = Graph()
    names = ["q", "qd", "Td", "vd", "F", "Fd", "Rc", "S", "E", "A", "B"]
    inp = _inputs(g, robot, names)
    fl = trace_kernel("force_loop", robot, g, inp)
    xdd = fl["Xdd_d"]
    if opts["feedforward"]:
        ff = g.input("xdd_ff", (robot.m,))
        # the feedforward enters the solve's right-hand side: re-solve with it (the graph drops the other)
        J, jdq, _, _ = K._error_base(robot, g, inp["q"], inp["qd"], inp["Td"], inp["vd"])
        xdd = [xdd[i] + ff[i] for i in range(robot.m)]
        fl["qdd"] = K.dls_solve(J, [xdd[i] - jdq[i] for i in range(robot.m)])
    tau = _accumulate(robot, g, inp, fl["qdd"], fused)
    if opts["contact"]:
        J6, _ = rs.jacobian(robot, inp["q"], inp["qd"], g.ops)
        tau = [tau[i] + sum(J6[r][i] * inp["F"][r] for r in range(6)) for i in range(robot.n)]
    _, _, xe, xde = K._error_base(robot, g, inp["q"], inp["qd"], inp["Td"], inp["vd"])
    for name, v in (("tau", tau), ("qdd", fl["qdd"]), ("xe", xe), ("xde", xde), ("xdd", xdd),
                    ("X_es", fl["X_es"]), ("Xd_es", fl["Xd_es"]), ("dX_F", fl["dX_F"])):
        g.output(name, v)
    return g


def _seraji_graph(robot, opts):
    """Seraji's period: E and E' are the task rows of the base-frame pose error and of v_d - J q'
    (as the prescribed controller forms them, so no coordinates of the orientation are needed);
    R, R' = v_d, R'' are the reference signals of the feedforward terms (eq. 42-44)."""
    g = Graph()
    shapes = K.input_shapes(robot, "seraji")
    n, m = robot.n, robot.m
    q, qd, Td = g.input("q", (n,)), g.input("qd", (n,)), g.input("Td", (4, 4))
    inp = {k: g.input(k, shapes[k]) for k in ("R", "Rd", "Rdd", "w_p", "w_v") + SERAJI_SCALARS + SERAJI_STATE}
    J, _, xe, xde = K._error_base(robot, g, q, qd, Td, inp["Rd"])
    p = {k: inp[k] for k in ("w_p", "w_v") + SERAJI_SCALARS}
    F, gains, new = K.seraji_step(p, {k: inp[k] for k in SERAJI_STATE}, inp["R"], inp["Rd"], inp["Rdd"],
                                  E=xe, Ed=xde)
    tau = [sum(J[r][i] * F[r] for r in range(m)) for i in range(n)]
    outs = [("tau", tau), ("F", F), ("xe", xe), ("xde", xde)] + [(k, new[k]) for k in SERAJI_STATE]
    if opts["gains"]:
        outs += [(f"gain_{k}", gains[k]) for k in K._SERAJI_NAMES]
    for name, v in outs:
        g.output(name, v)
    return g


_ROLES = {   # controller -> (period graph builder, per-period inputs, parameters, state, has refresh)
    "prescribed": (_prescribed_graph, ("q", "qd", "Td", "vd", "xdd_ff"), ("A", "B", "h_tau", "h_le"), ("M", "C", "g"),
                   True),
    "force": (_force_graph, ("q", "qd", "Td", "vd", "xdd_ff", "F"), ("Fd", "Rc", "S", "E", "A", "B"),
              ("M", "C", "g"), True),
    "seraji": (_seraji_graph, ("q", "qd", "Td", "R", "Rd", "Rdd"), ("w_p", "w_v") + SERAJI_SCALARS, SERAJI_STATE,
               False),
}


def build(controller, robot, fmt="binary32", k=1, **options) -> ControlProgram:
    """Trace, compile and link the control program ``controller`` for ``robot`` (see the module
    docstring); ``k`` is the refresh interval of M, C, g in periods (1..8)."""
    opts = _check_options(controller, k, options)
    if fmt not in isa.FORMATS:
        raise ProgramError(f"unknown format '{fmt}' (known: {', '.join(isa.FORMATS)})")
    _, per_period, param_names, state_names, _ = _ROLES[controller]
    linked = _linked(controller, robot, fmt, tuple(sorted(opts.items())))
    period = linked.entries["period"].graph
    inputs = [v for v in per_period if v in period.inputs]
    var = linked.variables

    def table(names):
        return {v: (symbol_of(v), var[v]) for v in names}
    outputs = [v for v in period.outputs if v not in state_names]
    return ControlProgram(controller=controller, robot=robot, fmt=fmt, k=k, options=opts, linked=linked,
                          entries={label: label for label in linked.entries}, inputs=table(inputs),
                          params=table([v for v in param_names if v in var]), outputs=table(outputs),
                          state=table(state_names),
                          cycles={label: e.cycles for label, e in linked.entries.items()})


@lru_cache(maxsize=32)
def _linked(controller, robot, fmt, opts):
    """The linked program (k does not change it: the host decides when to call ``refresh``)."""
    opts = dict(opts)
    builder, per_period, param_names, state_names, refresh = _ROLES[controller]
    specs = [EntrySpec("period", builder(robot, opts))]
    if refresh:
        specs.append(EntrySpec("refresh", _refresh_graph(robot, opts.get("midpoint", False))))
        specs.append(EntrySpec("period_refresh", builder(robot, opts, fused=True)))
    inputs = [v for v in per_period if v in specs[0].graph.inputs]
    used = {v for e in specs for v in e.graph.inputs}
    host = inputs + [v for v in param_names if v in used] + (list(state_names) if controller == "seraji" else [])
    header = (f"control program {controller} for {robot.name} ({robot.source}), options {opts}",)
    try:
        return link(specs, host_written=host, fmt=fmt, header=header, grow=True)
    except LinkError as e:
        raise ProgramError(str(e)) from None


def period_work(robot, fmt="binary32"):
    """Cycles of one control period as the RAP runs it: the prescribed controller's ``period``
    entry without ``midpoint`` and feedforward, i.e. the ``controller`` kernel and the
    accumulation of tau (``le_accumulate``) traced into one graph and compiled as one schedule
    (the accumulation's velocity and gravity part runs while the controller's solve does)."""
    opts = _check_options("prescribed", 1, {"midpoint": False, "feedforward": False})
    graph = _prescribed_graph(robot, opts)
    try:
        linked = link([EntrySpec("period", graph)], host_written=list(graph.inputs), fmt=fmt,
                      header=(f"one control period for {robot.name}",))
    except LinkError as e:
        raise ProgramError(str(e)) from None
    return linked.entries["period"].cycles


def link_kernels(names, robot, fmt="binary32"):
    """Kernels ``names`` (each an entry labelled by its name, with the default optional inputs)
    linked into one program: inputs and outputs of the same name are one variable, so
    ``le_terms`` writes the M, C, g that ``le_accumulate`` reads and ``controller`` writes the qdd it
    reads.  The host writes the variables no entry writes."""
    if len(set(names)) != len(names):
        raise ProgramError(f"kernel listed twice in {'+'.join(names)}")
    unknown = [k for k in names if k not in K.KERNELS]
    if unknown:
        raise ProgramError(f"unknown kernel '{unknown[0]}' (known: {', '.join(K.KERNELS)})")
    specs = [EntrySpec(k, K.build(k, robot)) for k in names]
    written = {v for e in specs for v in e.graph.outputs}
    host = [v for e in specs for v in e.graph.inputs if v not in written]
    header = (f"linked kernels {'+'.join(names)} for {robot.name} ({robot.source})",)
    try:
        return link(specs, host_written=list(dict.fromkeys(host)), fmt=fmt, header=header)
    except LinkError as e:
        raise ProgramError(str(e)) from None


def summary(linked):
    """One line per entry (label, cycles, what it reads and writes) for the command line."""
    return [f"  entry {e.label}: {e.cycles} cycles (lower bound {e.compiled.lower_bound}); reads "
            f"{', '.join(e.reads) or '-'}; writes {', '.join(e.writes)}" for e in linked.entries.values()] + \
        ["  symbols: " + ", ".join(f"{symbol_of(v)} {list(s)}" for v, s in linked.variables.items())]


# ----------------------------------------------------------------------------------------------
# the float64 reference of the same programs
# ----------------------------------------------------------------------------------------------

def damped_solve(J, rhs, lam2=DLS_LAMBDA2):
    """q'' = (J^T J + lambda^2 I)^-1 J^T rhs in float64: the solve the RAP programs perform (for
    m < n rows as J^T (J J^T + lambda^2 I)^-1 rhs, as they do)."""
    J = np.asarray(J, dtype=np.float64)
    m, n = J.shape
    if m < n:
        return J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(m), np.asarray(rhs, dtype=np.float64))
    return np.linalg.solve(J.T @ J + lam2 * np.eye(J.shape[1]), J.T @ np.asarray(rhs, dtype=np.float64))


def _rot6(R, v):
    return np.concatenate([R @ v[:3], R @ v[3:]])


def _ref_refresh(p, v):
    q = v["q"] + v["h_le"] * v["qd"] if "h_le" in v else v["q"]       # option midpoint
    t = ref.le_terms(p.robot, q)
    return {"M": t["M"], "C": t["C"], "g": t["g"]}


def _ref_tau(v, qdd):
    qd = v["qd"] + v["h_tau"] * qdd if "h_tau" in v else v["qd"]     # option midpoint
    return v["M"] @ qdd + np.einsum("ijk,j,k->i", v["C"], qd, qd) + v["g"]


def _ref_tool_frame(rb, v):
    """(x_e, x'_e, A x_e + B x'_e in the base frame): the tool-frame law of the RAP program."""
    Ts = ref.link_transforms(rb, v["q"])
    R, pos = Ts[-1][:3, :3], Ts[-1][:3, 3]
    Td = np.asarray(v["Td"], dtype=np.float64)
    dT = np.eye(4)
    dT[:3, :3], dT[:3, 3] = R.T @ Td[:3, :3], R.T @ (Td[:3, 3] - pos)
    xe = ref.differential_motion(dT)
    xde = _rot6(R.T, ref.task_full6(rb, v["vd"]) - ref.jacobian_matrix(rb, v["q"], Ts) @ v["qd"])
    rows = list(rb.task)
    a = np.zeros(6)
    a[rows] = v["A"] * xe[rows] + v["B"] * xde[rows]
    return xe[rows], xde[rows], _rot6(R, a)[rows]


def _ref_prescribed(p, v):
    rb = p.robot
    err = ref.cartesian_error(rb, v["q"], v["qd"], v["Td"], v["vd"])
    jac = ref.jacobian(rb, v["q"], v["qd"])
    if p.options["frame"] == "tool":
        xe, xde, xdd = _ref_tool_frame(rb, v)
    else:
        xe, xde = err["xe_base"], err["xde"]
        xdd = v["A"] * xe + v["B"] * xde
    if "xdd_ff" in v:
        xdd = xdd + v["xdd_ff"]
    qdd = damped_solve(jac["J"], xdd - jac["Jdot_qd"])
    if "h_tau" in v:                  # option midpoint: J, J' q' at the predicted state
        h = v["h_tau"]
        jac = ref.jacobian(rb, v["q"] + h * v["qd"] + 0.5 * h * h * qdd, v["qd"] + h * qdd)
        qdd = damped_solve(jac["J"], xdd - jac["Jdot_qd"])
    return {"tau": _ref_tau(v, qdd), "qdd": qdd, "xe": xe, "xde": xde, "xdd": xdd}


def _ref_force(p, v):
    rb = p.robot
    out = ref.force_loop(rb, v["q"], v["qd"], v["Td"], v["vd"], v["F"], v["Fd"], v["Rc"], v["S"], v["E"],
                         v["A"], v["B"])
    err = ref.cartesian_error(rb, v["q"], v["qd"], v["Td"], v["vd"])
    jac = ref.jacobian(rb, v["q"], v["qd"])
    xdd = out["Xdd_d"] + v["xdd_ff"] if "xdd_ff" in v else out["Xdd_d"]
    qdd = damped_solve(jac["J"], xdd - jac["Jdot_qd"])
    tau = _ref_tau(v, qdd)
    if p.options["contact"]:
        tau = tau + ref.jacobian_matrix(rb, v["q"]).T @ v["F"]
    return {"tau": tau, "qdd": qdd, "xe": err["xe_base"], "xde": err["xde"], "xdd": xdd, "X_es": out["X_es"],
            "Xd_es": out["Xd_es"], "dX_F": out["dX_F"]}


def _ref_seraji(p, v):
    rb = p.robot
    err = ref.cartesian_error(rb, v["q"], v["qd"], v["Td"], v["Rd"])
    J = ref.jacobian(rb, v["q"], v["qd"])["J"]
    xe, xde = err["xe_base"], err["xde"]
    params = {k: v[k] for k in ("w_p", "w_v") + SERAJI_SCALARS}
    st = ref.seraji_step(params, {k: v[k] for k in SERAJI_STATE}, v["R"], v["Rd"], v["Rdd"], v["R"] - xe,
                         v["Rd"] - xde)
    out = {"tau": J.T @ st["F"], "F": st["F"], "xe": xe, "xde": xde}
    out.update(st["state"])
    out.update({f"gain_{k}": st[k] for k in K._SERAJI_NAMES})
    return out


def _fused(period):
    def run(p, v):
        new = _ref_refresh(p, v)
        return {**new, **period(p, {**v, **new})}
    return run


_REFERENCE = {("prescribed", "period"): _ref_prescribed, ("force", "period"): _ref_force,
              ("seraji", "period"): _ref_seraji, ("prescribed", "refresh"): _ref_refresh,
              ("force", "refresh"): _ref_refresh, ("prescribed", "period_refresh"): _fused(_ref_prescribed),
              ("force", "period_refresh"): _fused(_ref_force)}


class ReferenceSession(_MemorySession):
    """The program's mathematics in float64, call by call, behind the Session interface
    (``write``, ``write_bits`` (float64 bit patterns), ``call``, ``read``, ``read_bits``); memory
    starts as the image's initial data (decoded) and persists across calls.  ``call`` returns the
    outputs as float64, their float64 bit patterns, and the compiled entry's cycle count."""

    def __init__(self, program: ControlProgram):
        super().__init__(program.linked)
        self.control = program
        init = BitSession(program.linked, program.image)
        self.mem = {v: init.read(symbol_of(v)) for v in program.linked.variables}

    def write(self, sym, values):
        v = self._var(sym)
        a = np.asarray(values, dtype=np.float64).ravel()
        if a.size != self.mem[v].size:
            raise ValueError(f"{sym}: {a.size} values for a symbol of {self.mem[v].size}")
        self.mem[v] = a.copy()

    def write_bits(self, sym, bits):
        self.write(sym, np.asarray(bits, dtype=np.uint64).view(np.float64))

    def read(self, sym):
        return self.mem[self._var(sym)].copy()

    def read_bits(self, sym):
        return self.read(sym).view(np.uint64)

    def call(self, entry, inputs=None, outputs=()):
        for sym, values in (inputs or {}).items():
            self.write(sym, values)
        e = self._entry(entry)
        shapes = self.program.variables
        vals = {v: self.mem[v].reshape(shapes[v]) if shapes[v] else self.mem[v][0] for v in e.reads}
        new = _REFERENCE[(self.control.controller, entry)](self.control, vals)
        for v in e.writes:
            self.mem[v] = np.asarray(new[v], dtype=np.float64).ravel().copy()
        outs = {s: self.read(s) for s in outputs}
        return SessionResult(outputs=outs, bits={s: o.view(np.uint64) for s, o in outs.items()}, cycles=e.cycles)
