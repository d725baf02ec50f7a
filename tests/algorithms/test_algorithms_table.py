"""docs/algorithms.md (thesis Table 3) is generated from the code and must match it."""

from __future__ import annotations

from conftest import load_script


def test_docs_algorithms_md_matches_the_declarations():
    module = load_script("algorithms_table")
    assert module.DOC.read_text() == module.render(), (
        "docs/algorithms.md is stale: run .venv/bin/python scripts/algorithms_table.py"
    )
