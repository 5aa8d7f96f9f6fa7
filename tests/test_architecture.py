"""The house rules, checked: imports flow one way with no cycle, the env imports neither
orbax nor the host loop, and the README's layout names modules that exist."""

import ast
import os
import re
import subprocess
import sys

import usv_jax

ROOT = os.path.dirname(usv_jax.__file__)
REPO = os.path.dirname(ROOT)

# Lower layers never import higher ones: dynamics/sensors/world -> env -> agents ->
# training -> evaluation/analysis/policy -> runner/sweep -> bench/cli.
LAYERS = [
    ("usv_jax._validation", 0),
    ("usv_jax.machine", 0),
    ("usv_jax.dynamics", 1),
    ("usv_jax.sensors", 1),
    ("usv_jax.world", 1),
    ("usv_jax.env", 2),
    ("usv_jax.agents", 3),
    ("usv_jax.training", 4),
    ("usv_jax.evaluation", 5),
    ("usv_jax.analysis", 5),
    ("usv_jax.policy", 5),
    ("usv_jax.runner", 6),
    ("usv_jax.sweep", 6),
    ("usv_jax.bench", 7),
    ("usv_jax.cli", 7),
]


def layer(module: str) -> int:
    for prefix, rank in LAYERS:
        if module == prefix or module.startswith(prefix + "."):
            return rank
    raise AssertionError(f"{module} is in no layer: add it to LAYERS")


def modules() -> dict:
    """module name -> file, for every module of the package but its root ``__init__``."""
    out = {}
    for dirpath, _, files in os.walk(ROOT):
        for f in files:
            if f.endswith(".py"):
                rel = os.path.relpath(os.path.join(dirpath, f), REPO)[:-3].replace(os.sep, ".")
                name = rel[: -len(".__init__")] if rel.endswith(".__init__") else rel
                if name != "usv_jax":
                    out[name] = os.path.join(dirpath, f)
    return out


def imports_of(name: str, path: str, known) -> set:
    """usv_jax modules that ``name`` imports anywhere in its file (functions included)."""
    out = set()
    package = name if path.endswith("__init__.py") else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(open(path).read())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for t in targets:
            if t.startswith("usv_jax"):
                if t == "usv_jax":
                    raise AssertionError(f"{name} imports the root package; import the module it needs")
                while t not in known:
                    t = t.rsplit(".", 1)[0]
                out.add(t)
    out.discard(name)
    return out


def test_imports_flow_one_way_without_cycles():
    mods = modules()
    graph = {m: imports_of(m, p, mods) for m, p in mods.items()}
    upward = [f"{a} -> {b}" for a, deps in graph.items() for b in deps if layer(b) > layer(a)]
    assert not upward, "modules importing upward: " + ", ".join(sorted(upward))
    # Cycle check by depth-first search (a package's __init__ importing its own modules
    # is how a package re-exports; those edges are left out).
    edges = {
        a: {b for b in deps if not a.startswith(b + ".") and not b.startswith(a + ".")} for a, deps in graph.items()
    }
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = "open"
        for n in edges[m]:
            if state.get(n) == "open":
                cycles.append(" -> ".join(stack[stack.index(n) :] + [n]))
            elif n not in state:
                visit(n, stack + [n])
        state[m] = "done"

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles: " + "; ".join(cycles)


def test_the_env_imports_neither_orbax_nor_the_host_loop():
    code = (
        "import sys; from usv_jax import USVEnv; "
        "bad = [m for m in sys.modules if m.startswith(('orbax', 'usv_jax.training', 'usv_jax.agents', "
        "'usv_jax.runner', 'matplotlib'))]; print(bad); assert not bad"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_every_module_named_in_the_readme_layout_exists():
    text = open(os.path.join(REPO, "README.md")).read()
    block = text.split("## Layout", 1)[1].split("```", 2)[1]
    checked, folder = [], None
    for line in block.splitlines():
        head = line.split()[0] if line.strip() else ""
        if line and not line[0].isspace():  # a new entry: a folder, or a module of usv_jax/
            folder = os.path.dirname(head) if head.endswith(".py") else head.rstrip("/")
            if not head.startswith(("usv_jax", "experiments", "notebooks")):
                folder = None
        if folder is None:
            continue
        for name in re.findall(r"\b([\w]+\.(?:py|sh|md))\b", line):
            path = os.path.join(REPO, folder, name)
            if name.endswith(".md") and not os.path.exists(path):
                continue  # markdown names in prose
            if "*" in name:
                continue
            assert os.path.exists(path), f"README layout names {path}, which does not exist"
            checked.append(path)
    for f in ("ppo.py", "a2c.py", "sac.py", "loop.py", "callbacks.py", "render.py", "policy.py"):
        assert any(p.endswith(f) for p in checked), f
    assert len(checked) > 40
