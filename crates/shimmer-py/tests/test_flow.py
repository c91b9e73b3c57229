"""`shimmer.flow` and `shimmer.flow_sequence` against `shimmer flow` on the same frames.

Tolerance: none. The module calls the library function the command calls
(`shimmer::flow::sequence_flow`), whose results do not depend on the thread count, on the same
grey levels (`shimmer::io::grey_levels` converts numpy samples as the PNG reader converts a
file's), so every field must equal the command's `.flo` bit for bit.
"""

import numpy as np
import pytest

import shimmer
from conftest import read_flo, read_flo_folder, write_png


def test_flow_on_a_middlebury_pair_equals_the_command_bit_for_bit(cli, middlebury, tmp_path):
    cli("flow", middlebury, "--out", tmp_path / "run")
    expected = read_flo(tmp_path / "run" / "flow" / "000001.flo")
    frames = shimmer.read_frames(middlebury)  # frame10.png, frame11.png
    assert frames.shape == (2, 380, 420) and frames.dtype == np.float32
    as_read = shimmer.flow(frames[0], frames[1])
    assert as_read.shape == (380, 420, 2) and as_read.dtype == np.float32
    assert np.array_equal(as_read, expected)
    # The same pair as 8-bit samples (the PNGs hold whole grey levels, exact in float32).
    u8 = frames.astype(np.uint8)
    assert np.array_equal(u8.astype(np.float32), frames)
    assert np.array_equal(shimmer.flow(u8[0], u8[1]), expected)


@pytest.mark.parametrize("kind", ["uint16", "rgb8", "rgb16"])
def test_uint16_and_colour_frames_are_read_as_the_command_reads_files(cli, tiny_clip, tmp_path, kind):
    # Frames written as 16-bit grey or RGB PNGs: shimmer.flow on the arrays must equal
    # shimmer flow on the files (16-bit samples divided by 257, colour to Rec. 601 luma).
    grey = shimmer.read_frames(tiny_clip / "frames", frames=(0, 2)).astype(np.uint8)
    rng = np.random.default_rng(3)
    if kind == "uint16":
        frames = grey.astype(np.uint16) * 257 + rng.integers(0, 257, grey.shape, dtype=np.uint16)
    else:
        rgb = np.stack([grey, np.roll(grey, 3, axis=2), 255 - grey], axis=-1)
        frames = rgb if kind == "rgb8" else rgb.astype(np.uint16) * 250
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, f in enumerate(frames):
        write_png(folder / f"{k:06d}.png", f)
    cli("flow", folder, "--out", tmp_path / "run", "--method", "hs")
    expected = read_flo(tmp_path / "run" / "flow" / "000001.flo")
    assert np.array_equal(shimmer.flow(frames[0], frames[1], method="hs"), expected)


def test_flow_sequence_equals_the_command_with_parameters(cli, tiny_clip, tmp_path):
    cli("flow", tiny_clip / "frames", "--frames", "0:6", "--out", tmp_path / "run", "--lambda", "0.1", "--warps", "3")
    expected = read_flo_folder(tmp_path / "run" / "flow")
    frames = shimmer.read_frames(tiny_clip / "frames", frames="0:6")
    got = shimmer.flow_sequence(frames, lam=0.1, warps=3)
    assert got.shape == (5, 96, 96, 2) and got.dtype == np.float32
    assert np.array_equal(got, expected)
    # A list of frames is the same input as the stacked array; `lambda` is `lam`'s long name.
    assert np.array_equal(shimmer.flow_sequence(list(frames), **{"lambda": 0.1, "warps": 3}), expected)


def test_dis_presets_and_parameters_reach_the_solver(cli, tiny_clip, tmp_path):
    cli("flow", tiny_clip / "frames", "--frames", "0:2", "--out", tmp_path / "run", "--method", "dis", "--dis-preset", "medium")
    expected = read_flo(tmp_path / "run" / "flow" / "000001.flo")
    frames = shimmer.read_frames(tiny_clip / "frames", frames="0:2")
    assert np.array_equal(shimmer.flow(frames[0], frames[1], method="dis", preset="medium"), expected)
    assert not np.array_equal(shimmer.flow(frames[0], frames[1], method="dis", preset="ultrafast"), expected)


def test_identical_frames_give_zero_flow():
    # Zero motion gives exactly zero flow (the data term vanishes everywhere).
    frame = np.tile(np.arange(64, dtype=np.float32), (48, 1)) * 3.0
    assert not np.any(shimmer.flow(frame, frame))


def test_bad_frames_and_parameters_raise_value_error_naming_what_is_wrong():
    a = np.zeros((32, 40), np.float32)
    with pytest.raises(ValueError, match=r"frame 1 is 40×33 pixels, but frame 0 is 40×32"):
        shimmer.flow(a, np.zeros((33, 40), np.float32))
    with pytest.raises(ValueError, match=r"frames are 8×8 pixels; flow needs at least 16×16"):
        shimmer.flow(np.zeros((8, 8), np.uint8), np.zeros((8, 8), np.uint8))
    with pytest.raises(ValueError, match=r"frame0: frames must be uint8, uint16 or float32 .* not float64"):
        shimmer.flow(a.astype(np.float64), a)
    with pytest.raises(ValueError, match=r"frame1: a frame must be \(H, W\) grey or \(H, W, 3\) RGB"):
        shimmer.flow(a, np.zeros((32, 40, 2), np.float32))
    bad = a.copy()
    bad[3, 5] = np.nan
    with pytest.raises(ValueError, match=r"frame 1 holds a non-finite grey level at column 5, row 3"):
        shimmer.flow(a, bad)
    with pytest.raises(ValueError, match=r"method \"farneback\" is not one of"):
        shimmer.flow(a, a, method="farneback")
    with pytest.raises(ValueError, match=r"flow \(tvl1\): unknown field `alpha`"):
        shimmer.flow(a, a, alpha=3)
    with pytest.raises(ValueError, match=r"flow parameter tau = 0.5"):
        shimmer.flow(a, a, tau=0.5)
    with pytest.raises(ValueError, match=r"flow \(tvl1\): invalid type: floating point `2.5`, expected usize"):
        shimmer.flow(a, a, warps=2.5)
    with pytest.raises(ValueError, match=r"1 frame\(s\) given; flow needs at least 2"):
        shimmer.flow_sequence(a[None])
