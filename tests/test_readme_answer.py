"""The README's answer block is the committed report JSON's (scripts/readme_answer.py,
issue 31 item 4): no hand-written number or comparison word in it."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script():  # noqa: ANN202 - the module
    spec = importlib.util.spec_from_file_location("readme_answer",
                                                  ROOT / "scripts" / "readme_answer.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_readme_holds_the_reports_answer() -> None:
    assert _script().main(["--readme", str(ROOT / "README.md"), "--check"]) == 0


def test_block_is_rewritten_and_stale_blocks_are_caught(tmp_path: Path) -> None:
    from aamrepro.presentation.answer import README_BEGIN, README_END

    mod = _script()
    (tmp_path / "docs").mkdir()
    report = {"answer": [], "sections": {}, "studies": []}
    (tmp_path / "docs" / "r.json").write_text(json.dumps(report))
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{README_BEGIN}\nold text 12.3 % fewer\n{README_END}\n\nrest\n")
    args = ["--readme", str(readme), "--report", "docs/r.json"]
    assert mod.main([*args, "--check"]) == 1
    assert mod.main(args) == 0
    text = readme.read_text()
    assert "old text" not in text and "No study of this report" in text
    assert text.startswith("# x\n\n") and text.endswith(f"{README_END}\n\nrest\n")
    assert mod.main([*args, "--check"]) == 0
    readme.write_text("# no markers\n")
    with pytest.raises(SystemExit, match="no block between"):
        mod.main(args)
