"""The release records: scripts/release.py on throwaway git repositories, and the project's own
version, citation, licence footer and pinned installs agreeing with each other."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

import cvib
from cvib.book import paper

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "release.py"


def _load():
    spec = importlib.util.spec_from_file_location("cvib_release_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


release = _load()

CHANGELOG = """# Changelog

## [Unreleased]

## [1.2.0] - 2027-01-15

### Added
- a thing

## [1.1.0] - 2026-12-30

### Fixed
- an older thing
"""


def _git(repo: Path, *args: str) -> str:
    done = subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=True
    )
    return done.stdout.strip()


@pytest.fixture
def repo(tmp_path, monkeypatch):
    """A committed checkout whose records agree on 1.2.0, released on 2027-01-15."""
    for key, value in {
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@example.invalid",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@example.invalid",
        "GIT_CONFIG_GLOBAL": str(tmp_path / "gitconfig"),
        "GIT_CONFIG_NOSYSTEM": "1",
    }.items():
        monkeypatch.setenv(key, value)
    path = tmp_path / "checkout"
    (path / "cvib").mkdir(parents=True)
    (path / "pyproject.toml").write_text('[project]\nname = "cvib"\nversion = "1.2.0"\n')
    (path / "cvib" / "__init__.py").write_text('__version__ = "1.2.0"\n')
    (path / "CITATION.cff").write_text(
        'cff-version: 1.2.0\nversion: 1.2.0\ndate-released: "2027-01-15"\n'
    )
    (path / "_config.yml").write_text(
        "html:\n  extra_footer: >-\n    <p>cvib-book, version 1.2.0, 2027</p>\n"
    )
    (path / "CHANGELOG.md").write_text(CHANGELOG)
    _git(path, "init", "-q")
    _git(path, "add", ".")
    _git(path, "commit", "-q", "-m", "release 1.2.0")
    return path


def _commit(repo: Path, name: str, text: str) -> None:
    (repo / name).write_text(text)
    _git(repo, "commit", "-q", "-am", f"edit {name}")


def test_dry_run_checks_and_makes_no_tag(repo, capsys):
    assert release.check(repo).problems == []
    assert release.main(["--dry-run", "--repo", str(repo)]) == 0
    assert "would tag" in capsys.readouterr().out
    assert _git(repo, "tag", "--list") == ""


def test_release_makes_an_annotated_tag_with_the_changelog(repo):
    assert release.main(["--repo", str(repo)]) == 0
    assert _git(repo, "cat-file", "-t", "v1.2.0") == "tag"  # annotated, not lightweight
    assert _git(repo, "rev-list", "-n", "1", "v1.2.0") == _git(repo, "rev-parse", "HEAD")
    message = _git(repo, "tag", "-l", "--format=%(contents)", "v1.2.0")
    assert message.startswith("cvib-book 1.2.0 (2027-01-15)")
    assert "### Added\n- a thing" in message and "an older thing" not in message
    # a second release of the same version is refused
    assert release.main(["--repo", str(repo)]) == 1
    assert any("exists already" in p for p in release.check(repo).problems)


@pytest.mark.parametrize(
    ("name", "old", "new", "problem"),
    [
        ("CHANGELOG.md", "## [1.2.0] - 2027-01-15", "## [1.2.0]", "has no date"),
        ("CHANGELOG.md", "## [1.2.0] - 2027-01-15", "## [1.2.0] - 2027-13-01", "has no date"),
        ("CHANGELOG.md", "## [1.2.0] - 2027-01-15", "## [1.3.0] - 2027-01-15", "no section"),
        ("CHANGELOG.md", "## [Unreleased]\n", "## [Unreleased]\n- later\n", "[Unreleased]"),
        ("CHANGELOG.md", "### Added\n- a thing\n", "", "lists nothing"),
        ("cvib/__init__.py", "1.2.0", "1.2.1", "versions differ"),
        ("CITATION.cff", "version: 1.2.0", "version: 1.1.0", "versions differ"),
        ("_config.yml", "version 1.2.0", "version 1.1.0", "versions differ"),
        ("CITATION.cff", "2027-01-15", "2027-01-16", "date-released"),
    ],
)
def test_inconsistent_records_are_refused(repo, name, old, new, problem, capsys):
    text = (repo / name).read_text()
    assert old in text
    _commit(repo, name, text.replace(old, new))
    assert release.main(["--dry-run", "--repo", str(repo)]) == 1
    assert problem in capsys.readouterr().err
    assert _git(repo, "tag", "--list") == ""


def test_a_version_that_is_not_semver_is_refused(repo):
    for name, old in [
        ("pyproject.toml", '"1.2.0"'),
        ("cvib/__init__.py", '"1.2.0"'),
        ("CITATION.cff", "\nversion: 1.2.0\n"),
        ("_config.yml", "version 1.2.0,"),
    ]:
        text = (repo / name).read_text()
        assert old in text
        (repo / name).write_text(text.replace(old, old.replace("1.2.0", "1.2.0rc1")))
    _git(repo, "commit", "-q", "-am", "rc")
    problems = release.check(repo).problems
    assert any("Semantic Versioning" in p for p in problems), problems
    assert not any("differ" in p for p in problems), problems


def test_a_dirty_working_tree_is_refused(repo):
    (repo / "notes.txt").write_text("untracked\n")
    assert any("not clean" in p for p in release.check(repo).problems)
    (repo / "notes.txt").unlink()
    (repo / "CHANGELOG.md").write_text(CHANGELOG + "\n")  # a tracked file changed
    assert any("not clean" in p for p in release.check(repo).problems)


def test_outside_a_git_tree_is_refused(tmp_path):
    assert "not a git working tree" in release.check(tmp_path / "none").problems[0]


# The project's own records


def test_the_project_states_one_version():
    found = release._versions(ROOT, release.Release())
    assert set(found) == {
        "pyproject.toml",
        "cvib.__version__",
        "CITATION.cff",
        "_config.yml footer",
    }
    assert set(found.values()) == {cvib.__version__}, found


def test_the_changelog_dates_the_current_version():
    checked = release.Release(version=cvib.__version__)
    release._changelog(ROOT, checked)
    # an Unreleased section with entries is allowed between releases (scripts/release.py
    # refuses it only when tagging): every other problem counts
    problems = [p for p in checked.problems if "[Unreleased]" not in p]
    assert problems == [] and checked.date is not None
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert cff["date-released"] == checked.date


def test_citation_cff_cites_the_replicated_paper():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert cff["cff-version"] == "1.2.0"
    assert {"message", "title", "authors", "version", "license"} <= set(cff)
    assert set(cff["license"]) == {"BSD-3-Clause", "CC-BY-4.0"}
    (ref,) = cff["references"]
    assert ref["doi"] == paper.DOI
    assert ref["title"].strip() in paper.CITATION
    assert (ref["journal"], ref["volume"], ref["issue"], ref["start"], ref["year"]) == (
        "Applied Sciences",
        10,
        "23",
        8537,
        2020,
    )


def test_licence_files():
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("BSD 3-Clause License")
    text = (ROOT / "LICENSES" / "CC-BY-4.0.txt").read_text(encoding="utf-8")
    assert text.startswith("Attribution 4.0 International")
    for section in range(1, 9):
        assert f"Section {section} -- " in text
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert meta["license"] == "BSD-3-Clause"  # the wheel holds code only
    assert meta["license-files"] == ["LICENSE"]


def test_the_built_pages_footer_states_the_licences_and_the_citation():
    """The Sphinx configuration Jupyter Book makes from _config.yml: the footer every page
    shows, and no button to a repository the project has not published."""
    from jupyter_book.config import get_final_config

    config, _ = get_final_config(
        user_yaml=ROOT / "_config.yml",
        cli_config={"latex_individualpages": False},
        sourcedir=ROOT / "book",
        raise_on_invalid=True,
    )
    theme = config["html_theme_options"]
    footer = re.sub(r"\s+", " ", theme["extra_footer"])
    for text in (
        "CC BY 4.0",
        "https://creativecommons.org/licenses/by/4.0/",
        "BSD-3-Clause",
        f"version {cvib.__version__}",
        "Appl. Sci. 2020, 10(23), 8537",
        f"doi:{paper.DOI}",
        "CITATION.cff",
    ):
        assert text in footer, text
    for button in ("use_repository_button", "use_issues_button", "use_edit_page_button"):
        assert not theme.get(button), button
    assert not any(theme["launch_buttons"].get(k) for k in ("binderhub_url", "colab_url"))


def _pins(path: Path) -> dict[str, str]:
    pins = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#")[0].strip()
        if line and not line.startswith("-"):
            name, _, version = line.partition("==")
            assert version, f"{path.name}: {line!r} is not pinned"
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    return pins


def test_the_runtime_install_is_a_pinned_part_of_the_full_one():
    runtime = _pins(ROOT / "requirements-runtime.txt")
    full = _pins(ROOT / "requirements.txt")
    assert {k: full.get(k) for k in runtime} == runtime  # the same pins
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    needs = {re.split(r"[<>=!~ \[]", dep)[0].lower() for dep in meta["dependencies"]}
    assert needs <= set(runtime)
    assert {"jupyterlab", "ipykernel", "ipywidgets", "myst-nb"} <= set(runtime)
    tools = {"jupyter-book", "pytest", "selenium", "ruff", "sphinx-book-theme"}
    assert not tools & set(runtime)


def test_the_book_shows_the_changelog_and_the_citation():
    page = (ROOT / "book" / "changelog.md").read_text(encoding="utf-8")
    assert "```{include} ../CHANGELOG.md" in page
    assert "```{literalinclude} ../CITATION.cff" in page
    assert "file: changelog\n" in (ROOT / "_toc.yml").read_text(encoding="utf-8")
