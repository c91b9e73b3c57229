"""Shared fixtures of the Python tests: the `shimmer` command to compare with, the reference
data, small clips made by `shimmer simulate`, and readers/writers of the files the command
writes (Middlebury .flo, PNG) in plain numpy, so that the tests need nothing but numpy and
pytest besides the module under test.

The command is `$SHIMMER_BIN`, else `target/release/shimmer`, else `target/debug/shimmer` of
this checkout (build it first: `cargo build --release -p shimmer-cli`).
"""

import os
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]
DATA = ROOT.parent / "shared" / "data"


def shimmer_bin():
    env = os.environ.get("SHIMMER_BIN")
    if env:
        return Path(env)
    for profile in ["release", "debug"]:
        p = ROOT / "target" / profile / "shimmer"
        if p.is_file():
            return p
    pytest.fail("no shimmer binary: build it with `cargo build --release -p shimmer-cli` or set SHIMMER_BIN")


@pytest.fixture(scope="session")
def cli():
    """Runs the `shimmer` command; returns its stdout; a non-zero exit fails the test."""
    exe = shimmer_bin()

    def run(*args):
        p = subprocess.run([str(exe), "--quiet", *map(str, args)], capture_output=True, text=True)
        assert p.returncode == 0, f"shimmer {' '.join(map(str, args))} failed ({p.returncode}): {p.stderr}"
        return p.stdout

    return run


@pytest.fixture(scope="session")
def tiny_clip(cli, tmp_path_factory):
    """`shimmer simulate scene --preset tiny --seed 5`: 24 frames of 96 × 96 with one object."""
    out = tmp_path_factory.mktemp("tiny")
    cli("simulate", "scene", "--preset", "tiny", "--seed", "5", "--out", out)
    return out


@pytest.fixture(scope="session")
def middlebury():
    """The Middlebury Venus pair (420 × 380, 8-bit grey)."""
    d = DATA / "flow" / "middlebury" / "Venus"
    if not (d / "frame10.png").is_file():
        pytest.skip(f"{d}: the shared reference data is absent")
    return d


def read_flo(path):
    """A Middlebury .flo file as float32 (H, W, 2)."""
    raw = Path(path).read_bytes()
    magic, w, h = struct.unpack("<fii", raw[:12])
    assert magic == 202021.25, f"{path}: not a .flo file"
    return np.frombuffer(raw[12:], "<f4").reshape(h, w, 2)


def read_flo_folder(folder):
    """Every .flo of a folder, in name order, as float32 (T, H, W, 2)."""
    files = sorted(Path(folder).glob("*.flo"))
    assert files, f"{folder}: no .flo files"
    return np.stack([read_flo(f) for f in files])


def write_png(path, pixels):
    """A PNG of uint8 or uint16 pixels, (H, W) grey or (H, W, 3) RGB (filter 0, no interlace)."""
    pixels = np.asarray(pixels)
    h, w = pixels.shape[:2]
    colour = 2 if pixels.ndim == 3 else 0
    depth = 16 if pixels.dtype == np.uint16 else 8
    rows = pixels.astype(">u2" if depth == 16 else "u1").reshape(h, -1).tobytes()
    stride = len(rows) // h
    raw = b"".join(b"\0" + rows[r * stride:(r + 1) * stride] for r in range(h))

    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0)
    Path(path).write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
