"""Make a release of cvib-book: check the version's records, then tag it.

A release is the annotated git tag ``vX.Y.Z`` on a commit whose records agree (CONTRIBUTING,
"Versions and releases"). Before tagging, this script checks that

- the version is ``MAJOR.MINOR.PATCH`` (Semantic Versioning) and the same in
  ``pyproject.toml``, ``cvib/__init__.py`` (``__version__``), ``CITATION.cff`` (``version``)
  and the built pages' footer (``extra_footer`` in ``_config.yml``);
- ``CHANGELOG.md`` has a section ``## [X.Y.Z] - YYYY-MM-DD`` with a valid date and at least
  one entry, nothing is left under ``## [Unreleased]``, and ``CITATION.cff``'s
  ``date-released`` is that date;
- the working tree is clean (no change to a tracked file, no untracked file) and the tag
  does not exist yet.

Then it makes the tag, its message the changelog's section, at ``HEAD``. It never pushes.
It reads the files as text and needs no installed package (Python 3.11's ``tomllib``).

Usage::

    python scripts/release.py --dry-run     # the checks, and the tag it would make
    python scripts/release.py               # the checks, then the tag
    python scripts/release.py --repo PATH   # another checkout (default: this one)

Exit status 0 when every check passes (and the tag is made unless ``--dry-run``), 1 with
each failed check listed otherwise.
"""

from __future__ import annotations

import argparse
import datetime
import re
import subprocess
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SEMVER = re.compile(r"^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)$")
SECTION = re.compile(r"^## \[(?P<name>[^\]]+)\](?: - (?P<date>\S+))?\s*$", re.MULTILINE)


@dataclass
class Release:
    """What the checks found: the version, its date and changelog text, and the problems."""

    version: str | None = None
    date: str | None = None
    notes: str = ""
    problems: list[str] = field(default_factory=list)

    @property
    def tag(self) -> str:
        return f"v{self.version}"


def _git(repo: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=False
    )


def _read(repo: Path, name: str, release: Release) -> str | None:
    path = repo / name
    if not path.is_file():
        release.problems.append(f"{name} is missing")
        return None
    return path.read_text(encoding="utf-8")


def _versions(repo: Path, release: Release) -> dict[str, str | None]:
    """The version as each of the four places states it (None where it states none)."""
    found: dict[str, str | None] = {}
    text = _read(repo, "pyproject.toml", release)
    if text is not None:
        found["pyproject.toml"] = tomllib.loads(text).get("project", {}).get("version")
    text = _read(repo, "cvib/__init__.py", release)
    if text is not None:
        match = re.search(r'^__version__\s*=\s*["\']([^"\']+)["\']', text, re.MULTILINE)
        found["cvib.__version__"] = match and match.group(1)
    text = _read(repo, "CITATION.cff", release)
    if text is not None:
        match = re.search(r'^version:\s*["\']?([^"\'\s]+)', text, re.MULTILINE)
        found["CITATION.cff"] = match and match.group(1)
    text = _read(repo, "_config.yml", release)
    if text is not None:
        match = re.search(r"\bversion (\d+\.\d+\.\d+\S*?)[,;\s]", text)
        found["_config.yml footer"] = match and match.group(1)
    return found


def _changelog(repo: Path, release: Release) -> None:
    """The version's dated section, and an empty Unreleased section."""
    text = _read(repo, "CHANGELOG.md", release)
    if text is None or release.version is None:
        return
    heads = list(SECTION.finditer(text))
    bodies = {}
    for i, head in enumerate(heads):
        end = heads[i + 1].start() if i + 1 < len(heads) else len(text)
        bodies[head.group("name")] = (head, text[head.end() : end].strip())
    if "Unreleased" in bodies:
        body = bodies["Unreleased"][1]
        if re.search(r"^\s*[-*] ", body, re.MULTILINE):
            release.problems.append(
                "CHANGELOG.md: entries are left under [Unreleased]; move them under "
                f"## [{release.version}] - YYYY-MM-DD"
            )
    if release.version not in bodies:
        release.problems.append(f"CHANGELOG.md has no section ## [{release.version}] - YYYY-MM-DD")
        return
    head, body = bodies[release.version]
    date = head.group("date")
    try:
        datetime.date.fromisoformat(date or "")
    except ValueError:
        release.problems.append(
            f"CHANGELOG.md: the section [{release.version}] has no date YYYY-MM-DD "
            f"(found {date!r})"
        )
    else:
        release.date = date
    if not re.search(r"^\s*[-*] ", body, re.MULTILINE):
        release.problems.append(f"CHANGELOG.md: the section [{release.version}] lists nothing")
    release.notes = body


def check(repo: Path = ROOT) -> Release:
    """Every check before tagging; the problems found are in ``Release.problems``."""
    release = Release()
    repo = Path(repo)
    if _git(repo, "rev-parse", "--is-inside-work-tree").stdout.strip() != "true":
        release.problems.append(f"{repo} is not a git working tree")
        return release
    found = _versions(repo, release)
    stated = {value for value in found.values() if value}
    for place, value in found.items():
        if not value:
            release.problems.append(f"{place} states no version")
    if len(stated) > 1:
        listed = ", ".join(f"{place}: {value}" for place, value in found.items())
        release.problems.append(f"the versions differ ({listed})")
    elif stated:
        release.version = stated.pop()
        if not SEMVER.match(release.version):
            release.problems.append(
                f"version {release.version!r} is not MAJOR.MINOR.PATCH (Semantic Versioning)"
            )
    _changelog(repo, release)
    cff = (
        (repo / "CITATION.cff").read_text(encoding="utf-8")
        if (repo / "CITATION.cff").is_file()
        else ""
    )
    match = re.search(r'^date-released:\s*["\']?(\d{4}-\d{2}-\d{2})', cff, re.MULTILINE)
    if release.date and (match is None or match.group(1) != release.date):
        release.problems.append(
            f"CITATION.cff: date-released is {match and match.group(1)!r}, the changelog's "
            f"date is {release.date!r}"
        )
    status = _git(repo, "status", "--porcelain")
    if status.returncode != 0:
        release.problems.append(f"git status failed: {status.stderr.strip()}")
    elif status.stdout.strip():
        changed = ", ".join(line[3:] for line in status.stdout.splitlines()[:5])
        release.problems.append(f"the working tree is not clean ({changed})")
    if (
        release.version
        and _git(repo, "rev-parse", "-q", "--verify", f"refs/tags/{release.tag}").returncode == 0
    ):
        release.problems.append(f"the tag {release.tag} exists already")
    return release


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dry-run", action="store_true", help="check, and make no tag")
    parser.add_argument("--repo", type=Path, default=ROOT, help="the checkout (default: this)")
    args = parser.parse_args(argv)
    release = check(args.repo)
    if release.problems:
        print("not released:", file=sys.stderr)
        for problem in release.problems:
            print(f"  - {problem}", file=sys.stderr)
        return 1
    head = _git(args.repo, "rev-parse", "--short", "HEAD").stdout.strip()
    message = f"cvib-book {release.version} ({release.date})\n\n{release.notes}\n"
    if args.dry_run:
        print(f"checks passed: would tag {head} as {release.tag} (dry run, no tag made)")
        return 0
    # whitespace only: git's default cleanup drops the changelog's "### Added" lines as comments
    made = _git(args.repo, "tag", "-a", "--cleanup=whitespace", release.tag, "-m", message, "HEAD")
    if made.returncode != 0:
        print(f"git tag failed: {made.stderr.strip()}", file=sys.stderr)
        return 1
    print(f"tagged {head} as {release.tag}; publish it with: git push origin {release.tag}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
