"""Tracked files (and new ones not yet added) describe the project as it is: no tracker numbers,
no development sessions, no paths outside the repository.

A clone carries its own specs (docs/), so nothing may point at notes that live elsewhere. The one
place allowed to know about a sibling ``shared/`` folder is the robot-model lookup
(``runlab.robot.menagerie_root``), with the Makefile and .ci/run that set up the same fallback.
Dated experiment notes under docs/experiments/ may tell history, but under the same rules.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
THIS = Path(__file__).resolve().relative_to(REPO).as_posix()

# Files that may name the sibling shared/ folder: the one menagerie lookup and the setup scripts.
SHARED_ALLOWED = {"runlab/robot.py", "Makefile", ".ci/run"}

# Code that uses the word "session" for something else: onnxruntime sessions, pytest scopes.
_CODE_SESSION = re.compile(r"""scope\s*=\s*["']session["']|\bsession(?:\s*=|\.\w)""")

RULES: list[tuple[str, re.Pattern[str]]] = [
    ("issue number", re.compile(r"\bissues?\s*#?\d+", re.IGNORECASE)),
    ("pull request number", re.compile(r"\b(?:PR|pull request)\s*#?\d+", re.IGNORECASE)),
    # "#23" in prose: a hash after a space, bracket or line start, then 1-4 digits ending the word
    # (hex colours like #1f77b4 go on with letters; "# 1" comment numbering has a space).
    ("tracker reference", re.compile(r"(?:^|(?<=[\s(\[,;]))#\d{1,4}\b(?![.\-]\d)")),
    ("development session", re.compile(r"\bsessions?(?:'s?)?\b", re.IGNORECASE)),
    ("notes outside the repository", re.compile(r"shared/docs")),
    ("absolute path outside the repository", re.compile(r"(?<![\w.~-])/work/")),
]
SHARED_RULES: list[tuple[str, re.Pattern[str]]] = [
    ("sibling shared/ folder", re.compile(r"\.\./shared\b")),
    ("sibling shared/ folder", re.compile(r"""["']shared["']\s*/""")),
]


def _tracked_files() -> list[str]:
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=REPO,
            capture_output=True,
            check=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        pytest.skip(f"not a git checkout ({exc})")
    return sorted({f for f in out.split("\0") if f and f != THIS})


def _findings(path: str, text: str) -> list[str]:
    rules = RULES + ([] if path in SHARED_ALLOWED else SHARED_RULES)
    found = []
    for number, line in enumerate(text.splitlines(), 1):
        for name, pattern in rules:
            for match in pattern.finditer(line):
                if name == "development session" and _is_code_session(line, match):
                    continue
                found.append(f"{path}:{number}: {name}: {line.strip()[:120]}")
                break
    return found


def _is_code_session(line: str, match: re.Match[str]) -> bool:
    """The word is part of code (an onnxruntime session, a pytest scope), not prose."""
    start, end = match.span()
    return any(m.start() <= start and end <= m.end() for m in _CODE_SESSION.finditer(line))


def test_tracked_files_carry_no_history_or_outside_paths():
    findings = []
    for path in _tracked_files():
        file = REPO / path
        if not file.is_file():  # deleted in the working tree, not yet in the index
            continue
        try:
            text = file.read_text(encoding="utf-8")
        except UnicodeDecodeError:  # binary (images)
            continue
        findings += _findings(path, text)
    assert not findings, "history or outside paths in tracked files:\n" + "\n".join(findings)


@pytest.mark.parametrize(
    "line",
    [
        "fixed in issue 5",
        "see Issues #12 and #13",
        "(#23) merged",
        "measured in an earlier session",
        "the sessions' default run",
        "notes in ../shared/docs/DESIGN.md",
        "python /work/probes/diag.py",
        'root = REPO.parent / "shared" / "menagerie"',
        "see PR 7",
    ],
)
def test_rules_catch_history(line):
    assert _findings("runlab/x.py", line)


@pytest.mark.parametrize(
    "line",
    [
        'color = "#1f77b4"',
        "# 1. first step",
        '@pytest.fixture(scope="session")',
        "session = ort.InferenceSession(str(path))",
        "got = session.run(None, feed)[0]",
        "opts = ort.SessionOptions()",
        "the ## 2 heading",
        "data/runs/work/x",
        "issues with the IK",
    ],
)
def test_rules_leave_ordinary_text_alone(line):
    assert not _findings("runlab/x.py", line)


def test_shared_folder_is_allowed_in_the_model_lookup_only():
    line = 'sibling = Path(__file__).resolve().parents[2] / "shared" / "menagerie"'
    assert not _findings("runlab/robot.py", line)
    assert _findings("workflow.py", line)
