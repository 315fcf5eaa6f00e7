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


def test_committed_readme_holds_the_learner_reports_table() -> None:
    assert _script().main(["--readme", str(ROOT / "README.md"), "--block", "learner",
                           "--check"]) == 0


def test_learner_table_has_one_row_per_dqn_from_the_reports_numbers(tmp_path: Path) -> None:
    """One row per world and study for the DQN (the shielded DQN stays in the report), every
    number and verdict of a row also in the long-form sentence of the same item (the table
    cannot contradict the report's answer): the replication report's items stand in for the
    learner's (the same structure; one with 3 seeds, one with 1)."""
    import re

    from aamrepro.presentation import answer as text

    mod = _script()
    words = {mod.ans.FEWER: "fewer", mod.ans.MORE: "more",
             mod.ans.MIXED: "not measurably fewer or more"}  # as the answer block says them
    report = json.loads((ROOT / "docs" / "replication_report.json").read_text())
    items = [(w["world"], it) for w in report["answer"] for it in w["items"]]
    dqn = [(w, it) for w, it in items if it["policy"] == "dqn"]
    assert len(dqn) < len(items)  # the shielded DQN is there to be left out
    assert {it["seeds"] >= 2 for _, it in dqn} == {True, False}  # both branches are exercised
    block = mod.learner_block(report, "docs/r.json")
    rows = [ln for ln in block.splitlines() if ln.startswith("| `")]
    assert len(rows) == len(dqn)
    number = re.compile(r"-?[\d,]+\.\d+(?: %)?(?: \[-?[\d,]+\.\d+, -?[\d,]+\.\d+\])?")
    for row, (world, it) in zip(rows, dqn):
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[:4] == [f"`{world}`", f"`{it['study']}`", str(it["seeds"]),
                             f"`{it['resolver']}`"]
        long = text._short_line(world, it)
        for cell in cells[4:]:
            for num in number.findall(cell):  # whole numbers: "1.0 %" is not in "11.0 %"
                assert re.search(rf"(?<![\d.,]){re.escape(num)}", long), (num, long)
        assert cells[4].startswith(f"**{words[it['answer']]}**"), cells[4]
        for cell, key in zip(cells[5:], ("landed_aircraft_share", "valid_exit_share")):
            verdict = text._VERDICT_TEXT[mod.ans.decided(it["costs"][key])]
            assert cell.endswith(f"({verdict})"), cell
        paired = it["main"]["paired"] if it["seeds"] >= 2 else it["main"]["paired_episodes"]
        assert text._ci(paired, "los_in_flight_per_fh") in cells[4]
        assert ("P(better)" in cells[4]) == (it["seeds"] >= 2)
        land = it["costs"]["landed_aircraft_share"]
        assert cells[5].startswith(f"{100 * land['pooled_a']['mean']:,.2f} % ["), cells[5]
    readme = tmp_path / "README.md"
    readme.write_text(f"a\n{mod.LEARNER_BEGIN}\nold 1.6 %\n{mod.LEARNER_END}\nb\n")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "r.json").write_text(json.dumps(report))
    args = ["--readme", str(readme), "--block", "learner", "--report", "docs/r.json"]
    assert mod.main([*args, "--check"]) == 1
    assert mod.main(args) == 0 and mod.main([*args, "--check"]) == 0
    assert readme.read_text() == f"a\n{block}\nb\n"
    assert "No study of this report evaluated a classical resolver" in \
        mod.learner_block({"answer": []})
    assert "computed before the answer existed" in mod.learner_block({})


def test_learner_table_says_why_a_row_has_no_interval() -> None:
    """A comparison that failed, or one run on each side without episodes, prints its reason
    once, beside the answer word of the replication block ("undecided")."""
    mod = _script()
    item = {"study": "s", "policy": "dqn", "seeds": 1, "resolver": "mvp",
            "answer": "no interval", "main": {"why": "one run on each side", "seeds": 1},
            "costs": {}}
    row = [ln for ln in mod.learner_block({"answer": [{"world": "v2", "items": [item]}]})
           .splitlines() if ln.startswith("| `")][0]
    assert "**undecided** (one run on each side)" in row and row.count("no interval") == 0
    assert row.endswith("| n/a | n/a |")


def test_learner_block_comes_from_the_pipelines_report_once_it_exists(tmp_path: Path) -> None:
    """Until `make learner` has written docs/learner_report.json the block is the 2026-12-24
    snapshot's, which says it predates the answer; once the report exists it is the report's."""
    mod = _script()
    (tmp_path / "docs" / "snapshots").mkdir(parents=True)
    assert mod.default_report(tmp_path, "learner") == "docs/learner_report.json"  # neither
    (tmp_path / "docs" / "snapshots" / "learner_report.json").write_text(json.dumps({}))
    readme = tmp_path / "README.md"
    readme.write_text(f"{mod.LEARNER_BEGIN}\n{mod.LEARNER_END}\n")
    assert mod.main(["--readme", str(readme), "--block", "learner"]) == 0
    assert "snapshots/learner_report.json`](docs/snapshots/learner_report.json) was computed " \
        "before the answer existed" in readme.read_text()
    (tmp_path / "docs" / "learner_report.json").write_text(json.dumps({"answer": []}))
    assert mod.default_report(tmp_path, "learner") == "docs/learner_report.json"
    assert mod.main(["--readme", str(readme), "--block", "learner", "--check"]) == 1
    assert mod.main(["--readme", str(readme), "--block", "learner"]) == 0
    assert "No study of this report evaluated a classical resolver" in readme.read_text()


def test_learner_table_prints_each_answer_word_as_the_answer_block_does() -> None:
    """The replication's items all answer "more"; the other words are set here, and each
    must be the word of the README's answer block (aamrepro.presentation.answer)."""
    from aamrepro.presentation import answer as text

    mod = _script()
    report = json.loads((ROOT / "docs" / "replication_report.json").read_text())
    item = next(it for w in report["answer"] for it in w["items"]
                if it["policy"] == "dqn" and it["seeds"] >= 2)
    for answer in (mod.ans.FEWER, mod.ans.MORE, mod.ans.MIXED):
        row = next(ln for ln in mod.learner_block(
            {"answer": [{"world": "v2", "items": [{**item, "answer": answer}]}]}).splitlines()
            if ln.startswith("| `"))
        word = text._ANSWER_TEXT[answer].split("**")[1]
        assert f"| **{word}**: " in row, (answer, row)
    failed = {**item, "answer": "no interval", "main": {**item["main"], "why": "a seed failed"}}
    row = mod.learner_block({"answer": [{"world": "v2", "items": [failed]}]})
    assert "**undecided** (a seed failed)" in row and "P(better)" not in row


def test_learner_block_errors_name_its_stage_and_flag(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    mod = _script()
    readme = tmp_path / "README.md"
    readme.write_text(f"{mod.LEARNER_BEGIN}\nold\n{mod.LEARNER_END}\n")
    with pytest.raises(SystemExit, match=r"no report JSON at .*learner_report.json \(run `dvc "
                       r"repro learner_report`\)"):
        mod.main(["--readme", str(readme), "--block", "learner"])
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "learner_report.json").write_text(json.dumps({"answer": []}))
    assert mod.main(["--readme", str(readme), "--block", "learner", "--check"]) == 1
    assert "learner block is not" in capsys.readouterr().err
    assert mod.main(["--readme", str(readme), "--block", "learner"]) == 0
    assert "python scripts/readme_answer.py --block learner" in _check_hint(mod, readme, capsys)


def _check_hint(mod, readme: Path, capsys) -> str:  # noqa: ANN001
    """The --check message after the block went stale: it names the command that mends it."""
    readme.write_text(readme.read_text().replace("No study", "A study"))
    assert mod.main(["--readme", str(readme), "--block", "learner", "--check"]) == 1
    return capsys.readouterr().err
