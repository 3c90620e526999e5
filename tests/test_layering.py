"""Imports run one way (docs/architecture.md, "Layers"): the ISA definition, then the golden models
and the hardware (neither imports the other), then the tools (assembler, compiler), then sessions,
engines, the loop and the command line.  Every import in the packages, including the ones inside
functions, is checked."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("rtl", "golden", "microasm")

# (level, group): a module may import a module of a lower level, or of its own level and group.
ISA = (0, "isa")
GOLDEN = (1, "golden")
HARDWARE = (1, "hardware")
TOOLS = (2, "tools")
SYSTEM = (3, "system")

# The ISA layer and the top layer inside packages whose other modules sit elsewhere; the first
# matching prefix wins.
LAYER_PREFIXES = (
    ("rtl.isa", ISA),
    ("rtl.cordic_params", ISA),
    ("rtl", HARDWARE),
    ("golden", GOLDEN),
    ("microasm.engines", SYSTEM),
    ("microasm.host", SYSTEM),
    ("microasm.serial_host", SYSTEM),
    ("microasm.loop", SYSTEM),
    ("microasm.plant", SYSTEM),
    ("microasm.cli", SYSTEM),
    ("microasm.cmd_", SYSTEM),
    ("microasm.vectors", SYSTEM),
    ("microasm.options", SYSTEM),
    ("microasm.kernels.runner", SYSTEM),
    ("microasm.kernels.cli", SYSTEM),
    ("microasm", TOOLS),
)


def layer_of(module):
    for prefix, layer in LAYER_PREFIXES:
        if module == prefix or module.startswith(prefix + ".") or (prefix.endswith("_") and module.startswith(prefix)):
            return layer
    return None


def module_name(path, root=ROOT):
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_imports(path, root=ROOT):
    """(line, imported module) for every import of a project module in ``path``."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # "from pkg import sub" may name a submodule
            targets = [f"{mod}.{a.name}" if (ROOT / Path(*mod.split("."), a.name)).exists()
                       or (ROOT / Path(*mod.split("."), a.name + ".py")).exists() else mod
                       for a in node.names]
        else:
            continue
        for t in targets:
            if t.split(".")[0] in PACKAGES:
                yield node.lineno, t


def all_modules():
    for pkg in PACKAGES:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def test_every_module_has_a_layer():
    missing = [module_name(p) for p in all_modules() if layer_of(module_name(p)) is None]
    assert not missing


@pytest.mark.parametrize("path", list(all_modules()), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_run_one_way(path):
    me = layer_of(module_name(path))
    wrong = []
    for line, target in project_imports(path):
        other = layer_of(target)
        if other is None:
            continue
        if other[0] > me[0] or (other[0] == me[0] and other[1] != me[1]):
            wrong.append(f"{path.relative_to(ROOT)}:{line}: {me[1]} module imports {target} ({other[1]})")
    assert not wrong, "\n".join(wrong)


def test_the_checker_sees_a_wrong_way_import(tmp_path):
    """The walk above resolves relative and function-level imports (the cases it must not miss)."""
    (tmp_path / "rtl").mkdir()
    fake = tmp_path / "rtl" / "probe.py"
    fake.write_text("def f():\n    from golden import iss\n    from ..microasm import engines\n")
    found = [t for _, t in project_imports(fake, root=tmp_path)]
    assert found == ["golden.iss", "microasm.engines"]
    assert layer_of("golden.iss") == GOLDEN and layer_of("microasm.engines") == SYSTEM
