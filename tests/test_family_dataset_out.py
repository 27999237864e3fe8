"""``dataset --family`` makes ``--out`` only when it has something to write: a draw that fails leaves no folder (it
used to leave an empty one), an existing folder is kept as it was, and a good build still writes its files."""

from __future__ import annotations

from pathlib import Path

import pytest

from gan_transfer.cli import main

#: a FrozenLake family whose layouts are of the wrong size: its first draw fails
WRONG_SIZE = ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
              "class Fam(FrozenLakeFamily):\n    name = 'WrongSize'\n    sizes = (4, 8)\n"
              "    def generate(self, size, seed):\n        return ('SFFF', 'FHFH', 'FFFH', 'HFFG')\n")


@pytest.mark.parametrize("where", ["new", "nested"])
def test_a_failed_draw_leaves_no_folder(where: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "fam.py").write_text(WRONG_SIZE)
    out = tmp_path / "ds" if where == "new" else tmp_path / "a" / "b" / "ds"
    rc = main(["dataset", "--family", f"{tmp_path / 'fam.py'}:Fam", "--size", "8", "--n-layouts", "3",
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "expected 8 x 8" in err and "Traceback" not in err, err
    assert not out.exists() and not (tmp_path / "a").exists()


def test_a_failed_draw_keeps_an_existing_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "fam.py").write_text(WRONG_SIZE)
    out = tmp_path / "ds"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["dataset", "--family", f"{tmp_path / 'fam.py'}:Fam", "--size", "8", "--n-layouts", "3",
                 "--out", str(out)]) == 2
    capsys.readouterr()
    assert sorted(p.name for p in out.iterdir() if p.name != ".gan-transfer.lock") == ["notes.txt"]


def test_a_good_build_writes_its_files(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "good.py").write_text("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
                                      "class Fam(FrozenLakeFamily):\n    name = 'GoodLake'\n")
    out = tmp_path / "x" / "ds"
    assert main(["dataset", "--family", f"{tmp_path / 'good.py'}:Fam", "--size", "4", "--n-layouts", "2",
                 "--masks-per-layout", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert (out / "dataset.npz").is_file() and (out / "dataset.json").is_file()
