"""workbench.core.fsio: files are created and replaced without following a planted link."""

from __future__ import annotations

import os

import pytest

from workbench.core import fsio


def test_replace_file_replaces_a_link_not_its_target(tmp_path):
    target = tmp_path / "victim.txt"
    target.write_text("precious")
    folder = tmp_path / "runs"
    folder.mkdir()
    (folder / "status.json").symlink_to(target)
    fsio.replace_file(folder / "status.json", b"{}\n")
    assert target.read_text() == "precious"
    assert not fsio.is_link(folder / "status.json")
    assert (folder / "status.json").read_bytes() == b"{}\n"


def test_a_link_planted_at_the_temporary_name_is_removed_not_followed(tmp_path):
    target = tmp_path / "victim.txt"
    target.write_text("precious")
    (tmp_path / "metrics.json.tmp").symlink_to(target)
    fsio.replace_file(tmp_path / "metrics.json", b"[]", sync=False)
    assert target.read_text() == "precious"
    assert (tmp_path / "metrics.json").read_bytes() == b"[]"
    assert not (tmp_path / "metrics.json.tmp").exists()


def test_open_nofollow_refuses_a_link_and_leaves_the_target(tmp_path):
    target = tmp_path / "victim.txt"
    target.write_text("precious")
    (tmp_path / "lock.json").symlink_to(target)
    with pytest.raises(fsio.LinkRefused):
        fsio.open_nofollow(tmp_path / "lock.json", os.O_RDWR | os.O_CREAT | os.O_TRUNC)
    assert target.read_text() == "precious"


def test_open_nofollow_refuses_a_fifo(tmp_path):
    os.mkfifo(tmp_path / "lock.json")
    with pytest.raises(fsio.LinkRefused):
        fsio.open_nofollow(tmp_path / "lock.json", os.O_RDWR | os.O_CREAT)


def test_refuse_links(tmp_path):
    (tmp_path / "a.json").write_text("{}")
    fsio.refuse_links(tmp_path)
    (tmp_path / "b.json").symlink_to(tmp_path / "a.json")
    with pytest.raises(fsio.LinkRefused, match="b.json"):
        fsio.refuse_links(tmp_path)
    fsio.refuse_links(tmp_path, ["a.json", "missing.json"])


@pytest.mark.parametrize("name", ["../x", "/etc/passwd", "a/../../x", "", " "])
def test_inside_refuses_names_that_leave_the_folder(tmp_path, name):
    with pytest.raises(ValueError):
        fsio.inside(tmp_path, name)


def test_inside_refuses_a_link_that_points_out(tmp_path):
    (tmp_path / "out").symlink_to("/tmp")
    with pytest.raises(ValueError):
        fsio.inside(tmp_path, "out/x")
    assert fsio.inside(tmp_path, "sub/x.png") == tmp_path / "sub" / "x.png"
