"""Robot descriptions: the built-ins and the validator's one-line messages (well under a second)."""

import math

import pytest

from golden.robots import RobotError, builtin_robots, exact_cos_sin, load_robot, parse_robot

PUMA_TABLE = [   # the issue's table: a, d, alpha, m, COM, (Ixx, Iyy, Izz)
    (0, 0.67183, math.pi / 2, 0, (0, 0, 0), (0, 0.35, 0)),
    (0.4318, 0, 0, 17.4, (-0.3638, 0.006, 0.2275), (0.13, 0.524, 0.539)),
    (0.0203, 0.15005, -math.pi / 2, 4.8, (-0.0203, -0.0141, 0.070), (0.066, 0.086, 0.0125)),
    (0, 0.4318, math.pi / 2, 0.82, (0, 0.019, 0), (1.8e-3, 1.3e-3, 1.8e-3)),
    (0, 0, -math.pi / 2, 0.34, (0, 0, 0), (0.3e-3, 0.4e-3, 0.3e-3)),
    (0, 0, 0, 0.09, (0, 0, 0.032), (0.15e-3, 0.15e-3, 0.04e-3)),
]
PUMA_G = (-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686)
PUMA_JM = (200e-6,) * 3 + (33e-6,) * 3


def test_builtins_listed_and_load():
    assert builtin_robots() == ["puma560", "stanford", "planar2", "planar3"]
    for name in builtin_robots():
        r = load_robot(name)
        assert r.source == f"builtin:{name}"
    for name in ("puma560", "stanford"):
        r = load_robot(name)
        assert r.n == 6 and r.m == 6 and r.gravity == (0.0, 0.0, -9.81)


def test_puma560_is_the_issue_table():
    r = load_robot("puma560")
    assert r.name == "PUMA 560"
    for link, (a, d, alpha, m, com, diag), G, Jm in zip(r.links, PUMA_TABLE, PUMA_G, PUMA_JM):
        assert link.joint == "revolute" and link.theta == 0.0
        assert (link.a, link.d, link.alpha, link.mass) == (a, d, alpha, m)
        assert link.com == com
        assert link.inertia == tuple(tuple(diag[i] if i == j else 0.0 for j in range(3)) for i in range(3))
        assert (link.G, link.Jm) == (G, Jm)


def test_stanford_prismatic_third_joint():
    r = load_robot("stanford")
    assert [lk.joint for lk in r.links] == ["revolute", "revolute", "prismatic"] + ["revolute"] * 3
    l3 = r.links[2]
    assert (l3.theta, l3.a, l3.d, l3.qlim) == (-math.pi / 2, 0.0203, 0.0, (0.3048, 1.27))
    assert r.links[0].d == 0.412 and r.links[1].d == 0.154


def test_exact_cos_sin_of_right_angles():
    assert exact_cos_sin(math.pi / 2) == (0.0, 1.0)
    assert exact_cos_sin(-math.pi / 2) == (0.0, -1.0)
    assert exact_cos_sin(math.pi) == (-1.0, 0.0)
    assert exact_cos_sin(0.0) == (1.0, 0.0)
    assert exact_cos_sin(0.3) == (math.cos(0.3), math.sin(0.3))
    assert load_robot("puma560").links[0].cos_alpha == 0.0


GOOD_LINK = """
[[link]]
type = "revolute"
a = 0.1
d = 0.2
alpha = "-pi/2"
mass = 1.0
com = [0, 0, 0.05]
inertia = [0.01, 0.02, 0.03]
"""


def _text(link_extra="", top="", links=3, replace=None):
    body = f'name = "test arm"\n{top}' + GOOD_LINK * (links - 1)
    last = GOOD_LINK + link_extra
    if replace:
        last = last.replace(*replace)
    return body + last


def test_minimal_description_parses():
    r = parse_robot(_text(top='gravity = [0, 0, -9.80665]\n', link_extra='qlim = ["-90deg", "1.5pi/2"]\n'),
                    "arm.toml")
    assert r.n == 3 and r.gravity == (0.0, 0.0, -9.80665) and r.source == "arm.toml"
    lk = r.links[2]
    assert lk.alpha == -math.pi / 2 and lk.G == 1.0 and lk.Jm == 0.0 and lk.Tc == (0.0, 0.0)
    assert lk.qlim == (-math.pi / 2, 0.75 * math.pi)
    full = parse_robot(_text(replace=("[0.01, 0.02, 0.03]",
                                      "[[0.02, 0.001, 0], [0.001, 0.02, 0], [0, 0, 0.01]]")))
    assert full.links[2].inertia[0][1] == 0.001


@pytest.mark.parametrize("kwargs, message", [
    (dict(replace=("[0.01, 0.02, 0.03]", "[[0.01, 0.5, 0], [0.5, 0.01, 0], [0, 0, 0.01]]")),
     "puma.toml: link 3: inertia is not symmetric positive semi-definite"),
    (dict(replace=("[0.01, 0.02, 0.03]", "[[0.01, 0.001, 0], [0, 0.01, 0], [0, 0, 0.01]]")),
     "puma.toml: link 3: inertia is not symmetric positive semi-definite"),
    (dict(replace=("[0.01, 0.02, 0.03]", "[0.01, -0.02, 0.03]")),
     "puma.toml: link 3: inertia is not symmetric positive semi-definite"),
    (dict(replace=("[0.01, 0.02, 0.03]", "[0.01, 0.02]")),
     "puma.toml: link 3: 'inertia' must be [Ixx, Iyy, Izz] or a 3x3 array of numbers"),
    (dict(replace=("mass = 1.0", "mass = -2.5")), "puma.toml: link 3: negative mass -2.5"),
    (dict(replace=("mass = 1.0", 'mass = "heavy"')),
     "puma.toml: link 3: 'mass' must be a number, got string"),
    (dict(replace=("mass = 1.0", "mass = true")), "puma.toml: link 3: 'mass' must be a number, got boolean"),
    (dict(replace=("mass = 1.0", "mas = 1.0")), "puma.toml: link 3: unknown key 'mas'"),
    (dict(replace=("a = 0.1\n", "")), "puma.toml: link 3: missing key 'a'"),
    (dict(replace=('"revolute"', '"spherical"')),
     "puma.toml: link 3: 'type' must be 'revolute' or 'prismatic', got 'spherical'"),
    (dict(replace=('"-pi/2"', '"-pi/x"')),
     "puma.toml: link 3: 'alpha' must be a number (radians), a multiple of pi like '-pi/2' "
     "or degrees like '90deg', got '-pi/x'"),
    (dict(replace=("[0, 0, 0.05]", "[0, 0]")), "puma.toml: link 3: 'com' must be an array of 3 numbers"),
    (dict(link_extra="G = 0\n"), "puma.toml: link 3: gear ratio G must not be zero"),
    (dict(link_extra="Jm = -1e-6\n"), "puma.toml: link 3: negative motor inertia Jm -1e-06"),
    (dict(link_extra="B = -1\n"), "puma.toml: link 3: negative viscous friction B -1"),
    (dict(link_extra="Tc = [-0.1, 0.1]\n"),
     "puma.toml: link 3: Coulomb friction Tc = [Tc+, Tc-] must have Tc+ >= 0 and Tc- <= 0"),
    (dict(link_extra='qlim = ["90deg", "-90deg"]\n'),
     "puma.toml: link 3: joint limits qlim = [1.5708, -1.5708] must have min < max"),
    (dict(top="colour = 'red'\n"), "puma.toml: unknown key 'colour'"),
    (dict(top="gravity = [0, -9.81]\n"), "puma.toml: 'gravity' must be an array of 3 numbers"),
    (dict(top="gravity = [0, 0, inf]\n"), "puma.toml: 'gravity[2]' must be finite, got inf"),
])
def test_validation_messages(kwargs, message):
    with pytest.raises(RobotError) as exc:
        parse_robot(_text(**kwargs), "puma.toml")
    assert str(exc.value) == message


def test_structure_messages():
    with pytest.raises(RobotError, match=r"^x\.toml: missing key 'name'$"):
        parse_robot(GOOD_LINK, "x.toml")
    with pytest.raises(RobotError, match=r"^x\.toml: no links \(expected one \[\[link\]\] table per link\)$"):
        parse_robot('name = "empty"\n', "x.toml")
    with pytest.raises(RobotError, match=r"^x\.toml: invalid TOML: "):
        parse_robot('name = "unterminated\n', "x.toml")
    with pytest.raises(RobotError, match=r"^x\.toml: 'link' must be an array of tables"):
        parse_robot('name = "a"\nlink = 3\n', "x.toml")


def test_load_from_file_and_errors(tmp_path):
    p = tmp_path / "arm.toml"
    p.write_text(_text())
    r = load_robot(p)
    assert r.source == str(p) and r.n == 3
    p.write_text(_text(replace=("mass = 1.0", "mass = -1")))
    with pytest.raises(RobotError) as exc:
        load_robot(str(p))
    assert str(exc.value) == f"{p}: link 3: negative mass -1"
    with pytest.raises(RobotError) as exc:
        load_robot(str(tmp_path / "missing.toml"))
    assert str(exc.value) == f"{tmp_path / 'missing.toml'}: no such file"
    with pytest.raises(RobotError) as exc:
        load_robot("puma")
    assert str(exc.value) == ("unknown robot 'puma' (built-in: puma560, stanford, planar2, planar3; "
                              "or give a .toml file)")


# ------------------------------------------------------------------------------------------
# Numbers that overflow the format a kernel is compiled in (issue 11, bug 7)
# ------------------------------------------------------------------------------------------

def _largest(fmt):
    return float((2 - 2.0 ** -fmt.frac_bits) * 2.0 ** fmt.bias)


@pytest.mark.parametrize("kwargs,where", [
    (dict(replace=("mass = 1.0", "mass = 1e39")), "link 3: mass = 1e+39"),
    (dict(link_extra="G = -5e38\n"), "link 3: G = -5e+38"),
    (dict(replace=("[0, 0, 0.05]", "[0, 0, 4e38]")), "link 3: com[2] = 4e+38"),
    (dict(top="gravity = [0, 0, -1e40]\n"), "gravity[2] = -1e+40"),
])
def test_numbers_overflowing_binary32_rejected(kwargs, where):
    from golden.robots import check_format
    from rtl.isa import BINARY32, BINARY64
    robot = parse_robot(_text(**kwargs), "puma.toml")      # valid binary64 numbers: the file loads
    check_format(robot, BINARY64)
    with pytest.raises(RobotError) as exc:
        check_format(robot, BINARY32)
    assert str(exc.value) == f"puma.toml: {where} overflows binary32 (largest finite value {_largest(BINARY32):g})"


def test_largest_finite_binary32_accepted():
    from golden.robots import check_format
    from rtl.isa import BINARY32
    big = _largest(BINARY32)
    check_format(parse_robot(_text(replace=("mass = 1.0", f"mass = {big!r}")), "puma.toml"), BINARY32)


@pytest.mark.parametrize("argv", [
    ["compile", "rnea", "--robot", "{bad}", "-o", "{tmp}/rnea.uasm"],
    ["eval", "rnea", "--robot", "{bad}", "--inputs", "{tmp}/in.json", "--engine", "iss"],
])
def test_cli_overflowing_robot_one_line_status_2(tmp_path, capsys, argv):
    import json

    from microasm.cli import main
    bad = tmp_path / "bad.toml"
    bad.write_text(load_robot_text("puma560").replace("mass = 17.4", "mass = 1e39"))
    n = load_robot("puma560").n
    (tmp_path / "in.json").write_text(json.dumps({"q": [0.1] * n, "qd": [0.0] * n, "qdd": [0.0] * n}))
    argv = [a.replace("{bad}", str(bad)).replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"{bad}: link 2: mass = 1e+39 overflows binary32" in lines[0]
    assert not (tmp_path / "rnea.uasm").exists()


def load_robot_text(name):
    from importlib import resources
    return resources.files("golden.robots").joinpath(f"{name}.toml").read_text()
