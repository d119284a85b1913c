"""The package's layers and the direction of its imports: the models and the
input checks at the base; the simulated robot and the controller side by side
(neither imports the other: the controller sees only measurements and the
model file); the experiment harness over both; the studies over the harness;
the command line on top. No module takes a private name from another
subpackage."""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "dynmod_drake"
RANK = {"version": 0, "validation": 0, "models": 0, "robot": 1, "control": 1, "harness": 2, "studies": 3, "hardware": 3,
        "app": 4}


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts == ("__init__",):
            continue                       # the package's front door may re-export anything
        yield path, parts


def _imports(path, parts):
    """(imported module parts under dynmod_drake, imported names) of a module."""
    package = list(parts[:-1]) if parts[-1] != "__init__" else list(parts[:-1])
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
            target = base + (node.module.split(".") if node.module else [])
            names = [a.name for a in node.names]
            if not node.module:          # from . import x
                for name in names:
                    yield tuple(target + [name]), []
            else:
                yield tuple(target), names
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            module = node.module if isinstance(node, ast.ImportFrom) else None
            for name in ([module] if module else [a.name for a in node.names]):
                if name and name.startswith("dynmod_drake."):
                    yield tuple(name.split(".")[1:]), []


def test_every_module_is_in_a_layer():
    for path, parts in _modules():
        assert parts[0] in RANK, f"{path}: not in a layer {sorted(RANK)}"


def test_imports_point_one_way():
    bad = []
    for path, parts in _modules():
        layer = parts[0]
        for target, names in _imports(path, parts):
            if not target:
                continue
            other = target[0]
            if other == layer:
                continue
            if RANK[other] >= RANK[layer]:
                bad.append(f"{'/'.join(parts)} imports {'.'.join(target)}")
            private = [n for n in names if n.startswith("_")]
            if private:
                bad.append(f"{'/'.join(parts)} takes private {private} from {'.'.join(target)}")
    assert not bad, "\n".join(bad)
