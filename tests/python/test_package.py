"""The installed package exposes the engine and reports the crate version."""

import re
from pathlib import Path

import ifprs


def test_version_matches_the_workspace_version():
    cargo = (Path(__file__).parents[2] / "Cargo.toml").read_text()
    m = re.search(r'\[workspace\.package\][^\[]*?version\s*=\s*"([^"]+)"', cargo, re.S)
    assert m is not None
    assert ifprs.__version__ == m.group(1)


# The package's modules in dependency order: a module imports only modules of an
# earlier layer (or its own package's __init__), at the top of the module.
LAYERS = [
    {"errors", "_core", "progress", "stats"},
    {"schema"},
    {"scene_schema"},
    {"scene"},
    {"scenes", "testing", "testing.strategies"},
    {"writers"},
    {"rundir"},
    {"simulation"},
    {"analysis"},
    {"verify.golden"},
    {"verify", "verify.cases"},
    {"stability"},
    {"info"},
    {"sweep", "plots"},
    {"studies", "studies.docs", "studies.pareto", "studies.record"},
    {"cli", "__main__"},
]


def _package_imports(path, name):
    """(module imported, line, inside a function) for every import of an ifprs module in ``path``."""
    import ast

    tree = ast.parse(path.read_text())
    in_function = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            in_function.update(id(n) for n in ast.walk(node) if n is not node)
    pkg = name.split(".")[:-1] if path.name != "__init__.py" else name.split(".")
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            base = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
            mod = ".".join(base + ([node.module] if node.module else []))
            targets = [mod] if node.module else [".".join(base + [a.name]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("ifprs"):
            targets = [node.module[len("ifprs.") :] if node.module != "ifprs" else ""]
        else:
            continue
        for t in targets:
            yield t.strip("."), node.lineno, id(node) in in_function


def test_the_package_imports_in_layers_without_a_cycle_or_a_function_level_workaround():
    from pathlib import Path

    root = Path(ifprs.__file__).parent
    layer = {m: i for i, mods in enumerate(LAYERS) for m in mods}
    problems = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        if name == "":
            continue  # the package's own __init__ gathers the public API
        assert name in layer, f"{name}: add it to LAYERS"
        for target, line, in_function in _package_imports(path, name):
            if target in ("", name.split(".")[0]) and "." in name:
                continue  # a subpackage's own __init__ (e.g. verify.cases -> verify)
            t = target if target in layer else target.split(".")[0]
            if in_function:
                problems.append(f"{name}:{line} imports {target} inside a function")
            if t in layer and layer[t] > layer[name]:
                problems.append(f"{name}:{line} imports {target}, a later layer")
    assert problems == []


def test_verify_list_names_every_case_with_its_description_and_runs_none(capsys, monkeypatch):
    from ifprs import cli, verify

    ran = []
    monkeypatch.setattr(verify, "run", lambda *a, **k: ran.append(a) or [])
    assert cli.main(["verify", "--list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == list(verify.CASES)
    for line, fn in zip(out, verify.CASES.values()):
        assert (fn.__doc__ or "").strip().splitlines()[0] in line
    assert ran == []
