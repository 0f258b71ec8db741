"""Structure: no import cycle inside a package or between packages (lazy imports included);
nothing in the product or bench/ imports studies/; one atomic writer; no shipped model's file
name outside the registry; committed results name no machine's paths; reading results never
rewrites them, and writing one leaves it whole or not at all; each README indexes its scripts."""
from __future__ import annotations

import ast
import json
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"gcf_rt": ROOT / "runtime" / "src" / "gcf_rt", "gcf_train": ROOT / "train" / "gcf_train",
            "gcf_export": ROOT / "export" / "gcf_export", "gcf_cli": ROOT / "cli" / "gcf_cli",
            "bench": ROOT / "bench", "studies": ROOT / "studies"}
PRODUCT = ("gcf_rt", "gcf_train", "gcf_export", "gcf_cli")


def _modules(package: str) -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package."""
    root = PACKAGES[package]
    found = {}
    for path in root.rglob("*.py"):
        if "tests" in path.relative_to(root).parts:
            continue
        parts = [package, *path.relative_to(root).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imported(tree: ast.AST) -> list[str]:
    """Every module name an import statement names, at any depth, except under TYPE_CHECKING
    (annotations only, never run)."""
    names: list[str] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.extend([node.module] + [f"{node.module}.{a.name}" for a in node.names])
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return names


def _import_graph(package: str) -> dict[str, set[str]]:
    modules = _modules(package)
    return {name: {target for target in _imported(ast.parse(path.read_text()))
                   if target in modules and target != name}
            for name, path in modules.items()}


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of the graph as a path that returns to its start, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def walk(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (cycle := walk(nxt)):
                return cycle
        state[node] = 2
        path.pop()
        return None

    for start in sorted(graph):
        if start not in state and (cycle := walk(start)):
            return cycle
    return None


def _package_graph() -> dict[str, set[str]]:
    """Package -> the other packages any of its modules imports, lazy and type-only imports
    included (a type-only import still ties the two packages' code together)."""
    graph: dict[str, set[str]] = {}
    for package in PACKAGES:
        targets = set()
        for path in _modules(package).values():
            tree = ast.parse(path.read_text())
            names = [alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
                     for alias in node.names]
            names += [node.module for node in ast.walk(tree)
                      if isinstance(node, ast.ImportFrom) and node.module and node.level == 0]
            targets |= {name.split(".")[0] for name in names}
        graph[package] = (targets & set(PACKAGES)) - {package}
    return graph


def test_no_import_cycle_between_packages():
    graph = _package_graph()
    assert graph["gcf_export"] >= {"gcf_train", "gcf_rt"}  # the graph sees real imports
    cycle = _find_cycle(graph)
    assert cycle is None, " -> ".join(cycle)


def test_nothing_in_the_product_or_bench_imports_studies():
    graph = _package_graph()
    assert "bench" in graph["studies"]  # studies may take bench's timing helpers
    assert [p for p in (*PRODUCT, "bench") if "studies" in graph[p]] == []
    assert [p for p in PRODUCT if "bench" in graph[p]] == []


def test_the_runtime_imports_nothing_of_training():
    assert _package_graph()["gcf_rt"] == set()


def _calls(tree: ast.AST) -> list[tuple[ast.Call, list[ast.AST]]]:
    """Every call with the chain of nodes that encloses it."""
    found = []

    def visit(node: ast.AST, outer: list[ast.AST]) -> None:
        if isinstance(node, ast.Call):
            found.append((node, outer))
        for child in ast.iter_child_nodes(node):
            visit(child, outer + [node])

    visit(tree, [])
    return found


def _call_name(call: ast.Call) -> str:
    func = call.func
    return func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")


def _inside_with(outer: list[ast.AST], *managers: str) -> bool:
    return any(isinstance(node, ast.With) and any(
        isinstance(item.context_expr, ast.Call) and _call_name(item.context_expr) in managers
        for item in node.items) for node in outer)


def test_one_atomic_writer():
    """Files are put in place by `gcf_rt.atomic` alone: no other product module renames, and
    every serialiser that writes by name (torch.save, onnx.save_model, savefig) writes the
    temporary path of `atomic_path` (or into a temporary folder that is thrown away)."""
    writer = PACKAGES["gcf_rt"] / "atomic.py"
    offenders, serialised = [], 0
    for package in PRODUCT:
        for path in _modules(package).values():
            for call, outer in _calls(ast.parse(path.read_text())):
                name = _call_name(call)
                if name in ("replace", "rename") and isinstance(call.func, ast.Attribute) and \
                        getattr(call.func.value, "id", "") == "os" and path != writer:
                    offenders.append(f"{path.relative_to(ROOT)}:{call.lineno} os.{name}")
                if name in ("save", "save_model", "savefig") and isinstance(call.func,
                                                                           ast.Attribute):
                    serialised += 1
                    if not _inside_with(outer, "atomic_path", "TemporaryDirectory"):
                        offenders.append(f"{path.relative_to(ROOT)}:{call.lineno} {name}")
    assert serialised >= 3 and offenders == []


def test_no_shipped_file_name_outside_the_registry():
    """Scripts, benchmarks, studies, build files and tests ask gcf_rt.registry (or
    gcf_train.shipped) for a shipped model's files instead of naming them."""
    from gcf_rt.registry import REGISTRY, SUFFIXES

    stems = [f"{entry.name}{suffix}" for entry in REGISTRY for suffix in SUFFIXES.values()]
    code = (".py", ".sh", ".cmake", ".txt", ".toml", ".cpp", ".hpp")
    allowed = {"runtime/src/gcf_rt/registry.py",  # the one place that names them
               "runtime/tests/test_rt_registry.py"}  # which checks that it does
    named = [f"{path.relative_to(ROOT)}: {stem}" for path in _committed(".")
             if path.suffix in code or path.name in ("Makefile", "CMakeLists.txt")
             if str(path.relative_to(ROOT)) not in allowed and path.is_file()
             for stem in stems if stem in path.read_text(errors="replace")]
    assert named == []


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_no_import_cycle_inside_a_package(package):
    graph = _import_graph(package)
    assert len(graph) > (1 if package == "gcf_cli" else 3)
    cycle = _find_cycle(graph)
    assert cycle is None, " -> ".join(cycle)


def test_the_cycle_finder_finds_a_lazy_cycle():
    tree = ast.parse("def f():\n    from gcf_rt.explain import x\n"
                     "if TYPE_CHECKING:\n    from gcf_rt.scene import y\n")
    assert _imported(tree) == ["gcf_rt.explain", "gcf_rt.explain.x"]
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": set()}) is None


# A path under a machine's own roots (POSIX or a Windows drive), not a repo-relative one.
ROOTS = rb"work|home|root|tmp|usr|opt|mnt|var|srv|Users|private"
ABSOLUTE_PATH = re.compile(rb"(?<![\w.~-])/(?:" + ROOTS + rb")/|[A-Za-z]:\\\\?(?:Users|Windows)")


def _committed(*folders: str) -> list[Path]:
    listed = subprocess.run(["git", "ls-files", *folders], cwd=ROOT, capture_output=True,
                            text=True)
    if listed.returncode != 0:  # not a git checkout: every file there
        return [p for f in folders for p in (ROOT / f).rglob("*") if p.is_file()]
    return [ROOT / line for line in listed.stdout.splitlines()]


def test_committed_results_and_models_hold_no_absolute_path():
    files = _committed("bench/results", "studies/results", "models")
    assert len(files) > 10
    offenders = {str(p.relative_to(ROOT)): m[0].decode(errors="replace") for p in files
                 if (m := ABSOLUTE_PATH.search(p.read_bytes()))}
    assert not offenders, offenders
    assert ABSOLUTE_PATH.search(b'"command": "/work/venv/bin/python -m gcf_train"')
    assert not ABSOLUTE_PATH.search(b'"command": "python -m gcf_train --config configs/x.toml"')


def test_reading_accuracy_results_never_rewrites_them(tmp_path, monkeypatch):
    from studies import accuracy_results as results

    monkeypatch.setattr(results, "PER_RUN", tmp_path)
    old = {"data": "synth", "variant": "gcf", "seed": 0, "samples_per_s": 10.0}  # an old record
    text = json.dumps(old) + "\n"
    (tmp_path / "synth-gcf-s0.json").write_text(text)
    assert results.load_runs() == [old]
    assert (tmp_path / "synth-gcf-s0.json").read_text() == text


@pytest.mark.parametrize("folder, helpers", [("bench", ("__init__.py",)),
                                             ("studies", ("__init__.py",))])
def test_each_readme_names_every_script_of_its_folder(folder, helpers):
    """A newcomer finds each benchmark in bench/README.md and each study in studies/README.md."""
    index = (ROOT / folder / "README.md").read_text()
    scripts = sorted(p.name for p in (ROOT / folder).glob("*.py") if p.name not in helpers)
    assert len(scripts) >= 3
    assert [name for name in scripts if f"`{folder}/{name}`" not in index
            and f"`{name}`" not in index] == []


def test_a_study_record_cut_off_mid_write_leaves_no_record(tmp_path):
    """A record's existence marks its run finished, so half of one must never be left."""
    from studies import runner
    path = tmp_path / "records" / "zara1-gcf-s0.json"
    assert json.loads(runner.write_record(path, {"seed": 0}).read_text()) == {"seed": 0}

    # json.dump streams: the seed and the curve are written before the last value fails
    with pytest.raises(TypeError):
        runner.write_record(path, {"seed": 1, "val_curve": [0.5] * 100, "test": object()})
    assert json.loads(path.read_text()) == {"seed": 0}  # the whole earlier record, untouched
    assert [p.name for p in path.parent.glob("*.json")] == ["zara1-gcf-s0.json"]
    assert [p.name for p in path.parent.iterdir()] == ["zara1-gcf-s0.json"]  # no temp left
