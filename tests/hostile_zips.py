"""Hostile asset zips, each with the words its refusal must match: names that escape the folder, a
link, a bomb, a header that lies about its size, an encrypted entry, too many files (over a limit
of 10), colliding names, no mesh, not a zip. Every one also holds a good mesh, so only the hostile
part can be why it is refused."""

from __future__ import annotations

import struct
import zipfile
from pathlib import Path

import numpy as np


def _zip_with(path: Path, *entries: tuple[zipfile.ZipInfo | str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("good.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
        for info, data in entries:
            z.writestr(info, data)
    return path


def _link(name: str, target: str) -> tuple[zipfile.ZipInfo, bytes]:
    info = zipfile.ZipInfo(name)
    info.external_attr = (0o120777 << 16) | 0x20
    info.create_system = 3
    return info, target.encode()


def _lying(path: Path) -> Path:
    """A stored entry whose headers declare 1,000 bytes and which holds 300,000."""
    data = np.random.default_rng(0).integers(0, 256, 300_000, dtype=np.uint8).tobytes()
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        z.writestr("good.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
        z.writestr("texture.png", data)
    raw = bytearray(path.read_bytes())
    local = raw.find(b"texture.png")  # the name follows the local header (30 bytes) ...
    central = raw.find(b"texture.png", local + 1)  # ... and the central directory entry (46)
    struct.pack_into("<I", raw, local - 30 + 22, 1000)
    struct.pack_into("<I", raw, central - 46 + 24, 1000)
    path.write_bytes(bytes(raw))
    return path


def _encrypted(path: Path) -> Path:
    _zip_with(path)
    raw = bytearray(path.read_bytes())
    for signature, offset in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):
        at = raw.find(signature)
        struct.pack_into("<H", raw, at + offset, struct.unpack_from("<H", raw, at + offset)[0] | 1)
    path.write_bytes(bytes(raw))
    return path


def snapshot(root: Path) -> list[tuple[str, int]]:
    """Every path under ``root`` with its size (-1 for a folder): take it before, compare after."""
    return sorted(
        (str(p.relative_to(root)), p.stat().st_size if p.is_file() else -1) for p in root.rglob("*")
    )


HOSTILE_ZIPS = {
    "escape": (lambda p: _zip_with(p, ("../../evil.obj", b"x")), r"'\.\./\.\./evil\.obj' points outside"),
    "absolute": (lambda p: _zip_with(p, ("/etc/evil.obj", b"x")), r"'/etc/evil\.obj' points outside"),
    "backslash escape": (lambda p: _zip_with(p, ("..\\evil.obj", b"x")), r"points outside"),
    "drive letter": (lambda p: _zip_with(p, ("C:/evil.obj", b"x")), r"points outside"),
    "link": (lambda p: _zip_with(p, _link("textures/base.png", "/etc/passwd")), r"is a link"),
    "bomb": (lambda p: _zip_with(p, ("big.bin", b"\0" * (64 << 20))), r"more than 200 to 1: a zip bomb"),
    "lying header": (_lying, r"'texture\.png' (does not unpack|unpacks to more than it declares)"),
    "encrypted": (_encrypted, r"is encrypted"),
    "too many files": (
        lambda p: _zip_with(p, *[(f"t{i}.png", b"x") for i in range(12)]),
        r"more than 10 files",
    ),
    "collision": (lambda p: _zip_with(p, ("GOOD.OBJ", b"x")), r"two entries are named 'GOOD\.OBJ'"),
    "file and folder": (lambda p: _zip_with(p, ("good.obj/x.png", b"x")), r"is both a file and a folder"),
    "name too long": (
        lambda p: _zip_with(p, ("x" * 300 + ".png", b"x")),
        r"cannot be written \(File name too long\)",
    ),
    "no mesh": (lambda p: _zip_only(p, ("readme.txt", b"hi")), r"holds no mesh"),
    "not a zip": (lambda p: p.write_bytes(b"PK\x03\x04 not really") and p, r"is not a zip file"),
}


def _zip_only(path: Path, *entries: tuple[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, data in entries:
            z.writestr(name, data)
    return path
