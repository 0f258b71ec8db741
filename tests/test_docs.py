"""Docs that cannot go stale: every relative link, image and anchor of the repository's Markdown
resolves; every figure of a model card (and of the runtime's model table) is the one its record
holds (scripts/model_card_tables.py generates them); the generated blocks that moved out of
studies/README.md still equal what their generators make; the studies' README stays the short
reproduction report that links each study's page; the paths the owned pages name exist."""
from __future__ import annotations

import functools
import importlib.util
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXCLUDED = (".venv", ".git", "cpp/build", "cpp/third_party", ".pytest_cache", "runs")
STUDIES = ROOT / "studies"
# The pages whose named paths must exist: the model cards, the runtime's README and the studies'
# pages (others' pages are held to their links only).
OWNED = [*sorted((ROOT / "docs" / "models").glob("*.md")), ROOT / "runtime" / "README.md",
         STUDIES / "README.md", *(STUDIES / name for name in (
             "accuracy-v1.md", "accuracy-v2.md", "choices.md", "cost.md", "finetune.md",
             "any-instant.md"))]


def markdown_files() -> list[Path]:
    """Every .md of the working tree, committed or not, outside what git ignores (a virtual
    environment, build trees, fetched third-party code); without git, every one outside
    EXCLUDED."""
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard",
                             "*.md"], cwd=ROOT, capture_output=True, text=True,
                            check=False)
    if listed.returncode == 0:
        found = [ROOT / line for line in listed.stdout.splitlines()]
    else:
        found = list(ROOT.rglob("*.md"))
    return sorted(p for p in found if p.is_file() and not any(
        p.relative_to(ROOT).as_posix().startswith(f"{part}/") for part in EXCLUDED))


FENCE = re.compile(r"^ {0,3}(`{3,}|~{3,})")


def prose_lines(text: str) -> list[tuple[int, str]]:
    """(line number, line) outside fenced code, with inline code spans blanked out: what
    GitHub renders as links is what is left."""
    lines, fence = [], None
    for number, line in enumerate(text.splitlines(), 1):
        opened = FENCE.match(line)
        if opened and fence is None:
            fence = opened.group(1)[0]
            continue
        if fence is not None:
            if opened and opened.group(1)[0] == fence:
                fence = None
            continue
        lines.append((number, re.sub(r"(`+)(?:(?!\1).)+\1", lambda m: " " * len(m[0]), line)))
    return lines


INLINE = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*(<[^>]*>|[^)\s]+)(?:\s+\"[^\"]*\")?\s*\)")
REFERENCE = re.compile(r"^ {0,3}\[[^\]]+\]:\s*(\S+)")
HTML = re.compile(r"<(?:img|a)\s[^>]*?(?:src|href)=\"([^\"]+)\"")


def links(path: Path) -> list[tuple[int, str]]:
    """(line, target) of every inline link and image, reference definition and HTML img/a."""
    found = []
    for number, line in prose_lines(path.read_text()):
        targets = [m[1].strip("<>") for m in INLINE.finditer(line)]
        targets += [m[1] for m in HTML.finditer(line)]
        if (ref := REFERENCE.match(line)):
            targets.append(ref[1])
        found += [(number, target) for target in targets]
    return found


def is_external(target: str) -> bool:
    return bool(re.match(r"[a-zA-Z][a-zA-Z0-9+.-]*:", target)) or target.startswith("//")


def resolve(page: Path, target: str) -> tuple[Path, str]:
    """The file a relative link points at (a leading / is the repository root, as on GitHub)
    and its anchor ('' for none)."""
    path, _, anchor = target.partition("#")
    path = unquote(path)
    if not path:
        return page, anchor
    return ((ROOT / path.lstrip("/")) if path.startswith("/") else page.parent / path), anchor


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: its rendered text lowercased, punctuation but '-' and '_'
    removed, each space a '-'."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link or image: its text
    text = re.sub(r"<[^>]+>", "", text).replace("`", "")
    text = re.sub(r"\*+|(?<!\w)_+|_+(?!\w)", "", text)  # emphasis, not snake_case
    text = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return text.replace(" ", "-")


HEADING = re.compile(r"^ {0,3}(#{1,6})\s+(.*?)(?:\s+#+)?\s*$")
NAMED = re.compile(r"<a\s+(?:name|id)=\"([^\"]+)\"")


def anchors(path: Path) -> set[str]:
    """Every anchor a page has: its headings' slugs (a repeated one gets -1, -2, ...) and its
    explicit <a name=...> / <a id=...>."""
    found, seen = set(), {}
    text = path.read_text()
    for _, line in prose_lines(text):
        if (heading := HEADING.match(line)):
            base = slug(heading[2])
            count = seen.get(base, 0)
            seen[base] = count + 1
            found.add(base if count == 0 else f"{base}-{count}")
    outside_fences = {number for number, _ in prose_lines(text)}
    found |= {m[1] for number, line in enumerate(text.splitlines(), 1) if number in outside_fences
              for m in NAMED.finditer(line)}
    return found


def test_the_markdown_files_are_the_repositorys():
    files = {p.relative_to(ROOT).as_posix() for p in markdown_files()}
    assert {"README.md", "studies/README.md", "docs/models/highway.md",
            "runtime/README.md"} <= files
    assert not [f for f in files if f.startswith((".venv/", "cpp/third_party/"))]


def test_every_relative_link_and_image_exists():
    broken = [f"{page.relative_to(ROOT)}:{line} {target}" for page in markdown_files()
              for line, target in links(page) if not is_external(target)
              if not resolve(page, target)[0].exists()]
    assert broken == []


def test_every_anchor_names_a_heading_of_its_page():
    broken = []
    for page in markdown_files():
        for line, target in links(page):
            if is_external(target) or "#" not in target:
                continue
            file, anchor = resolve(page, target)
            if file.suffix == ".md" and file.is_file() and anchor.lower() not in anchors(file):
                broken.append(f"{page.relative_to(ROOT)}:{line} {target}")
    assert broken == []


def test_the_slug_rule_is_githubs():
    assert slug("Reproduction report") == "reproduction-report"
    assert slug("The accuracy study's tables") == "the-accuracy-studys-tables"
    assert slug("Why hotel and zara2 score a top-mode ECE of 0.30") == \
        "why-hotel-and-zara2-score-a-top-mode-ece-of-030"
    assert slug("Windows from any instant (`studies/any_instant.py`, records in "
                "`studies/results/any-instant/`)") == \
        "windows-from-any-instant-studiesany_instantpy-records-in-studiesresultsany-instant"
    assert slug("**Bold** and [a link](x.md) -- two") == "bold-and-a-link----two"
    assert slug("Edge budget (`bench/results/edge-budget-2026-12-24.json`)") == \
        "edge-budget-benchresultsedge-budget-2026-12-24json"


def test_the_link_finder_skips_code_and_reads_every_form(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# Title\n\n## Title\n\nSee [a](a.md#x), ![i](img/p.png \"t\") and "
                    "`[not](code.md)`.\n\n```\n[not](fenced.md)\n```\n\n[ref]: b.md\n"
                    '<img src="c.png"> <a name="here"></a>\n[w](<with space.md>)\n')
    assert [target for _, target in links(page)] == ["a.md#x", "img/p.png", "b.md", "c.png",
                                                     "with space.md"]
    assert anchors(page) == {"title", "title-1", "here"}
    assert resolve(page, "#title") == (page, "title")
    assert resolve(page, "/docs/x.md")[0] == ROOT / "docs" / "x.md"
    assert is_external("https://example.com") and not is_external("docs/x.md")


@functools.cache
def _generator():
    """scripts/model_card_tables.py as a module (scripts/ is no package)."""
    spec = importlib.util.spec_from_file_location("model_card_tables",
                                                  ROOT / "scripts" / "model_card_tables.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass resolves its annotations there
    spec.loader.exec_module(module)
    return module


def test_every_model_card_figure_is_its_records():
    """Validation and test minADE/minFDE (the eval records and each twin's `gcf.val_metrics`),
    file sizes, precisions, temperatures, calibration, cost and edge-budget shares: a card whose
    generated tables differ from its records fails (rerun python scripts/model_card_tables.py)."""
    generator = _generator()
    assert generator.stale() == []


def test_a_changed_record_makes_its_cards_stale(tmp_path, monkeypatch):
    generator = _generator()
    records = tmp_path / "models"
    shutil.copytree(ROOT / "models", records, ignore=shutil.ignore_patterns("*.pt"))
    from gcf_rt.registry import registered

    path = records / f"{registered('highway').name}.test.json"
    record = json.loads(path.read_text())
    record["gcf"]["minFDE"] += 0.01
    path.write_text(json.dumps(record))
    monkeypatch.setattr(generator, "RECORDS", records)
    assert set(generator.stale()) == {"docs/models/highway.md", "docs/models/highway-base.md",
                                      "docs/models/highway-large.md"}


def test_a_card_without_its_blocks_is_refused():
    generator = _generator()
    with pytest.raises(SystemExit, match="card:metrics"):
        generator.replace_block("# card\n", "card:metrics", "| table |\n", "x.md")


def test_every_name_is_carded_and_in_the_runtime_table():
    from gcf_rt.registry import REGISTRY, model_names

    cards = {p.stem for p in (ROOT / "docs" / "models").glob("*.md")}
    assert {entry.name for entry in REGISTRY} == cards
    table = (ROOT / "runtime" / "README.md").read_text()
    assert [name for name in model_names() if f"| `{name}`" not in table] == []


def test_a_card_names_only_its_own_and_its_comparisons_files():
    """The -large cards once named the small models' files: a card may name the files of its
    model and of the models its tables compare it with, no other."""
    from gcf_rt.registry import REGISTRY, RENAMED

    generator = _generator()
    names = "|".join(sorted((entry.name for entry in REGISTRY), key=len, reverse=True))
    named = re.compile(rf"\b({names})(?:\.int8\.onnx|\.attn\.onnx|\.onnx|\.pt|\.test\.json|"
                       r"\.val\.json|\.calibration\.json)")
    wrong = {}
    for name, card in generator.MODELS.items():
        allowed = {name, *card.compare}
        text = (ROOT / "docs" / "models" / f"{name}.md").read_text()
        others = set(named.findall(text)) - allowed
        others |= {old for old in RENAMED if old in text}  # a file name from before 0.2.0
        if others:
            wrong[name] = sorted(others)
    assert wrong == {}


PACKAGES = {"gcf_rt": "runtime/src/gcf_rt", "gcf_train": "train/gcf_train",
            "gcf_export": "export/gcf_export", "gcf_cli": "cli/gcf_cli"}
PATHLIKE = re.compile(r"[\w.-]+(?:/[\w.-]+)*/?")


def named_paths(page: Path) -> list[tuple[int, str]]:
    """(line, path) of every code span that is a repository path: it starts with a top-level
    entry of the repository or a package's name; runs/ (never committed) is left out."""
    found = []
    for number, line in enumerate(page.read_text().splitlines(), 1):
        for span in re.findall(r"`([^`\s]+)`", line):
            first = span.split("/")[0]
            if "/" in span and PATHLIKE.fullmatch(span) and first != "runs" and (
                    first in PACKAGES or (ROOT / first).exists()):
                found.append((number, span))
    return found


@pytest.mark.parametrize("page", OWNED, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_the_paths_a_page_names_exist(page):
    missing = [f"{line} {span}" for line, span in named_paths(page)
               if not (ROOT / PACKAGES.get(span.split("/")[0], span.split("/")[0]) /
                       "/".join(span.split("/")[1:])).exists()]
    assert missing == []


def test_the_studies_readme_is_the_short_report_that_links_each_study():
    readme = (STUDIES / "README.md").read_text()
    assert len(readme.splitlines()) <= 250
    assert "## Reproduction report" in readme
    pages = {p.name for p in STUDIES.glob("*.md")} - {"README.md"}
    linked = {target.split("#")[0] for _, target in links(STUDIES / "README.md")}
    assert pages - linked == set()


def _block(text: str, name: str) -> str:
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    assert text.count(start) == 1 and text.count(end) == 1, name
    return text.split(start, 1)[1].split(end, 1)[0]


def test_the_cost_block_is_what_the_cost_summary_makes(monkeypatch):
    """studies/cost.md carries `python -m studies.cost --summary`'s block (without drawing the
    plots or writing anywhere here)."""
    from studies import cost

    made = {}
    monkeypatch.setattr(cost, "plot_pareto",
                        lambda rows, data, chosen, out: out / f"cost-pareto-{data}.png")
    monkeypatch.setattr(cost.accuracy_report, "embed_in_readme",
                        lambda text, source, block, command, readme=None:
                        made.update(text=text, source=source, command=command))
    cost.summarize()
    expected = f"\n<!-- generated by {made['command']} from {made['source']} -->\n\n{made['text']}"
    assert _block((STUDIES / "cost.md").read_text(), cost.BLOCK[0]) == expected
