"""Reading a CSV table as data, strictly: the one reader of the tables ``ewip stats`` and ``ewip claims`` take.

What it accepts: UTF-8 with or without a byte-order mark, LF or CRLF line ends. What it refuses, with a
``ValueError`` naming the file and the line: a header with a column given twice or a blank one (a second
``success`` column would silently take the first one's place), a row with more or fewer fields than the
header, a field that spans lines (a quoted newline), text that is not UTF-8, and what the csv module
itself cannot parse. The values are left as strings: what a column must hold is its reader's check.
"""

from __future__ import annotations

import csv
from pathlib import Path

__all__ = ["read_table"]


def read_table(path: str | Path, what: str = "table") -> tuple[list[str], list[tuple[int, dict[str, str]]]]:
    """The header of the CSV at ``path`` and its rows as ``(line, row)`` pairs, ``line`` the row's line
    number in the file (the header is line 1). ``FileNotFoundError`` names ``what`` and the file; every other error
    is a ``ValueError`` naming the file and, where it has one, the line."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    rows: list[tuple[int, dict[str, str]]] = []
    line = 1
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:   # -sig: a byte-order mark is not a column
            reader = csv.reader(f, strict=True)
            header = next(reader, None)
            if header is None:
                raise ValueError(f"{path}: empty (no header line)")
            _check_header(header, path)
            while True:
                line = reader.line_num + 1        # the line the next record starts on
                try:
                    fields = next(reader)
                except StopIteration:
                    break
                if reader.line_num != line:
                    raise ValueError(f"{path}, line {line}: a field spans lines {line}-{reader.line_num} "
                                     "(a quoted newline); a table's fields are single-line")
                if not fields:
                    continue                      # a blank line
                if len(fields) != len(header):
                    raise ValueError(f"{path}, line {line}: {len(fields)} fields, the header has {len(header)}")
                rows.append((line, dict(zip(header, fields))))
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    except csv.Error as err:
        raise ValueError(f"{path}, line {line}: not valid CSV: {err}") from None
    return header, rows


def _check_header(header: list[str], path: Path) -> None:
    blank = [i + 1 for i, name in enumerate(header) if not name.strip()]
    if blank:
        raise ValueError(f"{path}, line 1: column(s) {blank} have no name")
    twice = sorted({name for name in header if header.count(name) > 1})
    if twice:
        raise ValueError(f"{path}, line 1: column(s) {twice} appear more than once; each column once")
