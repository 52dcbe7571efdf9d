"""``docs/`` cannot drift from the code: the tables of ``docs/formats.md`` are made from the formats
home, and every reference to ``docs/`` in the code names a file and a section that exist.

The blocks between ``<!-- generated: NAME -->`` and ``<!-- end -->`` are what :func:`blocks` makes;
after a format changes on purpose, ``python tests/test_docs.py --write`` writes them again.
"""

from __future__ import annotations

import inspect
import re
import sys
from dataclasses import fields
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
FORMATS_DOC = DOCS / "formats.md"
BLOCK = re.compile(r"(<!-- generated: (?P<name>[a-z-]+) -->\n)(?P<body>.*?)(<!-- end -->)", re.S)


def _attributes(cls) -> dict[str, tuple[str, str]]:
    """``name: (type, description)`` from a numpydoc ``Attributes`` section."""
    # cleandoc: Python 3.13 strips a docstring's indentation when compiling it, 3.11 and 3.12 not
    text = inspect.cleandoc(cls.__doc__ or "").split("Attributes\n----------\n", 1)[1]
    out, name = {}, None
    for line in text.splitlines():
        entry = re.match(r"^(\w+) : (.+)$", line)
        if entry:
            name = entry[1]
            out[name] = (entry[2], "")
        elif name and line.startswith("    "):
            kind, words = out[name]
            out[name] = (kind, f"{words} {line.strip()}".strip())
        elif line.strip():
            name = None
    return out


def _record_table(cls, leading: tuple[tuple[str, str, str], ...] = ()) -> str:
    described = _attributes(cls)
    rows = ["| key | type | meaning |", "|---|---|---|"]
    rows += [f"| `{key}` | {kind} | {words} |" for key, kind, words in leading]
    for f in fields(cls):
        kind, words = described[f.name]
        kind = kind.replace("tuple of", "list of")
        rows.append(f"| `{f.metadata.get('key', f.name)}` | {kind} | {words.replace('``', '`')} |")
    return "\n".join(rows) + "\n"


def blocks() -> dict[str, str]:
    """The generated blocks of docs/formats.md, by name."""
    from experiment.formats import (
        COLUMN_DESCRIPTIONS,
        REQUIRED_COLUMNS,
        SCHEDULE_COLUMNS,
        SESSION_COLUMNS,
        SIDECAR_FORMAT,
        SIDECAR_VERSION,
        SessionSidecar,
        Sitting,
        WalkerSetFacts,
    )

    rows = ["| column | required | meaning | units |", "|---|---|---|---|"]
    for column in SESSION_COLUMNS:
        entry = COLUMN_DESCRIPTIONS[column]
        words = entry["Description"].replace("|", "\\|")
        if "Levels" in entry:
            words += " (" + "; ".join(f"`{k}`: {v}" for k, v in entry["Levels"].items()) + ")"
        required = "yes" if column in REQUIRED_COLUMNS else ""
        rows.append(f"| `{column}` | {required} | {words} | {entry.get('Units', '')} |")
    return {
        "session-columns": "\n".join(rows) + "\n",
        "schedule-header": f"```\n{','.join(SCHEDULE_COLUMNS)}\n```\n",
        "sidecar-keys": _record_table(SessionSidecar, (
            ("format", "str", f"`\"{SIDECAR_FORMAT}\"`"),
            ("version", "int", f"{SIDECAR_VERSION} (this software reads 1 to {SIDECAR_VERSION})"))),
        "sitting-keys": _record_table(Sitting),
        "walker-set-keys": _record_table(WalkerSetFacts),
    }


def written(text: str) -> dict[str, str]:
    return {m["name"]: m["body"] for m in BLOCK.finditer(text)}


def test_the_generated_blocks_are_current():
    """If this fails after a change of format, run ``python tests/test_docs.py --write``."""
    assert written(FORMATS_DOC.read_text(encoding="utf-8")) == blocks()


REFERENCE = re.compile(r"docs/(?P<file>[a-z]+)\.md(?:``)?(?:,| section| \()? \"(?P<section>[^\"]+)\"")


def _sources():
    for package in ("stimuli", "experiment", "analysis", "scripts", "tests"):
        yield from (ROOT / package).rglob("*.py")
    yield ROOT / "README.md"


def test_every_reference_to_docs_exists():
    headings = {path.stem: {line.lstrip("#").strip() for line in path.read_text(encoding="utf-8")
                            .splitlines() if line.startswith("#")}
                for path in DOCS.glob("*.md")}
    missing, n = [], 0
    for path in _sources():
        text = path.read_text(encoding="utf-8")
        for file in re.findall(r"docs/([a-z]+)\.md", text):
            if file not in headings:
                missing.append(f"{path.relative_to(ROOT)}: docs/{file}.md")
        for ref in REFERENCE.finditer(re.sub(r"\s+", " ", text)):
            n += 1
            if ref["section"] not in headings.get(ref["file"], ()):
                missing.append(f"{path.relative_to(ROOT)}: docs/{ref['file']}.md \"{ref['section']}\"")
    assert missing == [] and n > 5


def test_no_reference_to_documents_outside_the_repository():
    """The first version's comments pointed at CONTRACTS.md and SPEC sections that the repository
    does not hold; the contract text is in docs/ now."""
    offenders = [str(p.relative_to(ROOT)) for p in _sources() if p.suffix == ".py" and
                 p.name != "test_docs.py" and re.search(r"CONTRACTS|SPEC section",
                                                         p.read_text(encoding="utf-8"))]
    assert offenders == []


def test_the_readme_reference_points_at_docs():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    reference = readme[readme.index("## Reference"):]
    assert "docs/formats.md" in reference


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/test_docs.py --write   (rewrites the generated blocks of "
                 "docs/formats.md)")
    sys.path.insert(0, str(ROOT))
    made = blocks()
    text = BLOCK.sub(lambda m: m[1] + made[m["name"]] + m[4], FORMATS_DOC.read_text(encoding="utf-8"))
    FORMATS_DOC.write_text(text, encoding="utf-8")
    print(f"wrote {FORMATS_DOC}: {', '.join(made)}")
