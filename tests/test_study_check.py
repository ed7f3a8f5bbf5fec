"""The committed study regenerates from the repository: two scenes of the conrod, re-scored equal."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import study_check  # noqa: E402


def test_the_committed_conrod_study_rescores_equal_on_regenerated_scenes(tmp_path, monkeypatch, capsys):
    # ./dev.sh study --check --parts conrod --scenes 0:2: generate scenes 0 and 1 again, score every
    # committed CSV of results/conrod on them, compare with the committed per-scene counts.
    monkeypatch.chdir(ROOT)
    code = study_check.main(["--parts", "conrod", "--scenes", "0:2"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert out.count("2 scenes equal") == 6  # ppf, ppf-opencv, fgr, each with and without ICP
