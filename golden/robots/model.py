"""The robot description model, the TOML loader and its validator (format: ``docs/robots.md``)."""

import math
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

__all__ = ["Link", "Robot", "RobotError", "TASK_AXES", "builtin_robots", "check_format", "exact_cos_sin",
           "load_robot", "parse_robot"]

_BUILTINS = ("puma560", "stanford", "planar2", "planar3")
# the rows of a Cartesian twist [v; w] in the base frame, by the names a description's ``task`` uses
TASK_AXES = ("x", "y", "z", "rx", "ry", "rz")


class RobotError(ValueError):
    """An invalid or unreadable robot description; ``str()`` is one line naming the file (and link)."""


def exact_cos_sin(angle: float) -> tuple[float, float]:
    """(cos, sin) of a constant angle, exact (0.0, +-1.0) when it is a multiple of pi/2 to within
    1e-12 rad, so that kernels folding robot constants see true zeros (``math.cos(math.pi/2)`` is
    6.1e-17, not 0)."""
    k = angle / (math.pi / 2)
    r = round(k)
    if abs(k - r) * (math.pi / 2) < 1e-12:
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[r % 4]
    return math.cos(angle), math.sin(angle)


@dataclass(frozen=True)
class Link:
    """One link of a serial arm, standard DH: A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha).

    For a revolute joint theta = ``theta`` + q_i and d is constant; for a prismatic joint
    d = ``d`` + q_i and theta is constant.  Dynamics are in the link frame i: ``com`` is the centre
    of mass, ``inertia`` the 3x3 inertia tensor about the centre of mass.  ``Jm`` (motor inertia),
    ``G`` (gear ratio), ``B`` (viscous friction) and ``Tc`` ((Coulomb friction for q' > 0, for
    q' < 0)) are motor-side values, as in the Robotics Toolbox."""
    joint: str                          # "revolute" or "prismatic"
    a: float
    d: float
    alpha: float
    theta: float
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]
    Jm: float = 0.0
    G: float = 1.0
    B: float = 0.0
    Tc: tuple[float, float] = (0.0, 0.0)
    qlim: tuple[float, float] | None = None

    @property
    def revolute(self) -> bool:
        return self.joint == "revolute"

    @property
    def prismatic(self) -> bool:
        return self.joint == "prismatic"

    @property
    def cos_alpha(self) -> float:
        return exact_cos_sin(self.alpha)[0]

    @property
    def sin_alpha(self) -> float:
        return exact_cos_sin(self.alpha)[1]


@dataclass(frozen=True)
class Robot:
    name: str
    links: tuple[Link, ...]
    gravity: tuple[float, float, float]
    source: str                         # the file it was read from ("builtin:puma560" for built-ins)
    description: str = ""
    task: tuple[int, ...] = (0, 1, 2, 3, 4, 5)   # the controlled rows of [v; w] (TASK_AXES indices)

    @property
    def n(self) -> int:
        return len(self.links)

    @property
    def m(self) -> int:
        """The task dimension: the number of controlled Cartesian coordinates."""
        return len(self.task)


def builtin_robots() -> list[str]:
    """Names accepted by :func:`load_robot` besides file paths."""
    return list(_BUILTINS)


def load_robot(name_or_path) -> Robot:
    """A built-in robot by name (``builtin_robots()``) or a TOML description file."""
    key = str(name_or_path)
    if key in _BUILTINS:
        text = resources.files(__package__).joinpath(f"{key}.toml").read_text(encoding="utf-8")
        return parse_robot(text, f"{key}.toml", source=f"builtin:{key}")
    path = Path(key)
    if not path.exists():
        if path.suffix != ".toml" and "/" not in key:
            raise RobotError(f"unknown robot '{key}' (built-in: {', '.join(_BUILTINS)}; "
                             "or give a .toml file)")
        raise RobotError(f"{key}: no such file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotError(f"{key}: cannot read: {exc}") from None
    return parse_robot(text, key, source=key)


# --------------------------------------------------------------------------------------------
# Parsing and validation
# --------------------------------------------------------------------------------------------

_TOP_KEYS = {"name", "description", "gravity", "task", "link"}
_LINK_KEYS = {"type", "a", "d", "alpha", "theta", "mass", "com", "inertia",
              "Jm", "G", "B", "Tc", "qlim"}
_LINK_REQUIRED = ("type", "a", "d", "alpha", "mass", "com", "inertia")
_DEG_RE = re.compile(r"^\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*deg\s*$")
_ANGLE_RE = re.compile(r"^\s*([+-])?\s*(?:(\d+(?:\.\d*)?|\.\d+)\s*\*?\s*)?pi\s*(?:/\s*(\d+(?:\.\d*)?))?\s*$")


def _kind(v):
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, int | float):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        return "array"
    if isinstance(v, dict):
        return "table"
    return type(v).__name__


class _Ctx:
    def __init__(self, file, link=None):
        self.file = file
        self.link = link

    def err(self, msg):
        where = f"{self.file}: link {self.link}: " if self.link is not None else f"{self.file}: "
        return RobotError(where + msg)

    def number(self, key, v):
        if _kind(v) != "number":
            raise self.err(f"'{key}' must be a number, got {_kind(v)}")
        v = float(v)
        if not math.isfinite(v):
            raise self.err(f"'{key}' must be finite, got {v}")
        return v

    def angle(self, key, v):
        """A number (radians) or a string: 'pi', '-pi/2', '3*pi/4', '0.5pi', '-160deg'."""
        if isinstance(v, str) and _DEG_RE.match(v):
            return float(_DEG_RE.match(v).group(1)) * math.pi / 180
        if isinstance(v, str):
            m = _ANGLE_RE.match(v)
            if not m:
                raise self.err(f"'{key}' must be a number (radians), a multiple of pi like '-pi/2' "
                               f"or degrees like '90deg', got '{v}'")
            sign, num, den = m.groups()
            val = (float(num) if num else 1.0) * math.pi / (float(den) if den else 1.0)
            if den is not None and float(den) == 0:
                raise self.err(f"'{key}': division by zero in '{v}'")
            return -val if sign == "-" else val
        return self.number(key, v)

    def vector(self, key, v, size):
        if _kind(v) != "array" or len(v) != size:
            raise self.err(f"'{key}' must be an array of {size} numbers")
        return tuple(self.number(f"{key}[{i}]", x) for i, x in enumerate(v))


def parse_robot(text: str, file: str = "<robot>", source: str | None = None) -> Robot:
    """Parse and validate the TOML text of a robot description (``file`` names it in messages)."""
    ctx = _Ctx(file)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ctx.err(f"invalid TOML: {exc}") from None
    for key in data:
        if key not in _TOP_KEYS:
            raise ctx.err(f"unknown key '{key}'")
    if "name" not in data:
        raise ctx.err("missing key 'name'")
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise ctx.err("'name' must be a non-empty string")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ctx.err("'description' must be a string")
    gravity = ctx.vector("gravity", data["gravity"], 3) if "gravity" in data else (0.0, 0.0, -9.81)
    links_data = data.get("link")
    if links_data is None:
        raise ctx.err("no links (expected one [[link]] table per link)")
    if not isinstance(links_data, list) or not all(isinstance(x, dict) for x in links_data):
        raise ctx.err("'link' must be an array of tables ([[link]])")
    if not links_data:
        raise ctx.err("no links (expected one [[link]] table per link)")
    links = tuple(_parse_link(_Ctx(file, i + 1), d) for i, d in enumerate(links_data))
    task = _parse_task(ctx, data["task"]) if "task" in data else tuple(range(len(TASK_AXES)))
    return Robot(name=name, links=links, gravity=gravity, source=source or file, description=description,
                 task=task)


def _parse_task(ctx, v):
    """``task = ["x", "y", "rz"]``: the controlled Cartesian coordinates, in TASK_AXES order."""
    if _kind(v) != "array" or not v or not all(isinstance(x, str) for x in v):
        raise ctx.err(f"'task' must be a non-empty array of axis names ({', '.join(TASK_AXES)})")
    bad = [x for x in v if x not in TASK_AXES]
    if bad:
        raise ctx.err(f"'task': unknown axis '{bad[0]}' (axes: {', '.join(TASK_AXES)})")
    rows = [TASK_AXES.index(x) for x in v]
    if rows != sorted(set(rows)):
        raise ctx.err(f"'task' must name each axis once, in the order {', '.join(TASK_AXES)}")
    return tuple(rows)


def _link_values(link):
    """(TOML key, value) of every number of a link, as the kernels use them."""
    yield from (("a", link.a), ("d", link.d), ("alpha", link.alpha), ("theta", link.theta),
                ("mass", link.mass), ("Jm", link.Jm), ("G", link.G), ("B", link.B))
    yield from ((f"com[{k}]", v) for k, v in enumerate(link.com))
    yield from ((f"inertia[{i}][{j}]", v) for i, row in enumerate(link.inertia) for j, v in enumerate(row))
    yield from ((f"Tc[{k}]", v) for k, v in enumerate(link.Tc))
    yield from ((f"qlim[{k}]", v) for k, v in enumerate(link.qlim or ()))


def check_format(robot: Robot, fmt) -> None:
    """Raise :class:`RobotError` (one line naming the file, the link and the key) if a number of
    ``robot`` overflows the floating-point format ``fmt`` (an ``rtl.isa.Format``: anything with
    ``name``, ``exp_bits`` and ``frac_bits``), i.e. rounds to infinity in it.

    The loader reads every number as a finite binary64 and cannot know the format a kernel will be
    compiled in, so this check belongs to the compile step (``compile_kernel``), which knows it."""
    emax = (1 << (fmt.exp_bits - 1)) - 1
    largest = (2.0 - 2.0 ** -fmt.frac_bits) * 2.0 ** emax
    overflow = (2.0 - 2.0 ** -(fmt.frac_bits + 1)) * 2.0 ** emax     # rounds to infinity from here
    checks = [(f"{robot.source}: ", (f"gravity[{k}]", v)) for k, v in enumerate(robot.gravity)]
    checks += [(f"{robot.source}: link {i}: ", kv)
               for i, link in enumerate(robot.links, 1) for kv in _link_values(link)]
    for where, (key, v) in checks:
        if abs(v) >= overflow:
            raise RobotError(f"{where}{key} = {v:g} overflows {fmt.name} (largest finite value {largest:g})")


def _parse_link(ctx, d) -> Link:
    for key in d:
        if key not in _LINK_KEYS:
            raise ctx.err(f"unknown key '{key}'")
    for key in _LINK_REQUIRED:
        if key not in d:
            raise ctx.err(f"missing key '{key}'")
    joint = d["type"]
    if joint not in ("revolute", "prismatic"):
        shown = f"'{joint}'" if isinstance(joint, str) else _kind(joint)
        raise ctx.err(f"'type' must be 'revolute' or 'prismatic', got {shown}")
    a = ctx.number("a", d["a"])
    dd = ctx.number("d", d["d"])
    alpha = ctx.angle("alpha", d["alpha"])
    theta = ctx.angle("theta", d.get("theta", 0.0))
    mass = ctx.number("mass", d["mass"])
    if mass < 0:
        raise ctx.err(f"negative mass {mass:g}")
    com = ctx.vector("com", d["com"], 3)
    inertia = _parse_inertia(ctx, d["inertia"])
    Jm = ctx.number("Jm", d.get("Jm", 0.0))
    if Jm < 0:
        raise ctx.err(f"negative motor inertia Jm {Jm:g}")
    G = ctx.number("G", d.get("G", 1.0))
    if G == 0:
        raise ctx.err("gear ratio G must not be zero")
    B = ctx.number("B", d.get("B", 0.0))
    if B < 0:
        raise ctx.err(f"negative viscous friction B {B:g}")
    tc = d.get("Tc", 0.0)
    if _kind(tc) == "number":
        t = ctx.number("Tc", tc)
        Tc = (abs(t), -abs(t))
    else:
        if _kind(tc) != "array":
            raise ctx.err(f"'Tc' must be a number or an array [Tc+, Tc-], got {_kind(tc)}")
        Tc = ctx.vector("Tc", tc, 2)
        if Tc[0] < 0 or Tc[1] > 0:
            raise ctx.err("Coulomb friction Tc = [Tc+, Tc-] must have Tc+ >= 0 and Tc- <= 0")
    qlim = None
    if "qlim" in d:
        v = d["qlim"]
        if _kind(v) != "array" or len(v) != 2:
            raise ctx.err("'qlim' must be an array [min, max]")
        if joint == "revolute":
            qlim = (ctx.angle("qlim[0]", v[0]), ctx.angle("qlim[1]", v[1]))
        else:
            qlim = ctx.vector("qlim", v, 2)
        if not qlim[0] < qlim[1]:
            raise ctx.err(f"joint limits qlim = [{qlim[0]:g}, {qlim[1]:g}] must have min < max")
    return Link(joint=joint, a=a, d=dd, alpha=alpha, theta=theta, mass=mass, com=com, inertia=inertia,
                Jm=Jm, G=G, B=B, Tc=Tc, qlim=qlim)


def _parse_inertia(ctx, v):
    msg = "'inertia' must be [Ixx, Iyy, Izz] or a 3x3 array of numbers"
    if _kind(v) != "array":
        raise ctx.err(msg)
    if len(v) == 3 and all(_kind(x) == "number" for x in v):
        diag = [ctx.number("inertia", x) for x in v]
        m = [[diag[0], 0.0, 0.0], [0.0, diag[1], 0.0], [0.0, 0.0, diag[2]]]
    elif len(v) == 3 and all(_kind(r) == "array" and len(r) == 3 for r in v):
        m = [[ctx.number("inertia", x) for x in row] for row in v]
    else:
        raise ctx.err(msg)
    scale = max(1e-300, max(abs(x) for row in m for x in row))
    sym = all(abs(m[i][j] - m[j][i]) <= 1e-12 * scale for i in range(3) for j in range(3))
    if not sym or _min_eig_sym3(m) < -1e-12 * scale:
        raise ctx.err("inertia is not symmetric positive semi-definite")
    return tuple(tuple(row) for row in m)


def _min_eig_sym3(m):
    """Smallest eigenvalue of a symmetric 3x3 matrix (closed form, no NumPy at load time)."""
    a, b, c = m[0][0], m[1][1], m[2][2]
    d, e, f = m[0][1], m[1][2], m[0][2]
    p1 = d * d + e * e + f * f
    if p1 == 0:
        return min(a, b, c)
    q = (a + b + c) / 3
    p2 = (a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2 * p1
    p = math.sqrt(p2 / 6)
    B = [[(m[i][j] - (q if i == j else 0.0)) / p for j in range(3)] for i in range(3)]
    detB = (B[0][0] * (B[1][1] * B[2][2] - B[1][2] * B[2][1])
            - B[0][1] * (B[1][0] * B[2][2] - B[1][2] * B[2][0])
            + B[0][2] * (B[1][0] * B[2][1] - B[1][1] * B[2][0]))
    r = max(-1.0, min(1.0, detB / 2))
    phi = math.acos(r) / 3
    return q + 2 * p * math.cos(phi + 2 * math.pi / 3)
