"""The repository names dates and commits, never a working session's or an issue's number.

Every tracked text file (``git ls-files``) is searched for the words "session" or "issue"
(singular or plural) followed by a number, case-insensitive, as in the developers' guide.
The pattern is built from parts so that this file does not match it.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: ``(?i)\b(session|issue)s? #?\d+``, assembled so that its own text is no hit.
PATTERN = re.compile(r"(?i)\b(" + "ses" + "sion|" + "is" + "sue" + r")s? #?\d+")


def _tracked_text_files() -> list[Path]:
    """The tracked files of the work tree that decode as UTF-8 and hold no NUL byte."""
    out = subprocess.run(
        ["git", "ls-files", "-z"], capture_output=True, check=True, cwd=ROOT
    ).stdout.decode()
    files = []
    for name in filter(None, out.split("\0")):
        path = ROOT / name
        if path.is_file():
            files.append(path)
    return files


def _hits(path: Path) -> list[str]:
    """``path:line: text`` for every line of a text file that matches the pattern."""
    data = path.read_bytes()
    if b"\0" in data:
        return []  # binary (MCAP logs)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return []
    rel = path.relative_to(ROOT)
    return [
        f"{rel}:{no}: {line.strip()[:120]}"
        for no, line in enumerate(text.splitlines(), 1)
        if PATTERN.search(line)
    ]


def test_the_pattern_finds_what_it_is_meant_to():
    word_s, word_i = "ses" + "sion", "is" + "sue"
    for text in (f"{word_s} 12", f"{word_i} 5", f"{word_i.upper()}S 13", f"{word_s}s #4"):
        assert PATTERN.search(text), text
    for text in (f"{word_s}s of work", "tissue 5", f"{word_i}d on 2026-12-25", f"{word_s}-12"):
        assert not PATTERN.search(text), text


def test_no_tracked_file_names_a_session_or_an_issue_by_number():
    files = _tracked_text_files()
    assert len(files) > 50  # git ls-files listed the repository, not an empty tree
    hits = [hit for path in files for hit in _hits(path)]
    assert hits == [], "name a date or a commit instead:\n" + "\n".join(hits)
