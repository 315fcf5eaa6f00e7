"""The package layout (docs/architecture.md): three parts, arrows only pointing down.

study -> learn -> sim -> top level (config, convergence, files, workspace); ``import aamrepro``
alone is light (lazy, PEP 562) and the public names resolve through it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from aamrepro.study.pipeline import module_imports

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "aamrepro"
TOP_LEVEL = ("config.py", "convergence.py", "files.py", "numerics.py", "workspace.py")


def test_import_aamrepro_alone_is_light() -> None:
    """No torch, matplotlib or simulator until a name that needs them is used."""
    code = ("import aamrepro, sys; heavy = [m for m in ('torch', 'matplotlib', 'pandas', "
            "'aamrepro.sim.core', 'aamrepro.learn', 'aamrepro.study') if m in sys.modules]; "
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
    for old in ("core", "dynamics", "dqn", "train", "evaluate", "analysis", "plots"):
        assert not (PKG / f"{old}.py").exists(), f"aamrepro/{old}.py is back"
        with pytest.raises(AttributeError):
            getattr(aamrepro, old)


def _modules(sub: str | None) -> list[Path]:
    if sub is None:
        return [PKG / name for name in TOP_LEVEL]
    return sorted((PKG / sub).glob("*.py"))


@pytest.mark.parametrize(("sub", "forbidden"), [
    ("sim", ("aamrepro/learn/", "aamrepro/study/")),
    ("learn", ("aamrepro/study/",)),
    (None, ("aamrepro/sim/", "aamrepro/learn/", "aamrepro/study/")),
], ids=["sim", "learn", "top-level"])
def test_arrows_only_point_down(sub: str | None, forbidden: tuple[str, ...]) -> None:
    """Every import in the modules of a part (module level or inside a function) stays in
    that part or goes below it."""
    mods = _modules(sub)
    assert mods
    up = {p.relative_to(ROOT).as_posix(): sorted(m for m in module_imports(p, ROOT)
                                                 if m.startswith(forbidden))
          for p in mods}
    up = {k: v for k, v in up.items() if v}
    assert not up, f"imports pointing up: {up}"


def test_every_module_is_in_a_part() -> None:
    """The top level keeps only what all share; everything else sits in sim/learn/study."""
    top = sorted(p.name for p in PKG.glob("*.py"))
    assert top == sorted({"__init__.py", "__main__.py", *TOP_LEVEL})
    assert {p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()} == {
        "sim", "learn", "study"}


def test_the_import_parser_sees_function_level_and_relative_imports(tmp_path: Path) -> None:
    """The graph test relies on module_imports catching imports anywhere in a module."""
    for name in ("__init__.py", "sim/__init__.py", "sim/core.py", "study/__init__.py",
                 "study/plots.py"):
        (tmp_path / "aamrepro" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "aamrepro" / name).write_text("")
    probe = tmp_path / "aamrepro" / "sim" / "probe.py"
    probe.write_text("def f():\n    from aamrepro.study import plots\n\nfrom . import core\n")
    assert module_imports(probe, tmp_path) >= {"aamrepro/study/plots.py",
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
