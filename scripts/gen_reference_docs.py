"""Write the generated sections of docs/ from the loaders' schema tables and the DBC.

    python scripts/gen_reference_docs.py           # rewrite them (`make docs`)
    python scripts/gen_reference_docs.py --check   # exit 1 naming every page that is stale

A page holds hand-written prose and generated sections between two markers:

    <!-- BEGIN GENERATED: NAME (scripts/gen_reference_docs.py; edit the source, then make docs) -->
    ...
    <!-- END GENERATED: NAME -->

Only the text between the markers is replaced. The sources are the tables the loaders
validate with (`hilbench.scenario.SCHEMA`, `hilbench.faults.spec.FAULT_FIELDS`, `KINDS` and
`kinds_table()`, `hilbench.campaign.spec.SCHEMA`), the driver model registry, the built-in
scenarios and the CAN contract's DBC, so the reference pages cannot drift from the code.
tests/test_docs.py fails when a committed page differs from what this script writes.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT / "src"))  # this checkout's package, not an installed one

from hilbench.schema import Field, default_text  # noqa: E402

BEGIN = ("<!-- BEGIN GENERATED: {name} (scripts/gen_reference_docs.py; edit the source, "
         "then make docs) -->")
END = "<!-- END GENERATED: {name} -->"
_REGION = re.compile(r"<!-- BEGIN GENERATED: (?P<name>[\w-]+) .*?-->\n(?P<body>.*?)"
                     r"<!-- END GENERATED: (?P=name) -->", re.S)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def field_table(fields: Sequence[Field]) -> str:
    """One schema table: key, type, default, meaning."""
    return table(("key", "type", "default", "meaning"),
                 ((f"`{f.key}`", f.type, default_text(f.default), f.meaning) for f in fields))


# ------------------------------------------------------------------------------ scenarios

def _scenario_heading(name: str) -> str:
    if name == "":
        return "Top level"
    if name.startswith("world.obstacles[] ("):
        kind = name[name.index("(") + 1:-1]
        return f'`[[world.obstacles]]` with `type = "{kind}"`'
    if name.endswith("[]"):
        return f"`[[{name[:-2]}]]`"
    return f"`[{name}]`"


def scenario_tables() -> str:
    from hilbench.scenario import SCHEMA

    return "\n".join(f"### {_scenario_heading(name)}\n\n{field_table(fields)}"
                     for name, fields in SCHEMA.items())


def driver_models() -> str:
    from hilbench.drivers.factory import MODELS

    def summary(cls: type) -> str:
        text = (cls.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
        # A summary that introduces a list ("degraded three ways, in this order:").
        return text[:-1] + " (the drivers README lists them)." if text.endswith(":") else text

    return table(("`model`", "what it does"),
                 ((f"`{name}`", summary(cls)) for name, cls in MODELS.items()))


def builtin_scenarios() -> str:
    from hilbench.scenario import BUILTIN_DIR, builtin_scenarios, load_scenario

    rows = []
    for path in builtin_scenarios():
        s = load_scenario(path)
        rows.append((f"`{path.relative_to(BUILTIN_DIR).as_posix()}`", f"{s.duration:g} s",
                     s.description))
    return table(("file (under `src/hilbench/scenarios/`)", "duration", "description"), rows)


# ---------------------------------------------------------------------------------- faults

def fault_fields() -> str:
    from hilbench.faults.spec import FAULT_FIELDS

    return field_table(FAULT_FIELDS)


def fault_kinds() -> str:
    from hilbench.faults.spec import kinds_table

    return table(("kind", "channel", "targets", "PX4 type", "what happens"),
                 ((f"[`{r['kind']}`](#{r['kind']})", r["channel"], r["targets"], r["px4"],
                   r["doc"]) for r in kinds_table()))


def _expected(name: str) -> str:
    """What the fault's verdict expects, at the defaults and wherever a parameter's range
    end or default changes it."""
    from hilbench.faults.oracles import expected_behaviour
    from hilbench.faults.spec import KINDS, FaultSpecError, validate_spec

    kind = KINDS[name]
    target = kind.target_text().split(", ")[0].replace("sensor0..sensor11", "sensor0")

    def expect(**params: float) -> str:
        return expected_behaviour(validate_spec({"kind": name, "target": target, **params}))

    at_defaults = expect()
    text = f"Verdict at the default parameters: {at_defaults}"
    for p, v in kind.params.items():
        for value in () if v.choices else (v.lo, v.hi):
            try:
                other = expect(**{p: value})
            except FaultSpecError:  # a range end the other parameters' defaults rule out
                continue
            if other != at_defaults:
                text += f" With `{p} = {value:g}`: {other}"
    return text


def fault_parameters() -> str:
    from hilbench.faults.spec import KINDS

    out = []
    for name, kind in KINDS.items():
        out.append(f"### `{name}`\n\n{kind.doc[:1].upper()}{kind.doc[1:]}. Channel "
                   f"{kind.channel}; targets {kind.target_text()}; PX4 type {kind.px4}.\n\n"
                   f"{_expected(name)}\n")
        if kind.params:
            out.append(table(("parameter", "default", "range", "meaning"), (
                (f"`{p}`", default_text(v.default),
                 " / ".join(v.choices) if v.choices else v.range_text(), v.doc)
                for p, v in kind.params.items())))
        else:
            out.append("No parameters.\n")
    return "\n".join(out)


# ------------------------------------------------------------------------------- campaigns

def campaign_tables() -> str:
    from hilbench.campaign.spec import SCHEMA

    def heading(name: str) -> str:
        if name == "":
            return "Top level"
        if name == "a range":
            return "A range `{min = .., max = .., levels = ..}`"
        return f"`[[{name[:-2]}]]`" if name.endswith("[]") else f"`[{name}]`"

    return "\n".join(f"### {heading(name)}\n\n{field_table(fields)}"
                     for name, fields in SCHEMA.items())


# ------------------------------------------------------------------------------------ CAN

def _bytes_of(start: int, length: int) -> str:
    first, last = start // 8, (start + length - 1) // 8
    if length < 8:
        bits = (f"bit {start % 8}" if length == 1
                else f"bits {start % 8}-{(start + length - 1) % 8}")
        return f"{first}, {bits}"
    return str(first) if first == last else f"{first}-{last}"


def can_matrix() -> str:
    from hilbench.protocol.can_codec import WheelchairCan

    db = WheelchairCan().db
    out = [table(("ID", "message", "sender", "receivers", "DLC", "when (DBC comment)"), (
        (f"0x{m.frame_id:03X}", f"`{m.name}`", ", ".join(m.senders),
         ", ".join(sorted({r for s in m.signals for r in s.receivers})), str(m.length),
         m.comment or "") for m in db.messages))]
    for m in db.messages:
        out.append(f"### 0x{m.frame_id:03X} `{m.name}`\n")
        rows = []
        for s in m.signals:
            kind = f"{'int' if s.is_signed else 'uint'}{s.length}" if s.length > 1 else "bit"
            notes = s.comment or ""
            if s.choices:
                names = ", ".join(f"{int(k)} `{v}`" for k, v in s.choices.items())
                notes += ("" if not notes or notes.endswith(".") else ".") + \
                    f" DBC value names: {names}."
            rows.append((f"`{s.name}`", _bytes_of(s.start, s.length), kind, f"{s.scale:g}",
                         f"[{s.minimum:g}, {s.maximum:g}]", s.unit or "", notes.strip()))
        out.append(table(("signal", "byte(s)", "type", "scale", "range", "unit", "notes"),
                         rows))
    return "\n".join(out)


#: page -> {section name -> its writer}
PAGES: dict[str, dict[str, Callable[[], str]]] = {
    "docs/reference/scenarios.md": {"scenario-tables": scenario_tables,
                                    "driver-models": driver_models,
                                    "builtin-scenarios": builtin_scenarios},
    "docs/reference/faults.md": {"fault-fields": fault_fields, "fault-kinds": fault_kinds,
                                 "fault-parameters": fault_parameters},
    "docs/reference/campaigns.md": {"campaign-tables": campaign_tables},
    "docs/contracts/can.md": {"can-matrix": can_matrix},
}


def render(text: str, sections: dict[str, Callable[[], str]], page: str) -> str:
    """`text` with every generated section rewritten; ValueError if one is missing."""
    found = {m["name"] for m in _REGION.finditer(text)}
    missing = sorted(set(sections) - found)
    unknown = sorted(found - set(sections))
    if missing or unknown:
        raise ValueError(f"{page}: generated sections missing {missing or 'none'}, unknown "
                         f"{unknown or 'none'}; add the markers (see this script's docstring)")

    def fill(m: re.Match[str]) -> str:
        name = m["name"]
        return f"{BEGIN.format(name=name)}\n{sections[name]().rstrip()}\n{END.format(name=name)}"

    return _REGION.sub(fill, text)


def stale_pages(root: Path = REPO_ROOT) -> list[str]:
    """The pages whose generated sections differ from what this script writes."""
    return [page for page, sections in PAGES.items()
            if render((root / page).read_text(encoding="utf-8"), sections, page)
            != (root / page).read_text(encoding="utf-8")]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if a page is out of date")
    args = parser.parse_args(argv)
    if args.check:
        stale = stale_pages()
        for page in stale:
            print(f"{page}: generated sections are out of date; run `make docs`")
        return 1 if stale else 0
    for page, sections in PAGES.items():
        path = REPO_ROOT / page
        try:
            old = path.read_text(encoding="utf-8")
            new = render(old, sections, page)
        except (OSError, ValueError) as exc:
            print(f"{page}: {exc}", file=sys.stderr)
            return 2
        if new != old:
            path.write_text(new, encoding="utf-8")
            print(f"wrote {page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
