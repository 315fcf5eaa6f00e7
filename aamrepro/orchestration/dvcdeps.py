"""The per-module dependencies of dvc.yaml's stages: the closure of what a notebook imports
(``scripts/sync_dvc_deps.py`` writes them; ``tests/test_pipeline.py`` checks them).
"""

from __future__ import annotations

import re
from pathlib import Path

#: Subpackages a stage depends on as a whole, as one DVC directory dependency, as soon as it
#: loads any module of theirs (:func:`stage_module_deps`): the simulator and the learner are
#: small and cohesive, and a change anywhere in the world (or the learner) should re-run what
#: simulates (or trains). The study modules and the top-level ones stay per-module deps, so
#: that restyling a figure re-runs only the stages that draw it, not the evaluation.
DIRECTORY_DEPS: tuple[str, ...] = ("aamrepro/sim", "aamrepro/learn")
#: Modules a notebook may import without its stage listing them as deps (see
#: :func:`stage_module_deps`): the PettingZoo wrapper, which no notebook steps through (it is
#: covered anyway wherever the stage lists ``aamrepro/sim``).
OPTIONAL_MODULES: frozenset[str] = frozenset({"aamrepro/sim/env.py"})
#: Per-stage exceptions: stage ``train`` runs ``02_train`` with
#: ``draw=False``, so the drawing cells (and with them ``aamrepro/presentation/plots.py``) never
#: run there; restyling a figure must not retrain.
STAGE_EXCEPTIONS: dict[str, frozenset[str]] = {
    "train": frozenset({"aamrepro/presentation/plots.py"}),
}


#: Modules that load the import strings of another module (issue 29): ``factory.make_policy``
#: builds the registry's policies from their ``"module:attr"`` strings, a dependency no import
#: statement shows; a stage that loads the factory depends on every registered policy's module
#: (a stage that only reads the registry's names does not).
STRING_IMPORTS: dict[str, str] = {
    "aamrepro/evaluation/factory.py": "aamrepro/evaluation/registry.py",
}
#: A whole string constant that names an aamrepro module, optionally with ``:attr``.
_IMPORT_STRING = re.compile(r"aamrepro(\.[A-Za-z_]\w*)+(:[A-Za-z_][\w.]*)?")


def import_strings(path: str | Path, root: str | Path) -> set[str]:
    """The aamrepro module files named by the string constants of ``path`` that are import
    strings (``"aamrepro.x.y"`` or ``"aamrepro.x.y:attr"``), as the registry names its
    factories."""
    import ast

    root = Path(root)
    mods: set[str] = set()
    for node in ast.walk(ast.parse(Path(path).read_text())):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and _IMPORT_STRING.fullmatch(node.value):
            parts = Path(*node.value.partition(":")[0].split("."))
            for cand in (parts.with_suffix(".py"), parts / "__init__.py"):
                if (root / cand).is_file():
                    mods.add(cand.as_posix())
    return mods


def module_imports(path: str | Path, root: str | Path) -> set[str]:
    """The aamrepro module files (paths relative to ``root``) that the Python source at
    ``path`` imports (``import aamrepro.x``, ``from aamrepro import x``,
    ``from aamrepro.x import y``; relative imports inside the package too)."""
    import ast

    root = Path(root)
    path = Path(path)
    tree = ast.parse(path.read_text())
    pkg = None
    try:
        rel = path.resolve().relative_to(root.resolve())
        if rel.parts and rel.parts[0] == "aamrepro":
            pkg = ".".join(rel.parts[:-1])
    except ValueError:
        pass
    mods: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level and pkg:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                module = ".".join(base + ([module] if module else []))
            if module == "aamrepro":
                names = [f"aamrepro.{a.name}" for a in node.names]
            elif module.startswith("aamrepro."):
                names = [module] + [f"{module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names if a.name.split(".")[0] == "aamrepro"]
        for name in names:
            parts = Path(*name.split("."))
            for cand in (parts.with_suffix(".py"), parts / "__init__.py"):
                if (root / cand).is_file():
                    mods.add(cand.as_posix())
    return mods


def module_closure(paths: set[str] | list[str], root: str | Path) -> set[str]:
    """Every aamrepro module file that importing the sources ``paths`` (relative to ``root``)
    loads: their imports, transitively, plus the package ``__init__.py`` (which any import of
    an aamrepro module runs first) and what it imports, and the modules named by the import
    strings that a module of :data:`STRING_IMPORTS` loads."""
    root = Path(root)
    direct: set[str] = set()
    for p in paths:
        direct |= module_imports(root / p, root)
    seen: set[str] = set()
    todo = sorted(direct) + (["aamrepro/__init__.py"] if direct else [])
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        todo += sorted(module_imports(root / p, root) - seen)
        if p in STRING_IMPORTS:
            todo += sorted(import_strings(root / STRING_IMPORTS[p], root) - seen)
    return seen


def dep_covers(dep: str, module: str) -> bool:
    """Whether the dvc.yaml dependency ``dep`` (a file, or a directory without a trailing
    slash) covers the module file ``module``: the same path, or a directory above it."""
    dep = dep.rstrip("/")
    return module == dep or module.startswith(dep + "/")


def stage_module_deps(stage: str, notebooks: list[str], root: str | Path) -> list[str]:
    """The aamrepro deps a dvc.yaml stage that runs ``notebooks`` must list: the
    :data:`DIRECTORY_DEPS` it loads any module of (as the directory), then every other module
    it loads (the other parts' modules and the top level) one by one."""
    # every stage runs through scripts/run_notebook.sh, which applies aamrepro.numerics
    need = ((module_closure(notebooks, root) | {"aamrepro/numerics.py"}) - OPTIONAL_MODULES
            - STAGE_EXCEPTIONS.get(stage, frozenset()))
    deps = {next((d for d in DIRECTORY_DEPS if dep_covers(d, m)), m) for m in need}
    return sorted(deps)
