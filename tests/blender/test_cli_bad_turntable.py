"""The turntable command on the bad-input corpus: one error line, exit 2, no frame rendered."""

from __future__ import annotations

import pytest

from simplex_addon import cli
from tests.conftest import REPO

BAD = REPO / "tests" / "data" / "bad"
MESHES = sorted(p for p in BAD.iterdir() if p.suffix in (".obj", ".ply"))


@pytest.mark.parametrize("bad", MESHES, ids=[p.name for p in MESHES])
def test_turntable_of_a_bad_file_is_one_error_and_no_frames(bad, tmp_path, capfd):
    out = tmp_path / "frames"
    code = cli.main(["-q", "turntable", str(bad), str(out), "--frames", "2", "--resolution", "32x32",
                     "--contact-sheet", str(tmp_path / "sheet.png")])
    err = capfd.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    frames = list(out.glob("*.png")) if out.exists() else []
    assert frames == [] and not (tmp_path / "sheet.png").exists()
