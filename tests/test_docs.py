"""The docs describe the code as it is: every path, module, command and flag they name exists, every table
row has its header's cells, and no paragraph is said twice (scripts/check_docs.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_docs_name_what_exists_and_say_each_thing_once(capsys):
    spec = importlib.util.spec_from_file_location("check_docs", ROOT / "scripts" / "check_docs.py")
    check_docs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(check_docs)
    assert check_docs.main([]) == 0, capsys.readouterr().out
