"""The code's layout: dependencies point one way and nothing imports in a circle; and the
repository stands alone: no word or path points outside it or at how the work on it was
organised, every path it cites exists, the README and the performance page stay short, and
every generated table is what its command gives.

Layers of ``master`` (a package may import those to its right, never to its left):
``cli`` -> ``hil`` -> ``studies`` -> ``engine`` -> ``system``. ``fmus`` never imports
``master``, and no FMU imports another FMU's modules (only ``fmus.common``).
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ["cli", "hil", "studies", "engine", "system"]  # left may import right


def _modules(top: str) -> dict[str, Path]:
    out = {}
    for p in (ROOT / top).rglob("*.py"):
        name = ".".join(p.relative_to(ROOT).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = p
    return out


def _imports(path: Path, name: str, known: dict[str, Path]) -> set[str]:
    """Modules of ``known`` that ``path`` imports (absolute or relative, anywhere in the file)."""
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
    return {m for m in found if m in known and m != name}


def _graph(top: str) -> dict[str, set[str]]:
    mods = _modules(top)
    return {m: _imports(p, m, mods) for m, p in mods.items()}


def _layer(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] in LAYERS) else None


def test_master_has_few_top_level_modules():
    top = sorted(p.name for p in (ROOT / "master").glob("*.py"))
    assert len(top) <= 8, top


def test_no_import_cycles():
    g = _graph("master") | _graph("fmus")
    g = {m: {e for e in es if e in g} for m, es in g.items()}
    # a package's __init__ importing its own submodules is not a cycle of concepts
    for m in g:
        g[m] = {e for e in g[m] if not e.startswith(m + ".")}
    state: dict[str, int] = {}
    cycles = []

    def visit(v, stack):
        state[v] = 1
        stack.append(v)
        for w in sorted(g[v]):
            if state.get(w) == 1:
                cycles.append(stack[stack.index(w):] + [w])
            elif w not in state:
                visit(w, stack)
        stack.pop()
        state[v] = 2

    for v in sorted(g):
        if v not in state:
            visit(v, [])
    assert not cycles, cycles


def test_master_layers_point_one_way():
    wrong = []
    for mod, deps in _graph("master").items():
        a = _layer(mod)
        for dep in deps:
            b = _layer(dep)
            if a and b and a != b and LAYERS.index(b) < LAYERS.index(a):
                wrong.append(f"{mod} -> {dep}")
    assert not wrong, wrong


def test_fmus_never_import_master_nor_each_other():
    wrong = []
    for p in (ROOT / "fmus").rglob("*.py"):
        mod = ".".join(p.relative_to(ROOT).with_suffix("").parts)
        own = mod.split(".")[1] if mod.count(".") >= 1 else None
        for node in ast.walk(ast.parse(p.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            elif isinstance(node, ast.ImportFrom) and node.level >= 2 and node.module:
                names = ["fmus." + node.module]  # from ..other import x, seen from fmus/<own>/
            for n in names:
                if n == "master" or n.startswith("master."):
                    wrong.append(f"{mod} imports {n}")
                m = re.match(r"fmus\.(\w+)", n)
                if m and m.group(1) not in ("common", own):
                    wrong.append(f"{mod} imports {n}")
    assert not wrong, wrong


# --------------------------------------------------------------------------- the repository stands alone
#: what the project's own files are: code, docs, tests, benchmarks and the TOML and JSON they ship
SCANNED_DIRS = ("fmus", "master", "tests", "benchmarks", "docs")
SCANNED_SUFFIXES = (".py", ".md", ".toml", ".json", ".c", ".cfg", ".txt")
SCANNED_FILES = ("README.md", "pyproject.toml", ".ci/run")

#: words and paths that point outside the repository or at how the work on it was organised;
#: each with why it is wrong in a file of the project
OUTSIDE = [
    (r"reading[ -]notes|READING-NOTES", "notes outside the repository: cite docs/PAPER.md"),
    (r"\bDESIGN\.md\b", "a design file outside the repository"),
    (r"(?<![\w.~-])/(?:work|root|home/\w+)/", "a machine path"),
    (r"\.\./shared\b|\bshared/paper\b", "a folder outside the repository"),
    (r"\bthe brief\b|\bbrief's\b|\b(?:performance|working|task) brief\b", "a work brief"),
    (r"\b(?:first|second|third|fourth|fifth|sixth|seventh|eighth|ninth|tenth|this|that|each|every|"
     r"previous|next|earlier|later|last) pass\b(?! (?:the|through|a|an|it|its)\b)"
     r"|\b(?:fifth and sixth|two|three|four|five|six|seven|several|earlier|previous|both) passes\b",
     "a round of work (a 'pass')"),
    (r"\b(?:bench|work|coding|earlier|previous|later|three|six|seven|several|other|those|these) sessions?\b"
     r"|\bthis session\b|\bsessions of\b", "a work session"),
    (r"\brebas(?:e|ed|ing)\b|\bon main\b|\bmain branch\b|\bthis branch\b|\bthe branch (?:rebased|merged)\b",
     "the repository's branches"),
    (r"\breview(?:s|ed|er|ers)?\b", "a review of the work"),
    (r"\bissue'?s\b|\bthe issue\b|\b[Ii]ssues? #?\d+|#\d{2,}\b(?!-)", "an issue of the tracker"),
    (r"\bengineers?'s?(?= )|\bengineers' |\bhelpers'|\bthe lead\b", "the people or agents doing the work"),
    (r"\bcalibration study\b", "a study outside the repository"),
]


def _scanned() -> list[Path]:
    files = [ROOT / f for f in SCANNED_FILES if (ROOT / f).is_file()]
    for top in SCANNED_DIRS:
        files += [p for p in (ROOT / top).rglob("*") if p.is_file() and p.suffix in SCANNED_SUFFIXES
                  and "__pycache__" not in p.parts]
    return sorted(files)


def outside_references(text: str) -> list[tuple[int, str, str]]:
    """(line number, matched text, why) for every word or path of :data:`OUTSIDE` in ``text``."""
    hits = []
    for pat, why in OUTSIDE:
        for m in re.finditer(pat, text, re.IGNORECASE if "Ii" not in pat else 0):
            hits.append((text.count("\n", 0, m.start()) + 1, m.group(0), why))
    return hits


def test_nothing_points_outside_the_repository_or_at_how_the_work_was_organised():
    this = Path(__file__).resolve()
    hits = []
    for p in _scanned():
        if p.resolve() == this:  # the patterns themselves
            continue
        for line, word, why in outside_references(p.read_text(errors="replace")):
            hits.append(f"{p.relative_to(ROOT)}:{line}: {word!r} ({why})")
    assert not hits, "\n".join(hits)


@pytest.mark.parametrize("text", [
    "as the reading notes say", "see READING-NOTES.md", "DESIGN.md, 'one model'", "/work/shared/paper/x.md",
    "PY=/root/.pyenv/bin/python", "the brief's alpha", "Sixth pass: the plant", "fifth and sixth passes",
    "seven sessions of the pass", "on the branch rebased on main", "An earlier review measured",
    "the issue's tolerances", "issue 27", "(seven engineers' jobs)", "the other helpers' jobs",
    "the reading notes' calibration study", "../shared/paper", "this pass took the glue",
])
def test_the_outside_patterns_catch_what_they_are_for(text):
    assert outside_references(text), text


@pytest.mark.parametrize("text", [
    "a high-pass filter", "forward and backward passes", "it passes the gate", "in one pass",
    "the test session", "the session fixture fmu_dir", "the reaching branch of (27)", "every branch",
    "the commands it issued itself", "a marine control engineer understands", "a brief late excursion",
    "the heading leads the true heading", "helpers for receivers", "/tmp/run", "~/.cache/dpcosim/jit",
    "tests/test_plant_helpers.py", "issued samples", "first passes the UDP barrier",
    "a demand that passes through zero", "the first pass the filter makes",
])
def test_the_outside_patterns_leave_ordinary_words_alone(text):
    assert not outside_references(text), text


# --------------------------------------------------------------------------- docs are a reference
def test_readme_is_at_most_200_lines():
    n = len((ROOT / "README.md").read_text().splitlines())
    assert n <= 200, f"README.md has {n} lines"


def test_performance_page_is_at_most_400_lines():
    n = len((ROOT / "docs" / "PERFORMANCE.md").read_text().splitlines())
    assert n <= 400, f"docs/PERFORMANCE.md has {n} lines"


#: a repository path as docs and code cite it: from a top folder, ending in a name
REPO_PATH = re.compile(r"(?<![\w./~<>-])((?:fmus|master|tests|benchmarks|docs)/[\w./-]*[\w/])(#[\w-]+)?")
MD_LINK = re.compile(r"\]\(([^)\s]+)\)")


def _slug(heading: str) -> str:
    """GitHub's anchor of a markdown heading."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return s.replace(" ", "-")


def anchors(md: Path) -> set[str]:
    text = md.read_text()
    out = set(re.findall(r'<a id="([\w-]+)"></a>', text))
    out |= {_slug(h) for h in re.findall(r"^#+ (.*)$", text, re.M)}
    return out


def _exists(p: Path) -> bool:
    """A file or folder, or ``module.attribute`` of a Python module (fmus/common/x.f)."""
    return p.exists() or (p.suffix != ".py" and p.with_suffix(".py").is_file())


def broken_citations(text: str, base: Path | None = None) -> list[str]:
    """Repository paths (and their #anchors) cited in ``text`` that do not exist; with ``base``
    (the folder of a markdown page) also its relative links."""
    bad = []
    plain = MD_LINK.sub("]()", text) if base is not None else text  # links: relative, below
    cited = [(m.group(1), m.group(2)) for m in REPO_PATH.finditer(plain)
             if plain[m.end():m.end() + 1] not in ("*", "{", "<")  # a pattern: tests/test_x*.py
             and not re.match(r"\w+/\d", m.group(1))]  # fmus/2.0/cs/...: an FMI folder layout
    if base is not None:
        for m in MD_LINK.finditer(text):
            target = m.group(1)
            if re.match(r"\w+:", target) or target.startswith("#"):
                continue
            path, _, anchor = target.partition("#")
            rel = (base / path).resolve()
            try:
                cited.append((str(rel.relative_to(ROOT)), "#" + anchor if anchor else None))
            except ValueError:
                bad.append(f"{target} (outside the repository)")
    for path, anchor in cited:
        if any(c in path for c in "*<>") or path.endswith("/."):
            continue  # a pattern (fmus/*/kernels.py, docs/fmus/<name>.md), not a path
        p = ROOT / path.rstrip(".")
        if not _exists(p):
            bad.append(path)
        elif anchor and p.suffix == ".md" and anchor[1:] not in anchors(p):
            bad.append(f"{path}{anchor} (no such anchor)")
    return bad


def test_every_repository_path_cited_in_docs_and_code_exists():
    bad = []
    this = Path(__file__).resolve()
    for p in _scanned():
        if (p.suffix not in (".py", ".md", ".toml") and p.name != "run") or p.resolve() == this:
            continue
        base = p.parent if p.suffix == ".md" else None
        bad += [f"{p.relative_to(ROOT)}: {b}" for b in broken_citations(p.read_text(), base)]
    assert not bad, "\n".join(bad)


def test_the_citation_check_finds_a_missing_path_and_anchor():
    assert broken_citations("see master/build.py") == ["master/build.py"]
    assert broken_citations("see docs/PAPER.md#eq-99") == ["docs/PAPER.md#eq-99 (no such anchor)"]
    assert broken_citations("see [x](PAPER.md#eq-4) and [y](NOPE.md)", ROOT / "docs") == ["docs/NOPE.md"]
    assert not broken_citations("see docs/PAPER.md#eq-4, fmus/*/kernels.py and docs/fmus/<name>.md.")


# --------------------------------------------------------------------------- generated tables
def test_generated_tables_in_the_docs_are_what_their_commands_give():
    """README's results, RESULTS' ratios, PARAMETERS' values and vessel-id list, and
    docs/results/table3.md, regenerated from the code and the committed data
    (``dpcosim docs --no-fmus --check``; docs/fmus: tests/test_conformance_osp_docs.py)."""
    from master.cli import docs

    assert not docs.stale_pages(), "out of date, run `dpcosim docs --no-fmus`"


def test_a_generated_block_that_was_edited_by_hand_is_seen():
    from master.cli import docs

    page = (ROOT / "docs" / "PARAMETERS.md").read_text()
    assert docs.render_blocks(page) == page
    edited = page.replace("| dp_pid | 13 |", "| dp_pid | 11 |")
    assert edited != page and docs.render_blocks(edited) == page


def test_test_modules_share_helpers_only_through_the_helper_module():
    """A test module imports no other test module and not conftest: what several of them use
    is in tests/helpers.py."""
    wrong = []
    for p in sorted((ROOT / "tests").glob("test_*.py")):
        for node in ast.walk(ast.parse(p.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = ("tests." if node.level else "") + (node.module or "")
                names = [base] + [f"{base}.{a.name}" for a in node.names] if node.level or node.module else []
            for n in names:
                m = re.fullmatch(r"tests\.(test_\w+|conftest)(\..*)?", n)
                if m and m.group(1) != p.stem:
                    wrong.append(f"{p.name} imports {n}")
    assert not wrong, wrong
