"""The README and docs/ pages: their code references, links and the README's shape stay true as the code moves."""

import ast
import re
import subprocess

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
    section = lines[start:next(i for i, line in enumerate(lines) if i > start and line.startswith("## "))]
    commands = [line for line in section if line.startswith(("python3 -m venv", ".venv/bin/python"))]
    cpu_torch = "python3 -m venv .venv && .venv/bin/pip install torch --index-url https://download.pytorch.org/whl/cpu"
    install = 'python3 -m venv .venv && .venv/bin/pip install -e ".[test]"'
    short_run = ".venv/bin/python ee_ppo.py --env Hopper-v5 --schedule first_exp --total-timesteps 20480"
    tests = ".venv/bin/python -m pytest -q"
    # The optional CPU-torch line comes before the install it changes; then the short run, then the tests.
    assert commands == [cpu_torch, install, short_run, tests]
    assert "`.venv/bin/python ee_ppo.py --env Hopper-v5 --schedule first_exp`" in " ".join(section)  # the full run
    # CI runs the install a user gets by default, not the CPU-torch line, and the tests.
    printed = subprocess.run([str(REPO / ".ci" / "run"), "--print"], capture_output=True, text=True, check=True)
    assert printed.stdout.splitlines() == [install, tests]


def test_ci_stops_where_the_quick_start_lost_its_install(tmp_path):
    (tmp_path / ".ci").mkdir()
    (tmp_path / ".ci" / "run").write_text((REPO / ".ci" / "run").read_text())
    (tmp_path / ".ci" / "run").chmod(0o755)
    (tmp_path / "README.md").write_text("## Quick start\n\n```bash\npython3 -m venv .venv && .venv/bin/pip install "
                                        "torch\n.venv/bin/python -m pytest -q\n```\n")
    made = subprocess.run([str(tmp_path / ".ci" / "run"), "--print"], capture_output=True, text=True)
    assert made.returncode == 1 and "lost its install or test command" in made.stderr


# ======== A comparison on a hand-written page names the table or rule it comes from ==========================
HAND_WRITTEN = [REPO / "README.md", REPO / "docs" / "discussion.md"]
# Pages whose tables and rules the hand-written ones quote: made by a command (report.py, same_learning.py, ...).
SOURCES = {"results.md", "results_3m.md", "results_explore.md", "speed.md", "parity.md"}
# Words that set one agent, grid or number against another.
COMPARISON = re.compile(r"\b(?:above|below|beats?|beaten|level|clearly|higher|highest|lower|lowest|ahead|"
                        r"outperforms?|better|worse|catch(?:es)? up|pulls? away|leads?|exceeds?|falls? short|"
                        r"narrower|wider|(?<!rather )(?<!other )than)\b", re.IGNORECASE)
POINTER = re.compile(r"\b(?:above|below)\b(?=\s*[),.;:|])")  # "(below)", "as above)": where to read, not a result
# A record's figure: an estimate with its spread, "1279.1 ± 304.8" or "0.32 [0.00, 0.68]".
NUMBER = r"[+-]?\d[\d,]*\.\d+"
ESTIMATE = re.compile(rf"({NUMBER})\s*(?:±\s*({NUMBER})|\[({NUMBER}),\s*({NUMBER})\])")


def blocks(text: str) -> list[tuple[str, str]]:
    """A page's paragraphs, list items and table rows outside code blocks, each as (its text, the paragraph that
    leads into it: for a list item or table row, the paragraph just before its list or table where that ends with
    ':', else nothing)."""
    made, current, lead, fenced = [], [], "", False
    item = re.compile(r"\s*(?:[-*] |\d+\. |\|)")

    def close():
        nonlocal lead
        if current:
            text = " ".join(current)
            if item.match(current[0]):
                made.append((text, lead))
            else:
                made.append((text, ""))
                lead = text if text.endswith(":") else ""
            current.clear()
    for line in text.splitlines():
        if line.startswith("```"):
            close()
            fenced = not fenced
        elif fenced:
            continue
        elif not line.strip() or line.startswith("#"):
            close()
            lead = "" if line.startswith("#") else lead
        else:
            if item.match(line):
                close()
            current.append(line.strip())
            if line.startswith("|"):
                close()
    close()
    return made


def unsourced(text: str, folder) -> list[str]:
    """Each block of a hand-written page's text that compares results but links no heading of a results page, or
    quotes a record's figure that the pages it links (its own links and its lead-in's) do not hold."""
    problems = []
    for block, lead in blocks(text):
        if not COMPARISON.search(POINTER.sub("", block)):
            continue
        linked = [(folder / target).resolve() for target, anchor in LINK.findall(block + " " + lead)
                  if anchor and (target.split("/")[-1] in SOURCES or "/results/" in f"/{target}")]
        if not linked:
            problems.append(f"links no results table or rule: {block[:100]}")
            continue
        if "`python scripts/" in block:  # its figures come with the command that prints them
            continue
        held = " ".join(path.read_text(encoding="utf-8") for path in set(linked) if path.exists()).replace("−", "-")
        for estimate in ESTIMATE.finditer(block.replace("−", "-")):
            missing = [n for n in estimate.groups() if n and n.lstrip("+-") not in held]
            if missing:
                problems.append(f"quotes {estimate[0]!r}, not on the pages it links: {block[:100]}")
    return problems


@pytest.mark.parametrize("page", HAND_WRITTEN, ids=lambda page: page.name)
def test_every_comparison_on_a_hand_written_page_names_the_table_or_rule_it_comes_from(page):
    problems = unsourced(page.read_text(encoding="utf-8"), page.parent)
    assert not problems, f"{page.name}:\n" + "\n".join(problems)


def test_the_comparison_check_flags_an_unlinked_claim_and_a_figure_its_page_does_not_hold():
    docs = REPO / "docs"
    table = "[Fig. 3's table](results.md#fig-3-the-five-agents-on-the-six-tasks)"
    assert unsourced("EE is above GASIL on Hopper.", docs)[0].startswith("links no results table or rule")
    assert unsourced(f"EE is above GASIL on Hopper, 2394.1 ± 499.8 against 899.3 ± 185.5 ({table}).", docs) == []
    assert unsourced(f"EE is above GASIL on Hopper, 2394.1 ± 499.8 against 899.3 ± 185.6 ({table}).", docs)[0] \
        .startswith("quotes '899.3 ± 185.6'")
    assert unsourced("EE is above GASIL ([results.md](results.md)).", docs)  # a page, no heading: not its table
    assert unsourced("The rule is stated below.", docs) == [] and unsourced("Fig. 4 (below) asks it.", docs) == []
    listed = f"Final returns ({table}):\n- Hopper: EE above GASIL, 2394.1 ± 499.8 against 899.3 ± 185.5."
    assert unsourced(listed, docs) == []  # a list item reads by its lead-in's link
    assert unsourced(listed + "\n\nThen another paragraph.\n- Walker2d: EE below GASIL.", docs)  # not a later list's


@pytest.mark.parametrize("page", ["results.md", "results_3m.md", "results_explore.md"])
def test_every_answer_on_a_results_page_stands_under_its_rule(page):
    for section in (REPO / "docs" / page).read_text(encoding="utf-8").split("\n### ")[1:]:
        if "\nAnswer: **" in section:
            assert "\nRule: " in section.split("\n## ")[0], section[:80]
