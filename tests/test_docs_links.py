"""Nothing stale in the documents a reader opens: every relative link and every repository path
named in README.md, CHANGELOG.md and docs/*.md exists in git or is a declared output of the
DVC pipeline (dvc.yaml's ``outs``, ``foreach`` expanded over params.yaml's studies), so it
holds in a fresh clone and after ``dvc repro``; every ``#anchor`` into a Markdown file exists.
The README's five lines of Python run."""

from __future__ import annotations

import re
import subprocess
from functools import cache
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted(["README.md", "CHANGELOG.md",
               *(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md"))])
#: top-level folders whose paths, named in backticks, must exist
TRACKED_ROOTS = ("aamrepro/", "docs/", "tests/", "notebooks/", "scripts/", "examples/",
                 "benchmarks/", "figures/", "data/", "policies/")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
CODE = re.compile(r"`([^`\s]+)`")
PLACEHOLDER = re.compile(r"[<>*{}$?\[\]]|\.\.\.|…")


@cache
def _git_files() -> frozenset[str]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.split()
    return frozenset(out)


#: The keyed run store (aamrepro.orchestration.layout.RUNS_DIR): a git-ignored cache that the
#: train@<study> stages fill and no stage declares (issue 31).
RUN_STORE = "data/runs"


@cache
def _dvc_outs() -> frozenset[str]:
    """Every declared output path of dvc.yaml (foreach stages expanded over the block of
    params.yaml they name: the studies, or the published studies)."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    params = yaml.safe_load((ROOT / "params.yaml").read_text()) or {}
    outs: set[str] = set()
    for stage in stages.values():
        body = stage.get("do", stage)
        block = params.get(str(stage.get("foreach", ""))[2:-1]) or {}
        keys = sorted(block) if "foreach" in stage else [None]
        for entry in [*body.get("outs", []), *body.get("metrics", []), *body.get("plots", [])]:
            path = next(iter(entry)) if isinstance(entry, dict) else entry
            for key in keys:
                outs.add(path.replace("${key}", key).replace("${item}", key) if key else path)
    return frozenset(outs)


def _exists(rel: str) -> bool:
    """In git (a file, or a folder holding tracked files), or a declared DVC output, inside a
    declared output folder, or a folder that holds one."""
    rel = rel.rstrip("/")
    if rel in _git_files() or any(f.startswith(rel + "/") for f in _git_files()):
        return True
    if rel == RUN_STORE or rel.startswith(RUN_STORE + "/"):
        return True  # the keyed run store: written by train@<study>, no stage's output
    return any(rel == out or rel.startswith(out.rstrip("/") + "/") or out.startswith(rel + "/")
               for out in _dvc_outs())


def _anchors(md: Path) -> set[str]:
    text = md.read_text()
    ids = set(re.findall(r'<a id="([^"]+)"', text))
    for heading in re.findall(r"(?m)^#+ (.+)$", text):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        ids.add(slug)
    return ids


def _references(doc: str) -> list[tuple[str, str]]:
    """(kind, reference) pairs: Markdown link targets, and repository paths in backticks."""
    text = (ROOT / doc).read_text()
    fenced = re.sub(r"(?ms)^```.*?^```", "", text)  # commands in code blocks are not paths
    refs = [("link", m) for m in LINK.findall(text)]
    refs += [("path", m) for m in CODE.findall(fenced) if m.startswith(TRACKED_ROOTS)]
    return refs


@pytest.mark.parametrize("doc", DOCS)
def test_every_relative_link_and_path_exists(doc: str) -> None:
    base = (ROOT / doc).parent
    bad = []
    for kind, ref in _references(doc):
        if re.match(r"^[a-z]+:", ref) or PLACEHOLDER.search(ref):
            continue  # URLs, and patterns such as data/runs/<key>/
        target, _, anchor = ref.partition("#")
        if kind == "link":
            if not target:  # an anchor in the same file
                if anchor and anchor not in _anchors(ROOT / doc):
                    bad.append(ref)
                continue
            rel = (base / target).resolve().relative_to(ROOT.resolve()).as_posix()
        else:
            rel = target.rstrip(",.;:")
        if not _exists(rel):
            bad.append(ref)
        elif anchor and rel.endswith(".md") and anchor not in _anchors(ROOT / rel):
            bad.append(ref)
    assert not bad, f"{doc} names paths that neither git nor dvc.yaml provides: {bad}"


def test_readme_is_short_and_cites_the_paper() -> None:
    text = (ROOT / "README.md").read_text()
    assert len(text) < 16_000, len(text)
    assert "Conflict Resolution under Degraded Surveillance in Air Corridors" in text
    assert "Kent State University" in text
    assert "SPEC" not in text  # the contract outside the repository is never cited


def test_readme_five_lines_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The README's policy snippet, with untrained policy files at the documented path."""
    import torch

    from aamrepro.config import Config
    from aamrepro.learn.dqn import QNetwork, save_policy
    from aamrepro.sim.core import EVTOL, UAV, Simulator

    text = (ROOT / "README.md").read_text()
    block = next(b for b in re.findall(r"(?ms)^```python\n(.*?)^```", text) if "load_policy" in b)
    assert len(block.strip().splitlines()) == 5, block
    cfg = Config()
    sim = Simulator(cfg.env)
    folder = tmp_path / "policies" / "primary" / "seed42"
    folder.mkdir(parents=True)
    for k, name in ((UAV, "uav"), (EVTOL, "evtol")):
        save_policy(folder / f"policy_{name}.pt",
                    QNetwork(sim.obs_scale(k), generator=torch.Generator().manual_seed(k)),
                    kind=name, config=cfg.to_dict(), seed=0, episodes=0)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block, "README.md", "exec"), scope)  # noqa: S102 - the documented snippet
    assert scope["env"].agents == []  # flew to the end of the episode


#: "model §N" (also "§N-M", "§N, M") and "issue N" as the code, tests and docs cite them
_MODEL_REF = re.compile(r"\bmodel §(\d+)(?:\s*[-–]\s*(\d+))?")
_ISSUE_REF = re.compile(r"\bissues? (\d+)\b")
#: "issue N item M", "issue N items M, K and L", "[issue N](history.md#issue-N) item M"
_ITEM_REF = re.compile(r"\bissues?\s+(\d+)(?:\]\([^)]*\))?,?\s+items?\s+"
                       r"(\d+(?:(?:,\s*|\s+and\s+)\d+)*)", re.IGNORECASE)


def _citing_files() -> list[tuple[str, str]]:
    """(path, text) of every tracked file that may cite "model §N" or "issue N" (all but
    docs/history.md, where the issues are)."""
    return [(rel, (ROOT / rel).read_text(errors="replace")) for rel in sorted(_git_files())
            if rel.endswith((".py", ".md", ".yaml", ".sh", ".toml", ".cff"))
            and not rel.startswith("docs/history.md")]


def test_model_and_issue_references_resolve() -> None:
    """Every "model §N" in the repository names a section of docs/model.md (anchor #N), and
    every "issue N" an entry of docs/history.md (anchor #issue-N): the references the code
    cites lead to the repository's own documents (issue 21 item 3; docs/architecture.md
    "References")."""
    sections = _anchors(ROOT / "docs" / "model.md")
    issues = _anchors(ROOT / "docs" / "history.md")
    bad: list[str] = []
    n_model = n_issue = n_item = 0
    for rel, text in _citing_files():
        for m in _MODEL_REF.finditer(text):
            for n in filter(None, m.groups()):
                n_model += 1
                if n not in sections:
                    bad.append(f"{rel}: model §{n}")
        for m in _ISSUE_REF.finditer(text):
            n_issue += 1
            if f"issue-{m.group(1)}" not in issues:
                bad.append(f"{rel}: issue {m.group(1)}")
        for m in _ITEM_REF.finditer(text):  # an item: its line in the issue's entry
            for item in re.findall(r"\d+", m.group(2)):
                n_item += 1
                if f"issue-{m.group(1)}-item-{item}" not in issues:
                    bad.append(f"{rel}: issue {m.group(1)} item {item}")
    # the rewrite happened and the patterns still match
    assert n_model > 100 and n_issue > 20 and n_item > 40
    assert not bad, bad[:20]


def test_every_cited_item_is_in_the_history_index() -> None:
    """Every "issue N item M" cited outside docs/history.md has its line in the index at the
    top of docs/history.md ("Every item the code and docs cite"), linked to the item, and the
    index lists no item that is not in its issue's entry."""
    history = (ROOT / "docs" / "history.md").read_text()
    top, _, entries = history.partition('<a id="issue-1"></a>')
    listed = set(re.findall(r"\| \[issue (\d+) item (\d+)\]\(#issue-\1-item-\2\) \|", top))
    missing: set[tuple[str, str]] = set()
    for _, text in _citing_files():
        for m in _ITEM_REF.finditer(text):
            missing |= {(m.group(1), i) for i in re.findall(r"\d+", m.group(2))} - listed
    assert not missing, sorted(missing)[:20]
    in_entries = set(re.findall(r'<a id="issue-(\d+)-item-(\d+)"></a>', entries))
    assert listed and listed == in_entries, sorted(listed ^ in_entries)[:20]
