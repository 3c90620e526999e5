"""One command-line vocabulary (issue 11, item 3): engine names, rounding modes, shared options
with one help text and one message each, one rule for output folders, help for every option of
every command (the commands are read from the parser, not listed here)."""

import argparse
import json
import re
import shlex

import pytest

from microasm import cli, options
from microasm.cli import build_parser, main

from .conftest import EXAMPLES, ROOT


def subcommands():
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


COMMANDS = subcommands()


def option(parser, dest):
    return next((a for a in parser._actions if a.dest == dest), None)


def test_commands_found():
    assert {"asm", "disasm", "run", "vectors", "robots", "compile", "eval", "report",
            "export-verilog"} <= set(COMMANDS)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_option_has_help(name, capsys):
    parser = COMMANDS[name]
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        label = "/".join(action.option_strings) or action.dest
        assert action.help and action.help != argparse.SUPPRESS and len(action.help) > 8, f"{name} {label}"
    with pytest.raises(SystemExit) as info:
        main([name, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: microasm {name}")
    for action in parser._actions:
        for opt in action.option_strings:
            assert opt in out, f"{name}: {opt} missing from --help"


def test_top_level_help_lists_exit_statuses(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert " ".join(options.EXIT_STATUS_HELP.split()) in out


@pytest.mark.parametrize("name", sorted(n for n, p in COMMANDS.items() if option(p, "engine")))
def test_engine_names_and_help(name):
    act = option(COMMANDS[name], "engine")
    assert set(act.choices) <= set(options.ENGINES)
    assert act.help == options.engine_help(act.choices, act.default)
    if name in ("run", "eval"):                  # commands that run programs accept every program engine
        assert set(options.PROGRAM_ENGINES) <= set(act.choices)


def test_engines_per_command():
    eng = {n: tuple(option(p, "engine").choices) for n, p in COMMANDS.items() if option(p, "engine")}
    assert eng["run"] == options.PROGRAM_ENGINES
    assert eng["eval"] == ("reference",) + options.PROGRAM_ENGINES
    assert set(eng["vectors"]) == {"golden", "amaranth", "verilator"}


ROUNDING_COMMANDS = sorted(n for n, p in COMMANDS.items() if option(p, "rounding"))


@pytest.mark.parametrize("name", ROUNDING_COMMANDS)
def test_rounding_spellings(name):
    act = option(COMMANDS[name], "rounding")
    for canonical in options.ROUNDING:
        assert act.type(canonical) == canonical
    for alias, canonical in options.ROUNDING_ALIASES.items():
        assert act.type(alias) == canonical
    with pytest.raises(argparse.ArgumentTypeError, match="invalid choice: 'up'"):
        act.type("up")


def test_rounding_commands():
    assert {"run", "vectors"} <= set(ROUNDING_COMMANDS)


def test_run_rounding_alias_same_result(capsys):
    outs = []
    for spelling in ("rtz", "minMag"):
        assert main(["run", str(EXAMPLES / "norm3.uasm"), "--sym", "norms", "--json", "--rounding", spelling]) == 0
        outs.append(json.loads(capsys.readouterr().out))
    assert outs[0] == outs[1]


def test_vectors_rounding_alias(tmp_path, capsys):
    p = tmp_path / "cases.txt"
    p.write_text("3F800000 3F800001 40000000 01\n")     # 1 + (1 + 2**-23) rounds to 2.0 toward zero, inexact
    for spelling in ("rtz", "minMag"):
        assert main(["vectors", str(p), "--function", "f32_add", "--rounding", spelling]) == 0
        out = capsys.readouterr().out
        assert "f32_add rtz [golden]: 1 cases, 1 passed" in out


DEPTH_COMMANDS = sorted(n for n, p in COMMANDS.items() if option(p, "ucode_depth"))


def test_same_depth_message_everywhere(capsys):
    assert {"asm", "run", "export-verilog"} <= set(DEPTH_COMMANDS)
    messages = set()
    for name in DEPTH_COMMANDS:
        for opt in ("--ucode-depth", "--dmem-depth"):
            base = {"export-verilog": ["-o", "-"], "build": ["--board", "ulx3s"]}
            argv = [name, *base.get(name, [str(EXAMPLES / "dot64.uasm")]), opt, "1000"]
            assert main(argv) == 2
            err = capsys.readouterr().err.strip()
            messages.add(err.replace(opt, "OPT"))
    assert messages == {"microasm: error: argument OPT: memory depth must be a power of two from 2 to 65536, "
                        "not 1000"}


@pytest.mark.parametrize("argv", [
    ["asm", str(EXAMPLES / "dot64.uasm"), "-o", "{missing}/x.hex"],
    ["asm", str(EXAMPLES / "dot64.uasm"), "--bundle", "{missing}/x.json"],
    ["compile", "fk", "--robot", "puma560", "-o", "{missing}/x.uasm"],
    ["export-verilog", "-o", "{missing}/x.v"],
    ["run", str(EXAMPLES / "dot64.uasm"), "--engine", "verilator", "--vcd", "{missing}/x.vcd"],
])
def test_missing_output_folder_is_refused_everywhere(tmp_path, capsys, argv):
    missing = tmp_path / "no" / "such"
    assert main([a.format(missing=missing) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("microasm: error: cannot write") and f"directory {missing} does not exist" in err
    assert not (tmp_path / "no").exists()


def test_eval_help_tells_the_truth(capsys):
    with pytest.raises(SystemExit):
        main(["eval", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "as text, or one JSON object of named arrays with --json" in text


def test_missing_command_module_is_an_error(monkeypatch):
    monkeypatch.setattr(cli, "COMMAND_MODULES", cli.COMMAND_MODULES + ("microasm.cmd_nosuch",))
    with pytest.raises(ModuleNotFoundError, match="microasm.cmd_nosuch"):
        build_parser()


def _eval(capsys, engine, tmp_path):
    p = tmp_path / "q.json"
    p.write_text(json.dumps({"q": [0.1, -0.4, 0.3, 0.2, 0.5, -0.6]}))
    rc = main(["eval", "fk", "--robot", "puma560", "--inputs", str(p), "--engine", engine, "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    return json.loads(out)


def test_eval_on_verilator_equals_iss(capsys, tmp_path):
    assert _eval(capsys, "verilator", tmp_path) == _eval(capsys, "iss", tmp_path)


@pytest.mark.slow
def test_eval_on_amaranth_equals_iss(capsys, tmp_path):
    assert _eval(capsys, "amaranth", tmp_path) == _eval(capsys, "iss", tmp_path)


def readme_commands():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```sh\n(.*?)```", text, re.S)
    return [line.split("#")[0].strip() for block in blocks for line in block.splitlines()
            if line.startswith("microasm ")]


def test_readme_commands_parse():
    """Every `microasm ...` example of the README is accepted by today's parser (names, options)."""
    commands = readme_commands()
    assert len(commands) >= 5
    for line in commands:
        args = build_parser().parse_args(shlex.split(line)[1:])
        assert args.handler
