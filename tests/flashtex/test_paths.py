"""flashtex.core.paths: user-given file names kept inside their folder, listing and digests."""

import os

import pytest

from flashtex.core.paths import PathError, file_digest, list_files, resolve_inside


@pytest.fixture
def folder(tmp_path):
    """input/ with a file, a sub-folder, and a secret file beside input/ (outside it)."""
    root = tmp_path / "input"
    (root / "meshes").mkdir(parents=True)
    (root / "a.glb").write_bytes(b"a")
    (root / "meshes" / "b.obj").write_bytes(b"b")
    (tmp_path / "secret.txt").write_text("outside")
    return root


def test_resolves_names_inside_the_folder(folder):
    assert resolve_inside(folder, "a.glb") == os.path.realpath(folder / "a.glb")
    assert resolve_inside(str(folder), "meshes/b.obj") == os.path.realpath(folder / "meshes" / "b.obj")
    # ".." that stays inside is fine, and so is a name that does not exist (yet).
    assert resolve_inside(folder, "meshes/../a.glb") == os.path.realpath(folder / "a.glb")
    assert resolve_inside(folder, "new/c.glb") == os.path.realpath(folder / "new" / "c.glb")


@pytest.mark.parametrize("name", ["../secret.txt", "meshes/../../secret.txt", "..", "../input2/x.glb"])
def test_refuses_dot_dot_escapes(folder, name):
    with pytest.raises(PathError, match="points outside the folder") as info:
        resolve_inside(folder, name)
    assert repr(name) in str(info.value)


def test_a_sibling_with_the_folders_name_as_prefix_is_outside(folder):
    # "input2" starts with "input": a string-prefix check would let it through.
    (folder.parent / "input2").mkdir()
    with pytest.raises(PathError, match="outside"):
        resolve_inside(folder, "../input2/x.glb")


def test_refuses_absolute_paths(folder):
    inside = str(folder / "a.glb")  # absolute, even though it is inside
    for name in (inside, str(folder.parent / "secret.txt"), "/etc/passwd"):
        with pytest.raises(PathError, match="is an absolute path; give a path relative to the folder"):
            resolve_inside(folder, name)


def test_refuses_symlinks_that_leave_the_folder(folder):
    (folder / "link.txt").symlink_to(folder.parent / "secret.txt")
    (folder / "out").symlink_to(folder.parent, target_is_directory=True)
    for name in ("link.txt", "out/secret.txt", "out"):
        with pytest.raises(PathError, match="points outside the folder"):
            resolve_inside(folder, name)
    # A link that stays inside is followed to its target.
    (folder / "inner.glb").symlink_to(folder / "a.glb")
    assert resolve_inside(folder, "inner.glb") == os.path.realpath(folder / "a.glb")


def test_a_linked_root_is_resolved_first(folder, tmp_path):
    link = tmp_path / "input_link"
    link.symlink_to(folder, target_is_directory=True)
    assert resolve_inside(link, "a.glb") == os.path.realpath(folder / "a.glb")
    with pytest.raises(PathError):
        resolve_inside(link, "../secret.txt")


def test_path_error_is_a_value_error():
    assert issubclass(PathError, ValueError)


def test_list_files_filters_by_extension_sorted_relative(folder):
    (folder / "meshes" / "C.GLB").write_bytes(b"c")  # extensions match whatever the case
    (folder / "notes.txt").write_text("x")
    (folder / "glb").write_text("no extension")
    (folder / "x.glb.bak").write_text("x")
    assert list_files(folder, (".glb", ".obj")) == ["a.glb", "meshes/C.GLB", "meshes/b.obj"]
    assert list_files(str(folder), (".glb",)) == ["a.glb", "meshes/C.GLB"]
    assert list_files(folder, (".hdr",)) == []


def test_list_files_skips_hidden_folders_but_not_hidden_files(folder):
    (folder / ".cache").mkdir()
    (folder / ".cache" / "x.glb").write_bytes(b"x")
    (folder / ".hidden.glb").write_bytes(b"x")
    assert list_files(folder, (".glb",)) == [".hidden.glb", "a.glb"]


def test_list_files_of_a_missing_folder_is_empty(tmp_path):
    assert list_files(tmp_path / "nope", (".glb",)) == []


def test_file_digest_is_sha256_and_follows_the_content(tmp_path):
    f = tmp_path / "f.bin"
    f.write_bytes(b"")
    assert file_digest(f) == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
    f.write_bytes(b"abc")
    assert file_digest(f) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    f.write_bytes(b"abd")
    assert file_digest(f) != "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    # The same content under another name has the same digest; the name plays no part.
    g = tmp_path / "g.bin"
    g.write_bytes(b"abc")
    assert file_digest(str(g)) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"


def test_file_digest_reads_in_chunks(tmp_path):
    f = tmp_path / "f.bin"
    data = bytes(range(256)) * 41  # not a multiple of the chunk
    f.write_bytes(data)
    whole = file_digest(f)
    assert file_digest(f, chunk=7) == whole == file_digest(f, chunk=1 << 20)
    f.write_bytes(data[:-1] + b"\x00")  # the last byte alone changes
    assert file_digest(f, chunk=7) != whole


def test_file_digest_of_a_missing_file_raises(tmp_path):
    with pytest.raises(FileNotFoundError):
        file_digest(tmp_path / "nope.bin")


def test_an_atomic_write_that_fails_keeps_the_old_file_and_leaves_no_part(tmp_path, monkeypatch):
    from flashtex.core import paths

    target = tmp_path / "result.glb"
    paths.write_file_atomic(target, b"first")
    assert target.read_bytes() == b"first"

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(paths.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        paths.write_file_atomic(target, b"second")
    assert target.read_bytes() == b"first" and sorted(p.name for p in tmp_path.iterdir()) == ["result.glb"]
