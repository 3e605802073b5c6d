"""``hnerf export``: each format written where --out says (complete, atomically), the web format
as a folder or a zip; bad input gives one line on stderr, exit code 2 and nothing written."""

from __future__ import annotations

import json
import zipfile

import pytest

from heritage_nerf.cli.main import main


@pytest.fixture
def inputs(tmp_path, metadata, annotations):
    (tmp_path / "meta.json").write_text(json.dumps(metadata))
    (tmp_path / "notes.json").write_text(json.dumps(annotations))
    return tmp_path / "meta.json", tmp_path / "notes.json"


def test_each_format_is_written(export_asset, tmp_path, inputs, capsys):
    meta, notes = inputs
    assert main(["export", str(export_asset), "--format", "mobilenerf", "--out", str(tmp_path / "mn")]) == 0
    assert (tmp_path / "mn" / "export.json").is_file() and (tmp_path / "mn" / "shape0.obj").is_file()
    assert main(["export", str(export_asset), "--format", "glb", "--out", str(tmp_path / "m.glb"),
                 "--metadata", str(meta)]) == 0
    assert (tmp_path / "m.glb").read_bytes()[:4] == b"glTF"
    assert main(["export", str(export_asset), "--format", "web", "--out", str(tmp_path / "site"),
                 "--metadata", str(meta), "--annotations", str(notes)]) == 0
    assert json.loads((tmp_path / "site" / "annotations.json").read_text())[0]["title"] == "Bucket"
    assert main(["export", str(export_asset), "--format", "web", "--out", str(tmp_path / "site.zip")]) == 0
    names = zipfile.ZipFile(tmp_path / "site.zip").namelist()
    assert "index.html" in names and "asset/manifest.json" in names
    out = capsys.readouterr().out
    assert out.count("exported") == 4 and "http.server" in out
    assert not list(tmp_path.glob("*.tmp-*")) and not list(tmp_path.glob(".*.tmp"))


def _fails(argv, capsys, match: str):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("hnerf export: error:") and match in err, err


def test_bad_input_is_one_line_and_writes_nothing(export_asset, tmp_path, inputs, capsys):
    meta, _ = inputs
    a = str(export_asset)
    _fails(["export", str(tmp_path / "nope"), "--format", "glb", "--out", str(tmp_path / "x.glb")], capsys,
           "not a directory")
    _fails(["export", a, "--format", "glb", "--out", str(tmp_path / "x.obj")], capsys, ".glb")
    _fails(["export", a, "--format", "web", "--out", str(tmp_path / "w"), "--annotations", str(meta)], capsys,
           "JSON list")
    _fails(["export", a, "--format", "mobilenerf", "--out", str(tmp_path / "m"), "--up", "sideways"], capsys,
           "--up")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["meta.json", "notes.json"]
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "keep.txt").write_text("mine")
    _fails(["export", a, "--format", "mobilenerf", "--out", str(tmp_path / "m")], capsys, "--force")
    assert [p.name for p in (tmp_path / "m").iterdir()] == ["keep.txt"]
    assert main(["export", a, "--format", "mobilenerf", "--out", str(tmp_path / "m"), "--force"]) == 0
    assert not (tmp_path / "m" / "keep.txt").exists() and (tmp_path / "m" / "mlp.json").is_file()
