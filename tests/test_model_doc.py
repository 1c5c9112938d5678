"""docs/MODEL.md cannot go stale silently: every code reference in it resolves, every section
the code cites exists, every parameter it names is a field, and its Table 1 data matches the
``paper_table1`` set.

Conventions checked (docs/MODEL.md, "Conventions"): ``path.py: name`` names a module-level
function, class or constant of that file (``Class.attr`` for a class attribute); a backticked
repository path names a file or folder; a backticked name in a table column headed
``parameter`` or ``switch`` is a ``ClutchParameters`` field or an input of ``interface.py``.
Everything is read from the sources (ast, regular expressions): nothing is imported or compiled.
"""

from __future__ import annotations

import ast
import csv
import math
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "MODEL.md"
TEXT = DOC.read_text(encoding="utf-8")

CODE_REF = re.compile(r"`([\w./-]+\.py): ([\w.]+)`")
PATH_REF = re.compile(r"`((?:wetclutch_core|tests|docs|bench|fmu_src|ssp)/[\w./-]*)`")
CITATION = re.compile(r"MODEL\.md (\d+)([a-i]?)\b")


def _module_names(path: Path) -> dict[str, set[str]]:
    """Top-level names of a module -> the attribute names of each (empty for non-classes)."""
    names: dict[str, set[str]] = {}
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            attrs: set[str] = set()
            if isinstance(node, ast.ClassDef):
                for item in node.body:
                    if isinstance(item, ast.FunctionDef):
                        attrs.add(item.name)
                    elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                        attrs.add(item.target.id)
                    elif isinstance(item, ast.Assign):
                        attrs.update(t.id for t in item.targets if isinstance(t, ast.Name))
            names[node.name] = attrs
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                for t in ast.walk(target):
                    if isinstance(t, ast.Name):
                        names[t.id] = set()
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names[node.target.id] = set()
    return names


def _parameter_fields() -> dict[str, bool]:
    """ClutchParameters field -> whether it is a MODEL.md 11 sub-model field (has ``off=``)."""
    tree = ast.parse((ROOT / "wetclutch_core" / "parameters.py").read_text(encoding="utf-8"))
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef)
               and n.name == "ClutchParameters")
    fields = {}
    for item in cls.body:
        if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            call = item.value
            has_off = isinstance(call, ast.Call) and any(k.arg == "off" for k in call.keywords)
            fields[item.target.id] = has_off
    return fields


def _input_names() -> set[str]:
    text = (ROOT / "wetclutch_core" / "interface.py").read_text(encoding="utf-8")
    return set(re.findall(r'InputVariable\(\s*"(\w+)"', text))


def _cells(row: str) -> list[str]:
    """The cells of a markdown table row (an escaped \\| stays inside its cell)."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", row.strip().strip("|"))]


def _table_columns(header: str) -> dict[str, list[str]]:
    """{column header: [cells]} of every markdown table in the doc."""
    columns: dict[str, list[str]] = {}
    lines = TEXT.splitlines()
    for k, line in enumerate(lines[:-1]):
        if line.startswith("|") and re.match(r"^\|[-| ]+\|$", lines[k + 1]):
            heads = _cells(line)
            for row in lines[k + 2:]:
                if not row.startswith("|"):
                    break
                cells = _cells(row)
                for head, cell in zip(heads, cells, strict=False):
                    if head == header:
                        columns.setdefault(head, []).append(cell)
    return columns


def test_every_code_reference_names_an_existing_file_and_name():
    refs = CODE_REF.findall(TEXT)
    assert len(refs) > 50, "the document names the code it describes"
    missing = []
    cache: dict[str, dict[str, set[str]]] = {}
    for path, name in refs:
        file = ROOT / path
        if not file.is_file():
            missing.append(f"{path} (no such file)")
            continue
        names = cache.setdefault(path, _module_names(file))
        head, _, attr = name.partition(".")
        if head not in names or (attr and attr not in names[head]):
            missing.append(f"{path}: {name}")
    assert not missing, "docs/MODEL.md names code that does not exist: " + ", ".join(missing)


def test_every_path_named_exists():
    paths = PATH_REF.findall(TEXT)
    assert paths
    missing = [p for p in paths if not (ROOT / p).exists()]
    assert not missing, f"docs/MODEL.md names missing files: {missing}"


def test_every_section_the_code_cites_has_a_heading():
    headings = set(re.findall(r"^## (\d+)\.", TEXT, re.M))
    headings |= set(re.findall(r"^### (\d+[a-i])\.", TEXT, re.M))
    sources = [p for pattern in ("wetclutch_core/**/*.py", "fmu_src/**/*.py", "tests/*.py",
                                 "bench/*.py", "build_fmu.py", "README.md", "docs/*.md",
                                 "wetclutch_core/parameter_sets/*.toml")
               for p in ROOT.glob(pattern) if p != DOC]
    unresolved = set()
    for path in sources:
        for number, letter in CITATION.findall(path.read_text(encoding="utf-8")):
            if number + letter not in headings:
                unresolved.add(f"MODEL.md {number}{letter} ({path.relative_to(ROOT)})")
    assert {str(k) for k in range(1, 12)} <= headings
    assert not unresolved, f"citations without a section in docs/MODEL.md: {sorted(unresolved)}"


def test_parameters_named_in_tables_are_fields_and_every_sub_model_field_is_documented():
    fields = _parameter_fields()
    allowed = set(fields) | _input_names()
    named = set()
    for header in ("parameter", "switch"):
        for cell in _table_columns(header).get(header, []):
            named.update(re.findall(r"`(\w+)`", cell))
    assert named
    unknown = sorted(named - allowed)
    assert not unknown, f"not a ClutchParameters field or an input: {unknown}"
    # every field of the parameter list is in the document, the sub-model ones included
    undocumented = sorted(f for f in fields if f"`{f}`" not in TEXT)
    assert not undocumented, f"fields missing from docs/MODEL.md: {undocumented}"


def test_table1_reference_data_matches_the_paper_table1_set():
    path = ROOT / "docs" / "reference" / "table1_parameters.csv"
    with path.open(encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    toml = ROOT / "wetclutch_core" / "parameter_sets" / "paper_table1.toml"
    values = tomllib.loads(toml.read_text(encoding="utf-8"))["parameters"]
    assert len(rows) == 24  # the rows of the paper's Table 1
    for row in rows:
        value = float(row["value"])
        if row["unit"] == "rpm":
            value *= 2.0 * math.pi / 60.0
        assert math.isclose(values[row["field"]], value, rel_tol=1e-12), row["symbol"]
