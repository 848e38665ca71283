"""The package's layout: its import graph has no circles and keeps the layers' order.

Every import of the package's own modules counts, module-level and
function-level alike (a function-level import that only dodged a circle
would still close it here). Layers, lowest first: ``numerics`` (no model),
``model`` (one participant), ``population`` (the loop, populations,
gradients), then the workflows (``workflows``, ``analysis``, ``sweeps``),
then ``cli`` and ``tools``. A module may import its own layer or lower ones.
"""

import ast
import os

import locad_jax

ROOT = os.path.dirname(locad_jax.__file__)
REPO = os.path.dirname(ROOT)
#: Package folders outside locad_jax/ installed inside it (pyproject's package-dir).
MAPPED = {"analysis": os.path.join(REPO, "analysis"), "sweeps": os.path.join(REPO, "sweeps")}
LAYERS = {"numerics": 0, "model": 1, "population": 2, "workflows": 3, "analysis": 3,
          "sweeps": 3, "cli": 4, "tools": 4, "bench": 4}   # bench: `python -m locad_jax.bench`


def _modules() -> dict:
    """``{dotted name: file}`` of every module of the package."""
    out = {}
    roots = [("locad_jax", ROOT)] + [(f"locad_jax.{k}", v) for k, v in MAPPED.items()]
    for prefix, base in roots:
        for d, dirs, files in os.walk(base):
            dirs[:] = [x for x in dirs if x != "__pycache__" and not (
                prefix == "locad_jax" and d == base and x in MAPPED)]
            rel = os.path.relpath(d, base)
            pkg = prefix if rel == "." else prefix + "." + rel.replace(os.sep, ".")
            for f in files:
                if f.endswith(".py"):
                    out[pkg if f == "__init__.py" else f"{pkg}.{f[:-3]}"] = os.path.join(d, f)
    return out


MODULES = _modules()


def _imports(name: str, path: str) -> set:
    """The package's modules that module ``name`` imports (anywhere in the file)."""
    is_pkg = path.endswith("__init__.py")
    base = name if is_pkg else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(open(path).read())):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = base.split(".")
                mod = ".".join(parts[:len(parts) - node.level + 1])
                mod = f"{mod}.{node.module}" if node.module else mod
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in MODULES else mod
                       for a in node.names]
        for t in targets:
            while t and t not in MODULES:
                t = t.rpartition(".")[0]
            if t and t != name and t.startswith("locad_jax"):
                found.add(t)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _layer(name: str):
    parts = name.split(".")
    return LAYERS.get(parts[1]) if len(parts) > 1 else None


def test_every_module_is_in_a_layer():
    loose = [m for m in MODULES if m != "locad_jax" and _layer(m) is None]
    assert not loose, f"modules outside the layers: {loose}"
    assert {"locad_jax.model.stride", "locad_jax.population.loop",
            "locad_jax.workflows.runner", "locad_jax.cli.main"} <= set(MODULES)


def test_no_import_circles():
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(GRAPH[m]):
            if state.get(n) == "open":
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(n):] + [n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = "done"

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


def test_layers_import_only_their_own_or_lower_ones():
    bad = [f"{m} -> {n}" for m, deps in GRAPH.items() for n in deps
           if _layer(m) is not None and _layer(n) is not None and _layer(n) > _layer(m)]
    assert not bad, bad


def test_the_package_root_imports_nothing_of_its_own_eagerly():
    """``import locad_jax`` loads its sub-packages on first use (PEP 562)."""
    assert GRAPH["locad_jax"] == set()


def test_pyproject_lists_every_package():
    try:
        import tomllib
    except ModuleNotFoundError:   # Python < 3.11
        import tomli as tomllib

    with open(os.path.join(REPO, "pyproject.toml"), "rb") as f:
        listed = set(tomllib.load(f)["tool"]["setuptools"]["packages"])
    packages = {m for m, p in MODULES.items() if p.endswith("__init__.py")}
    assert packages == listed
