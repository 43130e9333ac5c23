"""The docs/ folder: generated sections up to date, links that resolve, nothing cited from
outside the repository, every verdict the oracles can give described."""

from __future__ import annotations

import ast
import importlib.util
import re
import subprocess
from pathlib import Path

import pytest
from support import REPO_ROOT

DOCS = REPO_ROOT / "docs"


def _generator():
    spec = importlib.util.spec_from_file_location(
        "gen_reference_docs", REPO_ROOT / "scripts" / "gen_reference_docs.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _tracked_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO_ROOT, capture_output=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: no list of tracked files")
    return [REPO_ROOT / p for p in out.decode().split("\0") if p]


def _text(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError):
        return None  # binary, or deleted but not yet committed


def test_generated_sections_match_the_schema_tables() -> None:
    gen = _generator()
    stale = gen.stale_pages()
    assert not stale, f"out of date (run `make docs`): {', '.join(stale)}"


def test_the_generator_rewrites_a_stale_section(tmp_path: Path) -> None:
    gen = _generator()
    page = "docs/reference/faults.md"
    text = (REPO_ROOT / page).read_text(encoding="utf-8")
    broken = text.replace("[`sonar_off`](#sonar_off)", "[`sonar_offf`](#sonar_offf)", 1)
    assert broken != text
    assert gen.render(broken, gen.PAGES[page], page) == text
    with pytest.raises(ValueError, match="fault-kinds"):
        gen.render(re.sub(r"<!-- END GENERATED: fault-kinds -->", "", text), gen.PAGES[page],
                   page)


# The patterns are built from pieces so that this file does not match them itself.
_OUTSIDE = re.compile("|".join((
    r"\bDESI" + r"GN(?:\.md| [0-9])",   # the design document the project started from
    r"\b[Ii]ssue [0-9]", r"\bissues? #[0-9]",   # tracker numbers
    r"/wo" + r"rk/",                    # a path on the machine the bench was written on
    r"\.\./sha" + r"red",
    r"design " + r"card",
)))


def test_nothing_in_the_repository_cites_documents_outside_it() -> None:
    hits = []
    for path in _tracked_files():
        text = _text(path)
        if text is None:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if _OUTSIDE.search(line):
                hits.append(f"{path.relative_to(REPO_ROOT)}:{n}: {line.strip()[:100]}")
    assert not hits, "references outside the repository:\n" + "\n".join(hits)


def _slug(heading: str) -> str:
    """The anchor GitHub and GitLab give a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(md: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", md.read_text(encoding="utf-8"), flags=re.S)
    return {_slug(m.group(1)) for m in re.finditer(r"^#+ (.+)$", text, re.M)}


def _markdown_files() -> list[Path]:
    return [p for p in _tracked_files() if p.suffix == ".md" and p.exists()] + [
        p for p in DOCS.rglob("*.md")]


_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
_DOC_REF = re.compile(r"\bdocs/[\w/.-]+\.md(?:#[\w-]+)?")


def _check_target(base: Path, target: str, where: str, problems: list[str],
                  page: Path | None = None) -> None:
    """`target` (a path relative to `base`, maybe with an #anchor; only an anchor: within
    `page`) names an existing file and heading; else a line in `problems`."""
    if re.match(r"[a-z]+:", target):
        return  # a URL
    path_part, _, anchor = target.partition("#")
    path = (base / path_part).resolve() if path_part else page
    if path is None or not path.exists():
        problems.append(f"{where}: {target}: no such file")
        return
    if anchor and path.suffix == ".md" and anchor not in _anchors(path):
        problems.append(f"{where}: {target}: no heading with that anchor")


def test_every_markdown_link_resolves() -> None:
    problems: list[str] = []
    for md in sorted(set(_markdown_files())):
        text = re.sub(r"```.*?```", "", md.read_text(encoding="utf-8"), flags=re.S)
        for m in _LINK.finditer(text):
            _check_target(md.parent, m.group(1), str(md.relative_to(REPO_ROOT)), problems,
                          page=md)
    assert not problems, "\n".join(problems)


def test_every_docs_path_named_in_the_code_exists() -> None:
    problems: list[str] = []
    for path in _tracked_files():
        text = _text(path)
        if text is None:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            for ref in _DOC_REF.findall(line):
                if path.suffix == ".md" and f"]({ref}" in line:
                    continue  # a relative link, checked above
                _check_target(REPO_ROOT, ref, f"{path.relative_to(REPO_ROOT)}:{n}", problems)
    assert not problems, "\n".join(problems)


def _verdict_words() -> set[str]:
    """Verdict names and the upper-case codes their details carry, from the oracles'
    string literals (docstrings and the expressions inside f-strings left out)."""
    from hilbench.protocol.can_codec import WheelchairCan

    messages = set(WheelchairCan().message_names) | {"ERROR"}  # CAN keys, not verdicts
    words: set[str] = set()
    for rel in ("src/hilbench/oracles.py", "src/hilbench/faults/oracles.py",
                "src/hilbench/runner.py"):
        source = (REPO_ROOT / rel).read_text(encoding="utf-8")
        words |= set(re.findall(r'Verdict\("(\w+)"', source))
        tree = ast.parse(source)
        docstrings = {id(node.body[0].value) for node in ast.walk(tree)
                      if isinstance(node, ast.Module | ast.FunctionDef | ast.ClassDef)
                      and ast.get_docstring(node) is not None}
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and \
                    id(node) not in docstrings:
                words |= set(re.findall(r"\b[A-Z]{2,}(?:_[A-Z]+)+\b|\b[A-Z]{5,}\b",
                                        node.value)) - messages
    return words


def test_every_verdict_is_described_in_the_design() -> None:
    design = (DOCS / "design.md").read_text(encoding="utf-8")
    words = _verdict_words()
    assert {"collision", "DUT_EXITED", "TIMING_DEGRADED", "PHYSICALLY_UNAVOIDABLE"} <= words
    missing = sorted(w for w in words if f"`{w}`" not in design)
    assert not missing, f"docs/design.md does not describe: {', '.join(missing)}"


def test_every_bus_key_is_in_the_key_schema() -> None:
    from hilbench import bus
    from hilbench.board.follow import SONAR_BOARD
    from hilbench.faults.oracles import FAULT_EVENT
    from hilbench.nodes.serial_proxy import SONAR_REAL

    schema = (DOCS / "contracts" / "zenoh-keys.md").read_text(encoding="utf-8")
    suffixes = {v for k, v in vars(bus).items() if k.isupper() and isinstance(v, str)
                and k != "KEY_ROOT"} | {FAULT_EVENT, SONAR_REAL, SONAR_BOARD,
                                                     "plant/parameter"}
    documented = {s.replace("{name}", "<MESSAGE>") for s in suffixes}
    missing = sorted(s for s in documented if f"| `{s}` |" not in schema)
    assert not missing, f"docs/contracts/zenoh-keys.md has no row for: {', '.join(missing)}"
