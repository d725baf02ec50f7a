"""docs/algorithms.md (thesis Table 3) is generated from the code and must match it."""

from __future__ import annotations

import importlib.util

from conftest import ROOT


def test_docs_algorithms_md_matches_the_declarations():
    spec = importlib.util.spec_from_file_location("algorithms_table", ROOT / "scripts" / "algorithms_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.DOC.read_text() == module.render(), "docs/algorithms.md is stale: run .venv/bin/python scripts/algorithms_table.py"
