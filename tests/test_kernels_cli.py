"""``microasm robots``, ``compile``, ``eval`` and ``report``: exit codes, JSON shapes, one-line errors.
About 10 s (the report compiles every kernel once)."""

import json

import numpy as np
import pytest

from microasm.assembler import assemble_file
from microasm.cli import main


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def write_json(tmp_path, obj, name="in.json"):
    p = tmp_path / name
    p.write_text(json.dumps(obj))
    return str(p)


Q = [0.1, -0.4, 0.3, 0.2, 0.5, -0.6]


def test_robots(capsys):
    rc, out, err = run(capsys, "robots")
    assert rc == 0 and "puma560" in out and "stanford" in out and "RRPRRR" in out
    rc, out, _ = run(capsys, "robots", "--json")
    rows = json.loads(out)
    joints = {r["name"]: r["joints"] for r in rows}
    assert joints == {"puma560": 6, "stanford": 6, "planar2": 2, "planar3": 3}


def test_compile_writes_assemblable_file(capsys, tmp_path):
    out_path = tmp_path / "fk.uasm"
    rc, out, err = run(capsys, "compile", "fk", "--robot", "puma560", "-o", str(out_path))
    assert rc == 0, err
    assert "cycles" in out and "lower bound" in out
    img = assemble_file(out_path)
    assert {"in_q", "out_T", "out_x"} <= set(img.symbols)
    rc, _, err = run(capsys, "compile", "rnea", "--robot", "stanford", "-o", str(tmp_path / "r.uasm"),
                     "--format", "binary64", "--registers", "16")
    assert rc == 0, err
    assert assemble_file(tmp_path / "r.uasm").format == "binary64"


def test_eval_engines_agree_in_shape(capsys, tmp_path):
    inp = write_json(tmp_path, {"q": Q, "qd": [0.5] * 6})
    rc, out, err = run(capsys, "eval", "jacobian", "--robot", "puma560", "--inputs", inp, "--engine", "iss",
                       "--json")
    assert rc == 0, err
    iss = json.loads(out)
    assert isinstance(iss["cycles"], int) and iss["cycles"] > 0
    assert np.asarray(iss["J"]).shape == (6, 6) and np.asarray(iss["Jdot_qd"]).shape == (6,)
    rc, out, _ = run(capsys, "eval", "jacobian", "--robot", "puma560", "--inputs", inp, "--json")
    refr = json.loads(out)
    assert "cycles" not in refr
    assert np.allclose(iss["J"], refr["J"], atol=1e-5)
    rc, out, _ = run(capsys, "eval", "fk", "--robot", "stanford", "--inputs",
                     write_json(tmp_path, {"q": Q}, "q.json"), "--engine", "iss")
    assert rc == 0 and "cycles:" in out and "T:" in out


def test_eval_le_chain(capsys, tmp_path):
    """le_terms output feeds le_accumulate; compare with rnea."""
    rc, out, err = run(capsys, "eval", "le_terms", "--robot", "puma560", "--json", "--engine", "iss",
                       "--inputs", write_json(tmp_path, {"q": Q}))
    assert rc == 0, err
    terms = json.loads(out)
    assert np.asarray(terms["M"]).shape == (6, 6) and np.asarray(terms["C"]).shape == (6, 6, 6)
    qd, qdd = [0.3] * 6, [-0.2, 0.1, 0.4, 0.0, 0.2, -0.3]
    acc_in = {"M": terms["M"], "C": terms["C"], "g": terms["g"], "qd": qd, "qdd": qdd}
    rc, out, err = run(capsys, "eval", "le_accumulate", "--robot", "puma560", "--json", "--engine", "iss",
                       "--inputs", write_json(tmp_path, acc_in, "acc.json"))
    assert rc == 0, err
    tau = np.asarray(json.loads(out)["tau"])
    rc, out, _ = run(capsys, "eval", "rnea", "--robot", "puma560", "--json", "--inputs",
                     write_json(tmp_path, {"q": Q, "qd": qd, "qdd": qdd}, "rnea.json"))
    want = np.asarray(json.loads(out)["tau"])
    assert np.max(np.abs(tau - want)) <= 1e-4 * np.max(np.abs(want))


@pytest.mark.parametrize("argv, text", [
    (["compile", "nosuch", "--robot", "puma560", "-o", "x.uasm"], "unknown kernel 'nosuch'"),
    (["compile", "fk", "--robot", "puma", "-o", "x.uasm"], "unknown robot 'puma'"),
    (["compile", "fk", "--robot", "puma560"], "required"),
    (["compile", "fk", "--robot", "puma560", "-o", "/nonexistent/dir/x.uasm"], "does not exist"),
    (["compile", "fk", "--robot", "puma560", "-o", "x.uasm", "--registers", "99"], "--registers"),
    (["compile", "fk", "--robot", "puma560", "-o", "x.uasm", "--with", "qd"], "no optional input"),
    (["eval", "fk", "--robot", "puma560", "--inputs", "/nonexistent.json"], "no such file"),
    (["eval", "fk", "--robot", "puma560", "--inputs", "IN", "--engine", "spice"], "invalid choice"),
    (["report", "--robot", "puma560", "--clock-mhz", "-3"], "positive"),
])
def test_usage_errors(capsys, tmp_path, monkeypatch, argv, text):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "IN").write_text("{}")
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert err.startswith("microasm: error:") and text in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("obj, text", [
    ({}, "missing input(s) q"),
    ({"q": Q, "z": 1}, "unknown input(s) z"),
    ({"q": [1, 2]}, "input q: expected shape [6], got [2]"),
    ({"q": ["a"] * 6}, "input q: must be a number"),
    ([1, 2], "expected a JSON object"),
])
def test_eval_bad_inputs(capsys, tmp_path, obj, text):
    rc, out, err = run(capsys, "eval", "fk", "--robot", "puma560", "--engine", "iss",
                       "--inputs", write_json(tmp_path, obj))
    assert rc == 2 and text in err and len(err.strip().splitlines()) == 1, err
    (tmp_path / "bad.json").write_text("{not json")
    rc, _, err = run(capsys, "eval", "fk", "--robot", "puma560", "--inputs", str(tmp_path / "bad.json"))
    assert rc == 2 and "invalid JSON" in err


def test_bad_robot_file(capsys, tmp_path):
    p = tmp_path / "arm.toml"
    p.write_text('name = "arm"\n[[link]]\ntype = "revolute"\na = 0.1\nd = 0.0\nalpha = 0.0\nmass = -2.5\n'
                 'com = [0.0, 0.0, 0.0]\ninertia = [0.1, 0.1, 0.1]\n')
    rc, out, err = run(capsys, "compile", "fk", "--robot", str(p), "-o", str(tmp_path / "x.uasm"))
    assert rc == 2
    assert err.strip() == f"microasm: error: {p}: link 1: negative mass -2.5"


def test_custom_robot_file_compiles(capsys, tmp_path):
    p = tmp_path / "two.toml"
    link = 'type = "revolute"\na = 0.5\nd = 0.0\nalpha = 0.0\nmass = 1.0\ncom = [-0.25, 0.0, 0.0]\n' \
           'inertia = [0.01, 0.02, 0.02]\n'
    p.write_text('name = "two-link"\n' + ("[[link]]\n" + link) * 2)
    rc, out, err = run(capsys, "eval", "rnea", "--robot", str(p), "--engine", "iss", "--json", "--inputs",
                       write_json(tmp_path, {"q": [0.3, 0.4], "qd": [1.0, -1.0], "qdd": [0.5, 0.2]}))
    assert rc == 0, err
    rc, out2, _ = run(capsys, "eval", "rnea", "--robot", str(p), "--json", "--inputs", str(tmp_path / "in.json"))
    assert np.allclose(json.loads(out)["tau"], json.loads(out2)["tau"], rtol=1e-5)


def test_report_json(capsys):
    rc, out, err = run(capsys, "report", "--robot", "puma560", "--json", "--clock-mhz", "100")
    assert rc == 0, err
    data = json.loads(out)
    k = data["kernels"]
    assert {"fk", "jacobian", "controller", "rnea", "le_terms", "le_accumulate", "seraji"} <= set(k)
    for row in k.values():
        assert row["lower_bound"] <= row["cycles"]
        assert row["time_us"] == pytest.approx(row["cycles"] / 100, abs=1e-3)
    terms = {t["term"]: t for t in data["table1"]}
    assert terms["kinematics"]["paper_mul"] == 387 and terms["dynamics_terms"]["paper_add"] == 1055
    assert data["per_period"]["cycles"] == sum(k[n]["cycles"] for n in data["per_period"]["kernels"])
    # the controller kernel computes the kinematics itself: a period is not charged for them twice
    assert "controller" in data["per_period"]["kernels"] and not {"fk", "jacobian"} & set(data["per_period"]["kernels"])
    # the same period in one schedule: the control program's period entry (controller + accumulation)
    from golden.robots import load_robot
    from microasm.kernels.programs import period_work
    pp = data["per_period"]
    assert pp["one_schedule_cycles"] == period_work(load_robot("puma560"))
    assert pp["one_schedule_time_us"] == pytest.approx(pp["one_schedule_cycles"] / 100, abs=1e-3)
    # only M q'' waits for the solve's q'' (le_accumulate's order): the accumulation overlaps it
    assert pp["one_schedule_cycles"] < pp["cycles"] - k["le_accumulate"]["cycles"] // 2
