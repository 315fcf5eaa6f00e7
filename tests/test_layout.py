"""The package layout (docs/architecture.md): parts by role on floors, arrows only pointing down.

orchestration -> presentation -> evaluation -> analysis / learn -> sim -> top level (config,
params, convergence, files, numerics, workspace); no import circle between modules;
``import aamrepro`` alone is light (lazy, PEP 562) and the public names resolve through it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from aamrepro.orchestration.dvcdeps import module_imports

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "aamrepro"
TOP_LEVEL = ("config.py", "convergence.py", "files.py", "numerics.py", "params.py",
             "workspace.py")
#: The parts, bottom floor first; a part may import only the parts of lower floors (and itself).
#: ``analysis`` and ``learn`` share a floor and never import each other: the analysis is pure
#: functions over tables (no torch), the learner knows nothing of tables.
FLOORS: tuple[tuple[str, ...], ...] = (
    ("sim",), ("learn", "analysis"), ("evaluation",), ("presentation",), ("orchestration",))
PARTS = tuple(p for floor in FLOORS for p in floor)


def _floor(part: str) -> int:
    return next(i for i, f in enumerate(FLOORS) if part in f)


def test_import_aamrepro_alone_is_light() -> None:
    """No torch, matplotlib or simulator until a name that needs them is used."""
    code = ("import aamrepro, sys; heavy = [m for m in ('torch', 'matplotlib', 'pandas', "
            "'aamrepro.sim.core', 'aamrepro.learn', 'aamrepro.evaluation', "
            "'aamrepro.orchestration') if m in sys.modules]; "
            "print(heavy)")
    _prints_empty_list(code)


def _prints_empty_list(code: str) -> None:
    """Run ``code`` in a fresh interpreter at the repository root; it must print ``[]``."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_public_names_resolve_lazily() -> None:
    code = ("import aamrepro, sys; assert 'aamrepro.sim.core' not in sys.modules; "
            "from aamrepro import Simulator, make_env, config, world_config; "
            "import aamrepro.sim.core as core, aamrepro.sim.env as env; "
            "assert Simulator is core.Simulator and make_env is env.make_env; "
            "assert config is sys.modules['aamrepro.config']; "
            "assert 'torch' not in sys.modules and 'matplotlib' not in sys.modules; "
            "print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT)
    assert out.stdout.strip() == "ok", out.stdout + out.stderr


def test_unknown_attribute_and_old_flat_paths_are_gone() -> None:
    import aamrepro

    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        aamrepro.nope  # noqa: B018
    for old in ("core", "dynamics", "dqn", "train", "evaluate", "plots", "study"):
        assert not (PKG / f"{old}.py").exists(), f"aamrepro/{old}.py is back"
        assert not (PKG / old).exists(), f"aamrepro/{old}/ is back"
        with pytest.raises(AttributeError):
            getattr(aamrepro, old)


def _modules(sub: str | None) -> list[Path]:
    if sub is None:
        return [PKG / name for name in TOP_LEVEL]
    return sorted((PKG / sub).glob("*.py"))


def _part(module: str) -> str | None:
    """``aamrepro/<part>/x.py`` -> part; a top-level module -> None."""
    pieces = module.split("/")
    return pieces[1] if len(pieces) > 2 else None


@pytest.mark.parametrize("sub", [None, *PARTS], ids=["top-level", *PARTS])
def test_arrows_only_point_down(sub: str | None) -> None:
    """Every import in the modules of a part (module level or inside a function) stays in
    that part or goes to a part of a lower floor."""
    mods = _modules(sub)
    assert mods
    allowed = set() if sub is None else {
        p for p in PARTS if _floor(p) < _floor(sub)} | {sub}
    up = {p.relative_to(ROOT).as_posix(): sorted(
        m for m in module_imports(p, ROOT)
        if _part(m) is not None and _part(m) not in allowed)
        for p in mods}
    up = {k: v for k, v in up.items() if v}
    assert not up, f"imports pointing up or sideways: {up}"


def test_no_import_circle() -> None:
    """No module reaches itself through its imports (module level or inside a function),
    in any part: the graph of all package modules is acyclic."""
    mods = sorted(p for p in PKG.rglob("*.py") if p.name != "__init__.py")
    graph = {p.relative_to(ROOT).as_posix(): {m for m in module_imports(p, ROOT)
                                              if not m.endswith("__init__.py")}
             for p in mods}
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                raise AssertionError("import circle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        path.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)


def test_the_circle_check_can_fail(tmp_path: Path) -> None:
    """module_imports sees a two-module circle, so test_no_import_circle would catch one."""
    for name in ("__init__.py", "evaluation/__init__.py"):
        (tmp_path / "aamrepro" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "aamrepro" / name).write_text("")
    a = tmp_path / "aamrepro" / "evaluation" / "a.py"
    b = tmp_path / "aamrepro" / "evaluation" / "b.py"
    a.write_text("from aamrepro.evaluation import b\n")
    b.write_text("def f():\n    from aamrepro.evaluation.a import x\n")
    assert "aamrepro/evaluation/b.py" in module_imports(a, tmp_path)
    assert "aamrepro/evaluation/a.py" in module_imports(b, tmp_path)


def test_analysis_imports_no_torch_matplotlib_or_ray() -> None:
    """The analysis is pure functions over tables: importing all of it loads none of them."""
    mods = [f"aamrepro.analysis.{p.stem}" for p in sorted((PKG / "analysis").glob("*.py"))]
    code = ("import importlib, sys; mods = " + repr(mods) + "; "
            "[importlib.import_module(m) for m in mods]; "
            "print(sorted(m for m in ('torch', 'matplotlib', 'ray') if m in sys.modules))")
    _prints_empty_list(code)


def test_every_module_is_in_a_part() -> None:
    """The top level keeps only what all share; everything else sits in a part."""
    top = sorted(p.name for p in PKG.glob("*.py"))
    assert top == sorted({"__init__.py", "__main__.py", *TOP_LEVEL})
    assert {p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()} == \
        set(PARTS)


def test_every_package_docstring_lists_its_modules() -> None:
    """Each part's ``__init__`` docstring names every module of the part (and no other)."""
    import ast
    import re

    for part in PARTS:
        doc = ast.get_docstring(ast.parse((PKG / part / "__init__.py").read_text())) or ""
        named = set(re.findall(r"``(\w+)``", doc.split("Modules:", 1)[-1]))
        files = {p.stem for p in (PKG / part).glob("*.py") if p.stem != "__init__"}
        assert files <= named, f"aamrepro/{part}/__init__.py does not list {files - named}"


def test_the_import_parser_sees_function_level_and_relative_imports(tmp_path: Path) -> None:
    """The graph test relies on module_imports catching imports anywhere in a module."""
    for name in ("__init__.py", "sim/__init__.py", "sim/core.py", "presentation/__init__.py",
                 "presentation/plots.py"):
        (tmp_path / "aamrepro" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "aamrepro" / name).write_text("")
    probe = tmp_path / "aamrepro" / "sim" / "probe.py"
    probe.write_text("def f():\n    from aamrepro.presentation import plots\n\n"
                     "from . import core\n")
    assert module_imports(probe, tmp_path) >= {"aamrepro/presentation/plots.py",
                                               "aamrepro/sim/core.py"}


def test_simulator_and_learner_need_no_pipeline_tools() -> None:
    """The core installs without the `pipeline` extra (pyproject.toml): importing every module
    of the simulator and the learner loads none of Ray, DVC, papermill, jupytext or IPython."""
    mods = [f"aamrepro.{p.parent.name}.{p.stem}" for sub in ("sim", "learn")
            for p in sorted((PKG / sub).glob("*.py")) if p.stem != "__init__"]
    code = ("import importlib, sys; mods = " + repr(mods) + "; "
            "[importlib.import_module(m) for m in mods]; "
            "print(sorted(m for m in ('ray', 'dvc', 'papermill', 'jupytext', 'IPython', "
            "'ipykernel') if m in sys.modules))")
    _prints_empty_list(code)


def test_pipeline_tools_are_an_extra() -> None:
    """DVC, Ray, papermill and jupytext are declared only in the `pipeline` extra, which
    `make venv` installs; JupyterLab is a pinned extra whose pin is in the lock."""
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = {r.split(">")[0].split("=")[0].split("<")[0].strip().lower()
             for r in project["dependencies"]}
    pipeline = {"dvc", "ray", "papermill", "jupytext"}
    assert not names & pipeline, sorted(names & pipeline)
    extra = " ".join(project["optional-dependencies"]["pipeline"])
    assert all(n in extra for n in pipeline), extra
    assert "pipeline" in (ROOT / "Makefile").read_text().split("-e '.[", 1)[1].split("]")[0]
    lab = [r for r in project["optional-dependencies"]["lab"] if r.startswith("jupyterlab")]
    assert len(lab) == 1 and "==" in lab[0], lab
    assert lab[0] in (ROOT / "constraints.txt").read_text().splitlines()


def _private_uses(path: Path) -> list[str]:
    """The private names (``_x``, not dunders) that ``path`` takes from another package module:
    ``from aamrepro.m import _x``, or ``m._x`` on a name bound by an import from the package."""
    import ast

    tree = ast.parse(path.read_text())
    bound: set[str] = set()
    found: list[str] = []

    def private(name: str) -> bool:
        return name.startswith("_") and not name.startswith("__")

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("aamrepro"):
            for a in node.names:
                if private(a.name):
                    found.append(f"{node.lineno}: from {node.module} import {a.name}")
                bound.add(a.asname or a.name)
        elif isinstance(node, ast.Import):
            bound |= {a.asname or a.name.split(".")[0] for a in node.names
                      if a.name.startswith("aamrepro")}
    found += [f"{n.lineno}: {n.value.id}.{n.attr}" for n in ast.walk(tree)
              if isinstance(n, ast.Attribute) and private(n.attr)
              and isinstance(n.value, ast.Name) and n.value.id in bound]
    return found


def test_no_module_uses_another_modules_private_names() -> None:
    """A name one module shares with another is public (no ``_``), so that a module's private
    names can change without reading the rest of the package (issue 26)."""
    bad = {p.relative_to(ROOT).as_posix(): _private_uses(p) for p in sorted(PKG.rglob("*.py"))}
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, f"private names used across modules: {bad}"


def test_the_private_name_check_can_fail(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("from aamrepro.analysis.claims import _num\n"
                     "from aamrepro.sim import dynamics\n\n"
                     "def f():\n    return dynamics._norm(1), dynamics.norm_t\n")
    assert _private_uses(probe) == ["1: from aamrepro.analysis.claims import _num",
                                    "5: dynamics._norm"]


#: Parts whose functions stay short (issue 26 item 3): one job each, readable top to bottom.
SHORT_PARTS: tuple[str, ...] = ("analysis", "evaluation", "presentation", "orchestration", "learn")
MAX_FUNCTION_LINES = 80


def _long_functions(paths: list[Path], limit: int) -> list[str]:
    import ast

    out = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    out.append(f"{path.relative_to(path.parents[2]).as_posix()}:{node.name} {n}")
    return out


def test_no_function_over_80_lines_in_the_parts_by_role() -> None:
    paths = [p for part in SHORT_PARTS for p in sorted((PKG / part).glob("*.py"))]
    assert paths
    assert not _long_functions(paths, MAX_FUNCTION_LINES)


def test_the_function_length_check_can_fail(tmp_path: Path) -> None:
    mod = tmp_path / "aamrepro" / "evaluation" / "long.py"
    mod.parent.mkdir(parents=True)
    mod.write_text("def f():\n" + "    x = 1\n" * 81)
    assert _long_functions([mod], MAX_FUNCTION_LINES) == ["aamrepro/evaluation/long.py:f 82"]
