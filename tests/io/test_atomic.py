"""write_png: a complete PNG or nothing new (a failing savefig leaves the previous file untouched)."""

import pytest
from matplotlib.figure import Figure

from sempnbv_cli.io.atomic import remove_stale_temps, write_png, write_text


def test_png_is_written_and_a_failed_save_keeps_the_old_file(tmp_path):
    fig = Figure(figsize=(2, 1))
    fig.add_subplot().plot([0, 1], [1, 0])
    out = write_png(tmp_path / "sub" / "fig.png", fig, dpi=50)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"

    class Broken:
        def savefig(self, *args, **kwargs):
            raise RuntimeError("renderer crashed")

    with pytest.raises(RuntimeError):
        write_png(out, Broken())
    assert out.read_bytes() == data
    assert [p.name for p in out.parent.iterdir()] == ["fig.png"]            # no temporary file left behind


def test_stale_temporaries_of_a_killed_writer_are_removed(tmp_path):
    out = write_text(tmp_path / "completion.h5", "done")
    stale = [tmp_path / ".completion.h5.k2j3.tmp", tmp_path / ".steps.csv.x9.tmp"]
    for p in stale:
        p.write_text("half")
    (tmp_path / "notes.tmp").write_text("not ours")
    assert remove_stale_temps(tmp_path, ["completion.h5"]) == [stale[0]]
    assert remove_stale_temps(tmp_path) == [stale[1]]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["completion.h5", "notes.tmp"] and out.read_text() == "done"
