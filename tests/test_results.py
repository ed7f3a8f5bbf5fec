"""Reading BOP results CSVs a block at a time: the same rows as at once, errors at their file line."""

import numpy as np
import pytest

from binsim.errors import UsageError
from evaluate import results

HEAD = "scene_id,im_id,obj_id,score,R,t,time"
EYE = "1 0 0 0 1 0 0 0 1"


def _lines():
    rows = [HEAD]
    for i in range(10):
        rows.append(f"{i % 3},0,1,{0.1 * i},{EYE},{i} 0 500,0.25")
    rows[4] = "0,0,1,0.3,1 0 0 0 1 0 0 0,0 0 500,0.25"  # 8 numbers in R: an invalid pose, kept
    rows[6] = "2,0,1"  # the row ends after its ids
    rows.insert(8, "")  # a blank line is skipped
    return rows


def _same(a, b):
    keys = ["scene_id", "im_id", "obj_id", "score", "time"]
    assert all(sorted(r) == sorted(keys + ["T"]) for r in a + b)
    assert np.array_equal(np.array([[r[k] for k in keys] for r in a]), np.array([[r[k] for k in keys] for r in b]),
                          equal_nan=True)
    assert np.array_equal(np.array([r["T"] for r in a]), np.array([r["T"] for r in b]), equal_nan=True)


@pytest.mark.parametrize("block", [1, 3, 10, 50_000])
def test_blocks_give_the_rows_read_at_once(tmp_path, monkeypatch, block):
    path = tmp_path / "x_conrod-test.csv"
    path.write_text("\n".join(_lines()) + "\n")
    whole = results.read_bop_csv(path)
    monkeypatch.setattr(results, "_BLOCK_ROWS", block)
    _same(results.read_bop_csv(path), whole)
    assert len(whole) == 10 and [r["scene_id"] for r in whole] == [i % 3 for i in range(10)]
    assert np.isnan(whole[3]["T"]).all() and np.isnan(whole[5]["score"]) and np.isnan(whole[5]["T"]).all()
    assert np.array_equal(whole[9]["T"][:3, 3], [0.009, 0.0, 0.5])  # mm in the file, metres read


def test_a_bad_id_in_a_later_block_names_its_line_in_the_file(tmp_path, monkeypatch):
    lines = _lines()
    lines.insert(11, f"two,0,1,1.0,{EYE},0 0 500,0.25")  # line 12 of the file, after the blank line 9
    path = tmp_path / "x_conrod-test.csv"
    path.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(results, "_BLOCK_ROWS", 3)
    with pytest.raises(UsageError, match=r"line 12\b.*'two'|'two'.*line 12\b"):
        results.read_bop_csv(path)
