"""The product speaks to users, not about its development: the package source, the help of every
command and subcommand, README.md, examples/ and docs/ name no issue numbers, no sessions, helpers
or branches, and no file that does not ship (studies/ keeps the record of how results were made
and is not scanned)."""
import argparse
import glob
import os
import re

import pytest

from jaxflock.cli import build_parser

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: (name, pattern): development-process words and references to files that do not ship
PATTERNS = [
    ("issue number", re.compile(r"\bissues?\s+#?\d+|\bissues?\s+\d+\s*-\s*\d+", re.I)),
    ("#number", re.compile(r"(?<![\w&#])#\d+\b")),
    ("session", re.compile(r"\bsessions?\b", re.I)),
    ("helper", re.compile(r"\bhelpers?\b", re.I)),
    ("branch", re.compile(r"\bbranch(es)?\b", re.I)),
    ("unshipped file", re.compile(r"CONTRACT\.md|PAPER-NOTES|STYLE\.md|ARCHITECTURE\.md|"
                                  r"\.\./shared|/work/shared")),
]


def hits(text: str, where: str) -> list[str]:
    out = []
    for i, line in enumerate(text.splitlines(), 1):
        for name, pat in PATTERNS:
            m = pat.search(line)
            if m:
                out.append(f"{where}:{i}: {name}: {line.strip()[:120]}")
    return out


def _files():
    files = glob.glob(os.path.join(ROOT, "jaxflock", "**", "*.py"), recursive=True)
    files += glob.glob(os.path.join(ROOT, "docs", "**", "*.md"), recursive=True)
    files += glob.glob(os.path.join(ROOT, "examples", "*.py"))
    files += glob.glob(os.path.join(ROOT, "examples", "*.ipynb"))
    files += glob.glob(os.path.join(ROOT, "examples", "*.md"))
    files += [os.path.join(ROOT, "README.md")]
    return sorted(files)


def _parsers(parser: argparse.ArgumentParser, name: str = "jaxflock"):
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, p in action.choices.items():
                yield from _parsers(p, f"{name} {sub}")


def test_the_patterns_catch_what_they_should():
    bad = ["see issue 14", "(issues 12-13)", "fixed in #12", "this session", "a helper",
           "Branch `issue-12`", "CONTRACT.md's fields", "../shared/PAPER-NOTES.md"]
    for line in bad:
        assert hits(line, "x"), line
    for line in ["colour #ff0000", "HTML &#8212;", "the cond's two arms", "docs/architecture.md",
                 "## 7. Results"]:
        assert not hits(line, "x"), line


def test_the_shipped_files_have_no_process_words():
    found = []
    for f in _files():
        with open(f, encoding="utf-8") as fh:
            found += hits(fh.read(), os.path.relpath(f, ROOT))
    assert not found, "\n".join(found)


def test_no_command_help_has_process_words():
    found = []
    for name, p in _parsers(build_parser()):
        found += hits(p.format_help(), name + " --help")
    assert not found, "\n".join(found)


@pytest.mark.parametrize("sub", ["analyse", "fit", "policy"])
def test_subcommands_are_walked(sub):
    names = [n for n, _ in _parsers(build_parser())]
    assert any(n.startswith(f"jaxflock {sub} ") for n in names), names


def test_relative_links_in_readme_and_docs_resolve():
    """Every relative Markdown link of README.md and docs/ names a file or folder that exists
    (docs/records/ moved to studies/ and package data: no link may point at the old place)."""
    broken = []
    for f in [os.path.join(ROOT, "README.md")] + glob.glob(os.path.join(ROOT, "docs", "*.md")):
        with open(f, encoding="utf-8") as fh:
            text = fh.read()
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if re.match(r"[a-z]+://", target):
                continue
            if not os.path.exists(os.path.join(os.path.dirname(f), target)):
                broken.append(f"{os.path.relpath(f, ROOT)}: {target}")
    assert not broken, "\n".join(broken)
