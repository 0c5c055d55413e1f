"""The tables `ewip stats` and `ewip claims` read are data, read strictly (issue 31, section 5): each fault planted
in a good table, and the command's exit code and message checked."""

import csv
from pathlib import Path

import pytest

from ewip_bullet import statistics as st
from ewip_bullet.cli import main as ewip
from ewip_bullet.evaluation.claims import read_csv

ROOT = Path(__file__).resolve().parents[1]


def _table(tmp_path: Path) -> Path:
    """A good episode table: variant A succeeds in every episode, B in none."""
    rows = [{"protocol": "paper", "config": "tuned", "variant": v, "seed": s, "episode": e, "reference": "paper",
             "rms_x_error": 0.1 + 0.01 * e + 0.003 * s, "final_x_error": 0.01 if v == "A" else 0.5,
             "success": int(v == "A"), "fell": 0, "energy": 1.0, "smoothness": 0.01, "max_abs_theta_final_hold": 0.01,
             "max_x_dot": 0.5, "settle_time": 7.0}
            for v in ("A", "B") for s in range(3) for e in range(2)]
    path = tmp_path / "episodes.csv"
    st.write_table(rows, path, st.EPISODE_FIELDS)
    return path


def _stats(tmp_path: Path, table: Path, *more: str) -> int:
    return ewip(["stats", str(table), "--out", str(tmp_path / "stats.csv"), "--figure", str(tmp_path / "stats.png"),
                 "--reps", "100", *more])


def _success_rates(tmp_path: Path) -> dict[str, float]:
    with open(tmp_path / "stats.csv", newline="") as f:
        return {r["variant"]: float(r["iqm"]) for r in csv.DictReader(f) if r["metric"] == "success_rate"}


def _rewrite(path: Path, edit) -> Path:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(edit(lines)) + "\n")
    return path


def test_a_second_success_column_is_refused_by_stats_and_claims(tmp_path, capsys):
    table = _rewrite(_table(tmp_path), lambda lines: [lines[0] + ",success"] + [ln + ",0" for ln in lines[1:]])
    assert _stats(tmp_path, table) == 2
    err = capsys.readouterr().err
    assert f"{table}, line 1" in err and "['success'] appear more than once" in err
    assert not (tmp_path / "stats.csv").exists()
    assert ewip(["claims", "--episodes", str(table), "--out", str(tmp_path / "claims.md")]) == 2
    assert "['success'] appear more than once" in capsys.readouterr().err


def test_a_second_column_in_a_claims_input_is_refused(tmp_path, capsys):
    similarity = tmp_path / "similarity.csv"
    text = (ROOT / "docs/data/torque_map_similarity.csv").read_text().splitlines()
    similarity.write_text("\n".join([text[0] + ",correlation"] + [ln + ",1.0" for ln in text[1:]]) + "\n")
    assert ewip(["claims", "--episodes", str(ROOT / "docs/data/shipped_episodes.csv"), "--similarity", str(similarity),
                 "--out", str(tmp_path / "claims.md")]) == 2
    assert f"{similarity}, line 1: column(s) ['correlation'] appear more than once" in capsys.readouterr().err


def test_a_bom_and_crlf_table_reads_as_the_plain_one(tmp_path):
    plain = _table(tmp_path)
    assert _stats(tmp_path, plain) == 0
    expected = _success_rates(tmp_path)
    assert expected == {"A": 1.0, "B": 0.0}
    windows = tmp_path / "windows.csv"
    windows.write_bytes(b"\xef\xbb\xbf" + plain.read_text().replace("\r\n", "\n").replace("\n", "\r\n").encode())
    assert _stats(tmp_path, windows, "--force") == 0
    assert _success_rates(tmp_path) == expected
    assert read_csv(windows) == read_csv(plain)   # the claims' reader too


def test_a_short_row_names_its_file_and_line(tmp_path, capsys):
    table = _rewrite(_table(tmp_path), lambda lines: lines[:3] + [lines[3].rsplit(",", 1)[0]] + lines[4:])
    assert _stats(tmp_path, table) == 2
    assert f"{table}, line 4: 16 fields, the header has 17" in capsys.readouterr().err


def test_a_quoted_newline_names_its_file_and_line(tmp_path, capsys):
    def quoted(lines):
        head, rest = lines[2].split(",", 1)
        return lines[:2] + [f'"{head}\nmore",{rest}'] + lines[3:]

    table = _rewrite(_table(tmp_path), quoted)
    assert _stats(tmp_path, table) == 2
    assert f"{table}, line 3: a field spans lines 3-4" in capsys.readouterr().err


def test_a_success_beyond_the_tolerance_is_refused(tmp_path, capsys):
    rows = list(csv.DictReader(open(_table(tmp_path), newline="")))
    rows[4]["final_x_error"] = "1.5"          # variant A, success 1
    table = tmp_path / "liar.csv"
    st.write_table(rows, table, st.EPISODE_FIELDS)
    assert _stats(tmp_path, table) == 2
    assert f"{table}, line 6: success 1 with final_x_error 1.5 m" in capsys.readouterr().err
    rows[4]["final_x_error"], rows[4]["fell"] = "0.01", "1"
    st.write_table(rows, table, st.EPISODE_FIELDS)
    assert _stats(tmp_path, table) == 2
    assert "success 1 with fell 1" in capsys.readouterr().err
