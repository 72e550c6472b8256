"""The README and docs/ pages: their code references, links and the README's shape stay true as the code moves."""

import ast
import re

import pytest

from conftest import REPO

PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
# Pages the README and docs link to that are written on other branches; once merged, they are checked as any other.
# `file.py: name` or `file.py: Class.method`, as docs/implementation.md names where the paper's pieces are computed.
REFERENCE = re.compile(r"`([\w/]+\.py): ([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)?)`")
LINK = re.compile(r"\]\(([^)#\s]*)(?:#([^)\s]*))?\)")  # (path, anchor): a path empty for this page


def anchors(page) -> set[str]:
    """The anchors GitHub makes of a page's headings: lower case, punctuation dropped, spaces as hyphens, a
    repeated heading's anchor numbered."""
    made, seen = set(), {}
    for line in page.read_text(encoding="utf-8").splitlines():
        if match := re.match(r"#{1,6} (.+)", line):
            slug = re.sub(r"[^\w\- ]", "", match[1].strip().lower()).replace(" ", "-")
            made.add(slug if slug not in seen else f"{slug}-{seen[slug]}")
            seen[slug] = seen.get(slug, 0) + 1
    return made


def defined_names(path) -> set[str]:
    """The file's top-level functions and classes, and each class's methods as Class.method."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        if isinstance(node, ast.ClassDef):
            names |= {f"{node.name}.{item.name}" for item in node.body if isinstance(item, ast.FunctionDef)}
    return names


@pytest.mark.parametrize("page", PAGES, ids=lambda page: page.name)
def test_every_code_reference_on_a_page_names_a_function_or_class_that_exists(page):
    missing = [f"{file}: {name}" for file, name in REFERENCE.findall(page.read_text(encoding="utf-8"))
               if not (REPO / file).exists() or name not in defined_names(REPO / file)]
    assert not missing, f"{page.name} names code that is gone: {missing}"


def test_the_implementation_page_maps_the_papers_pieces():
    text = (REPO / "docs" / "implementation.md").read_text(encoding="utf-8")
    named = {name for _, name in REFERENCE.findall(text)}
    for piece in ("EpisodicReward", "train_discriminator", "imitation_bonus", "interpolated_reward", "NuSchedule.at",
                  "direct_reward", "NuSchedule", "NuSchedule.update", "rnd_bonus", "train_predictor", "TopKBuffer",
                  "ReturnScaler"):
        assert piece in named, piece


@pytest.mark.parametrize("page", PAGES, ids=lambda page: page.name)
def test_every_relative_link_on_a_page_leads_to_a_file_and_heading_that_exist(page):
    broken = []
    for target, anchor in LINK.findall(page.read_text(encoding="utf-8")):
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        path = (page.parent / target).resolve() if target else page
        if not path.exists() or (anchor and path.suffix == ".md" and anchor not in anchors(path)):
            broken.append(f"{target}#{anchor}" if anchor else target)
    assert not broken, f"{page.name} links to files or headings that do not exist: {broken}"


@pytest.mark.parametrize("page", PAGES, ids=lambda page: page.name)
def test_no_page_names_a_tracker_issue(page):
    # A reader has no tracker: say what a change or a study is, not its number.
    found = re.findall(r"\b(?:issues?|PR|pull request) #?\d+|(?<![\w/&])#\d+\b", page.read_text(encoding="utf-8"))
    assert not found, f"{page.name} names issues: {found}"


def test_the_readme_is_short_and_its_quick_start_holds_the_commands_ci_runs():
    lines = (REPO / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 150
    start = lines.index("## Quick start")
    block = lines[start:lines.index("```", lines.index("```bash", start) + 1)]  # what .ci/run reads
    assert [line for line in block if line.startswith(("python3 -m venv", ".venv/bin/python -m pytest"))] == [
        'python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && .venv/bin/python ee_ppo.py --env Hopper-v5 '
        "--schedule first_exp",
        ".venv/bin/python -m pytest -q"]
