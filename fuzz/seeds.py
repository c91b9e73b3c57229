#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora (standard library only; run from anywhere):

    python3 fuzz/seeds.py

Seeds named `ok-*` are valid inputs: the corpus tests (`cargo test`) assert that they parse.
Seeds named `bad-*` are malformed on purpose: they must give an error, never a panic. Other
names (`unsupported-*`) may give either, never a panic.
Inputs the fuzzer found (`crash-*`, `oom-*`, `timeout-*`) are copied beside them by hand and
are never rewritten by this script.
"""
import json
import os
import shutil
import struct
import zlib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LIB = os.path.join(ROOT, "crates", "shimmer", "tests", "fuzz_corpus")
CLI = os.path.join(ROOT, "crates", "shimmer-cli", "tests", "fuzz_corpus")


def put(base, target, name, data):
    d = os.path.join(base, target)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


# --- .flo: magic 202021.25, width, height (u32 LE), then (u, v) f32 pairs row by row.
def flo(w, h, values=None, magic=202021.25, extra=b""):
    n = w * h
    values = values if values is not None else [float(i) / 4 for i in range(2 * n)]
    return struct.pack("<fII", magic, w, h) + struct.pack("<%df" % len(values), *values) + extra


put(LIB, "flo", "ok-1x1.flo", flo(1, 1))
put(LIB, "flo", "ok-3x2.flo", flo(3, 2))
put(LIB, "flo", "ok-unknown-flow.flo", flo(2, 1, [1e10, 1e10, 0.5, -0.5]))
put(LIB, "flo", "bad-magic.flo", flo(1, 1, magic=1.0))
put(LIB, "flo", "bad-truncated.flo", flo(2, 2)[:-3])
put(LIB, "flo", "bad-too-long.flo", flo(1, 1, extra=b"\0"))
put(LIB, "flo", "bad-zero-size.flo", struct.pack("<fII", 202021.25, 0, 5))
put(LIB, "flo", "bad-huge-size.flo", struct.pack("<fII", 202021.25, 0xFFFFFFFF, 0xFFFFFFFF) + b"\0" * 8)
put(LIB, "flo", "bad-header-only.flo", b"PIEH\x01\x00")

# --- MOTChallenge text.
put(LIB, "mot", "ok-gt.txt", "1,1,399,182,121,229,1,-1,-1,-1\n2,1,400.5,183,120,229,1,-1,-1,-1\n2,7,10,10,5,5,0,-1,-1,-1\n")
put(LIB, "mot", "ok-crlf.txt", "1,1,1,2,3,4,1,-1,-1,-1\r\n3,2,1.25,2,3,4,0.5,-1,-1,-1\r\n")
put(LIB, "mot", "ok-seven-fields.txt", "1,-1,10.5,20.25,3,4,0.875\n\n  \n2,-1,1,1,1,1,0.1\n")
put(LIB, "mot", "ok-empty.txt", "")
put(LIB, "mot", "ok-large-numbers.txt", "9007199254740993,9223372036854775807,1e300,-1e300,0,1e-300,-0,1,2,3\n")
put(LIB, "mot", "bad-fields.txt", "1,2,3\n")
put(LIB, "mot", "bad-nan.txt", "1,1,NaN,1,1,1,1\n")
put(LIB, "mot", "bad-frame-zero.txt", "0,1,1,1,1,1,1\n")
put(LIB, "mot", "bad-negative-size.txt", "1,1,1,1,-1,1,1\n")
put(LIB, "mot", "bad-fractional-id.txt", "1,1.5,1,1,1,1,1\n")

# --- Images: PNG (grey 8 and 16 bits, RGB, RGBA, palette, grey + alpha), TIFF, GIF, JPEG.
def png(w, h, colour, depth, rows, palette=None):
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    raw = b"".join(b"\0" + r for r in rows)
    out = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0))
    if palette:
        out += chunk(b"PLTE", palette)
    return out + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


put(LIB, "image", "ok-grey8.png", png(3, 2, 0, 8, [bytes([0, 128, 255]), bytes([1, 2, 3])]))
put(LIB, "image", "ok-grey16.png", png(2, 2, 0, 16, [struct.pack(">HH", 0, 65535), struct.pack(">HH", 257, 1)]))
put(LIB, "image", "ok-rgb8.png", png(2, 1, 2, 8, [bytes([255, 0, 0, 100, 200, 50])]))
put(LIB, "image", "ok-rgba8.png", png(1, 2, 6, 8, [bytes([1, 2, 3, 4]), bytes([5, 6, 7, 8])]))
put(LIB, "image", "ok-grey-alpha8.png", png(2, 1, 4, 8, [bytes([9, 255, 10, 0])]))
put(LIB, "image", "ok-palette.png", png(2, 2, 3, 8, [bytes([0, 1]), bytes([1, 0])], palette=bytes([0, 0, 0, 255, 0, 0])))
put(LIB, "image", "ok-grey1bit.png", png(8, 1, 0, 1, [bytes([0b10101010])]))
grey = png(4, 4, 0, 8, [bytes(range(i * 4, i * 4 + 4)) for i in range(4)])
put(LIB, "image", "bad-truncated.png", grey[: len(grey) // 2])
put(LIB, "image", "bad-huge-header.png", png(0x7FFFFFFF, 0x7FFFFFFF, 0, 8, [b"\0"]))
put(LIB, "image", "bad-not-an-image.txt", "hello")


def tiff(w, h, bits, fmt, data):
    """A little-endian baseline TIFF, one strip, no compression; fmt 1 unsigned, 3 float."""
    entries = [
        (256, 3, 1, w),  # ImageWidth
        (257, 3, 1, h),  # ImageLength
        (258, 3, 1, bits),  # BitsPerSample
        (259, 3, 1, 1),  # Compression: none
        (262, 3, 1, 1),  # Photometric: black is zero
        (273, 4, 1, 0),  # StripOffsets (patched below)
        (277, 3, 1, 1),  # SamplesPerPixel
        (278, 3, 1, h),  # RowsPerStrip
        (279, 4, 1, len(data)),  # StripByteCounts
        (339, 3, 1, fmt),  # SampleFormat
    ]
    ifd_size = 2 + 12 * len(entries) + 4
    data_off = 8 + ifd_size
    out = b"II*\0" + struct.pack("<I", 8) + struct.pack("<H", len(entries))
    for tag, typ, count, value in entries:
        if tag == 273:
            value = data_off
        if typ == 3:
            out += struct.pack("<HHIHH", tag, typ, count, value, 0)
        else:
            out += struct.pack("<HHII", tag, typ, count, value)
    return out + struct.pack("<I", 0) + data


put(LIB, "image", "ok-grey16.tif", tiff(3, 1, 16, 1, struct.pack("<HHH", 0, 257, 65535)))
put(LIB, "image", "ok-grey8.tif", tiff(2, 2, 8, 1, bytes([0, 64, 128, 255])))
# Grey 32-bit float: a valid TIFF that `image` does not decode (no grey float type), so an
# error either way; any other name than ok-/bad- means "no panic, either result".
put(LIB, "image", "unsupported-grey-float32.tif", tiff(2, 1, 32, 3, struct.pack("<ff", 0.25, 1.0)))
# GIF89a, 1×1, a two-colour global palette.
put(LIB, "image", "ok-1x1.gif", bytes.fromhex("47494638396101000100800000000000ffffff21f90401000000002c00000000010001000002024401003b"))
jpg = "/root/.pyenv/versions/3.13.0/lib/python3.13/test/test_email/data/python.jpg"
if os.path.exists(jpg):
    shutil.copy(jpg, os.path.join(LIB, "image", "ok-small.jpg"))

# --- ffprobe's JSON answer (`-show_entries stream=... -of json`).
def probe(**stream):
    return json.dumps({"programs": [], "streams": [stream]}, indent=4)


h264 = dict(codec_name="h264", width=640, height=480, pix_fmt="yuv420p", r_frame_rate="30/1", bits_per_raw_sample="8", nb_read_packets="120")
put(LIB, "video_probe", "ok-h264.json", probe(**h264))
put(LIB, "video_probe", "ok-10bit.json", probe(**dict(h264, pix_fmt="yuv420p10le", bits_per_raw_sample="10")))
put(LIB, "video_probe", "ok-ntsc-rate.json", probe(**dict(h264, r_frame_rate="30000/1001")))
put(LIB, "video_probe", "ok-no-rate.json", probe(**{k: v for k, v in h264.items() if k != "r_frame_rate"}))
put(LIB, "video_probe", "ok-nan-rate.json", probe(**dict(h264, r_frame_rate="nan/1")))
put(LIB, "video_probe", "ok-numbers-as-numbers.json", probe(**dict(h264, nb_read_packets=12, bits_per_raw_sample=8)))
put(LIB, "video_probe", "bad-no-stream.json", json.dumps({"programs": [], "streams": []}))
put(LIB, "video_probe", "bad-no-frames.json", probe(**dict(h264, nb_read_packets="0")))
put(LIB, "video_probe", "bad-zero-width.json", probe(**dict(h264, width=0)))
put(LIB, "video_probe", "bad-huge-size.json", probe(**dict(h264, width=4294967296, height=4294967296)))
put(LIB, "video_probe", "bad-not-json.json", "Invalid data found when processing input")

# --- The pipeline's TOML configuration (`shimmer detect --config`).
put(CLI, "config", "ok-empty.toml", "")
put(CLI, "config", "ok-sections.toml", '[flow]\nmethod = "tvl1"\n\n[decompose]\ntransform = "wavelet3d"\n\n[decompose.curvelet3d]\nnbscales = 3\n\n[camera]\nfence = 2.0\n')
put(CLI, "config", "ok-no-decomposition.toml", '[decompose]\ntransform = "none"\n')
put(CLI, "config", "bad-unknown-key.toml", "[flow]\nspeed = 3\n")
put(CLI, "config", "bad-kappa.toml", "[outliers]\nkappa = -1.0\n")
put(CLI, "config", "bad-syntax.toml", "[flow\n")
full = os.path.join(os.path.dirname(os.path.abspath(__file__)), "print-config.toml")
if os.path.exists(full):  # `shimmer detect --print-config > fuzz/print-config.toml`
    shutil.copy(full, os.path.join(CLI, "config", "ok-print-config.toml"))

# --- The `shimmer eval` manifest.
os.makedirs(os.path.join(CLI, "manifest"), exist_ok=True)
for name in ["tune.toml", "heldout.toml"]:
    shutil.copy(os.path.join(ROOT, "eval", name), os.path.join(CLI, "manifest", "ok-" + name))
head = '[[case]]\nname = "a"\nsplit = "tune"\nkind = "objects"\n'
put(CLI, "manifest", "ok-simulate.toml", head + 'simulate = { preset = "tiny", seed = 3, size = "64", frames = 12, object_speed = 0.5 }\n')
put(CLI, "manifest", "ok-input.toml", head + 'input = "clip"\ntruth = "gt.txt"\nframes = "2:10"\ncrop = "0,0,32,32"\nscale = 0.5\ndegrade = { seed = 3, tilt-px = 1.5 }\n')
put(CLI, "manifest", "ok-still.toml", '[[case]]\nname = "s"\nsplit = "heldout"\nkind = "still"\ninput = "still.mp4"\n')
put(CLI, "manifest", "bad-no-source.toml", head)
put(CLI, "manifest", "bad-preset.toml", head + 'simulate = { preset = "nope" }\n')
put(CLI, "manifest", "bad-two-names.toml", (head + 'simulate = { preset = "tiny" }\n') * 2)
put(CLI, "manifest", "bad-no-case.toml", "")

# --- The annotation server's save bodies.
put(CLI, "annotate_save", "ok-empty.json", '{"tracks":[]}')
put(CLI, "annotate_save", "ok-tracks.json", json.dumps({"tracks": [
    {"id": 1, "dont_care": False, "keys": [
        {"frame": 1, "cx": 50.0, "cy": 60.0, "w": 80.0, "h": 80.0},
        {"frame": 4, "cx": 56.0, "cy": 63.0, "w": 20.0, "h": 40.0},
        {"frame": 6, "absent": True}]},
    {"id": 2, "dont_care": True, "keys": [
        {"frame": 0, "cx": 5.0, "cy": 5.0, "w": 4.0, "h": 2.0},
        {"frame": 2, "absent": True}]}]}))
put(CLI, "annotate_save", "ok-extremes.json", json.dumps({"tracks": [
    {"id": 9007199254740991, "keys": [
        {"frame": 39, "cx": -1e7, "cy": 1e7, "w": 1e-300, "h": 1e7},
        {"frame": 0, "cx": 0.5, "cy": 0.5, "w": 1, "h": 1}]}]}))
put(CLI, "annotate_save", "bad-id.json", '{"tracks":[{"id":0,"keys":[]}]}')
put(CLI, "annotate_save", "bad-frame.json", '{"tracks":[{"id":1,"keys":[{"frame":40,"absent":true}]}]}')
put(CLI, "annotate_save", "bad-unknown-field.json", '{"tracks":[],"file":"/etc/passwd"}')
put(CLI, "annotate_save", "bad-truncated.json", '{"tracks":[{"id":1,')
put(CLI, "annotate_save", "bad-deep.json", "[" * 5000)
