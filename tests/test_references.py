"""The references travel with the package: docstrings and docs cite docs/references.md, never a file
outside the repository (issue 14, item 6).

Fails if a tracked .py or .md file under hydro_env/, monitors/, evaluate/, train/, docs/, tests/ or
README.md names the project's external notes or a machine path. tests/test_validation.py is the one
exception: it cross-checks ``evaluate.model.validate.ROWS`` against the external VALIDATION.md when that
file exists beside the checkout. docs/references.md may say that such notes exist, not where.
Also checks that every ``docs/references.md#anchor`` cited anywhere is an anchor of that page.
"""
import os
import re
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCOPES = ("hydro_env/", "monitors/", "evaluate/", "train/", "docs/", "tests/")
TOP_FILES = ("README.md",)
FORBIDDEN = ("MODEL_NOTES", "ANCHORS.md", "/work/", "shared/reference")
ALLOWED = {"tests/test_validation.py", "tests/test_references.py"}
CITE = re.compile(r"docs/references\.md#([A-Za-z0-9_-]+)")


def _files():
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
        paths = out.splitlines()
    except (OSError, subprocess.CalledProcessError):  # not a git checkout (an sdist): walk instead
        paths = [os.path.relpath(os.path.join(d, f), ROOT).replace(os.sep, "/")
                 for d, _dirs, files in os.walk(ROOT) if "/." not in d.replace(os.sep, "/")
                 for f in files]
    return sorted(p for p in paths if p.endswith((".py", ".md"))
                  and (p.startswith(SCOPES) or p in TOP_FILES) and os.path.exists(os.path.join(ROOT, p)))


FILES = _files()


def test_files_found():
    assert "docs/references.md" in FILES and "hydro_env/params.py" in FILES


@pytest.mark.parametrize("path", [p for p in FILES if p not in ALLOWED])
def test_no_reference_outside_the_repository(path):
    text = open(os.path.join(ROOT, path), encoding="utf-8").read()
    hits = [(n, w) for n, line in enumerate(text.splitlines(), 1) for w in FORBIDDEN if w in line]
    assert not hits, f"{path} cites files outside the repository (use docs/references.md): {hits}"


def test_cited_anchors_exist():
    page = open(os.path.join(ROOT, "docs", "references.md"), encoding="utf-8").read()
    anchors = set(re.findall(r'<a id="([A-Za-z0-9_-]+)"></a>', page))
    missing = []
    for path in FILES:
        if path == "tests/test_references.py":  # this file names the pattern, not an anchor
            continue
        text = open(os.path.join(ROOT, path), encoding="utf-8").read()
        missing += [(path, a) for a in CITE.findall(text) if a not in anchors]
    assert not missing, f"citations of anchors that docs/references.md does not define: {missing}"
