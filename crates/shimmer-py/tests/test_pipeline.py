"""`shimmer.Pipeline` against `shimmer detect`, and its configuration against `--config` and
`--print-config`.

Tolerance: none. `Pipeline.run` is `shimmer::pipeline::Pipeline::run`, the call `shimmer
detect` makes, on the same grey levels; it is deterministic whatever the thread count, so the
tracks and detections must be the command's byte for byte (as MOTChallenge text).
"""

import json
import os
import subprocess

import numpy as np
import pytest

import shimmer
from conftest import shimmer_bin


def test_run_gives_the_tracks_and_detections_of_shimmer_detect(cli, tiny_clip, tmp_path):
    cli("detect", tiny_clip / "frames", "--out", tmp_path, "--no-report")
    frames = shimmer.read_frames(tiny_clip / "frames")
    r = shimmer.Pipeline().run(frames)
    assert len(r.tracks) >= 1, "the tiny scene has an object to track"
    assert shimmer.to_mot(r.tracks) == (tmp_path / "tracks.txt").read_text()
    assert shimmer.to_mot(r.detections) == (tmp_path / "detections.txt").read_text()
    assert r.volumes is None
    assert list(r.timings) == ["flow", "camera", "outliers", "decompose", "detect", "track", "filter"]
    assert len(r.thresholds) == len(r.peaks) == frames.shape[0] - 1
    # 8-bit samples of the same clip (its PNGs hold whole grey levels) and a list of frames
    # are the same input.
    again = shimmer.Pipeline().run(list(frames.astype(np.uint8)))
    assert again.tracks == r.tracks and again.detections == r.detections


def test_a_config_dict_or_toml_file_configures_as_shimmer_detect_config(cli, tiny_clip, tmp_path):
    config = {"decompose": {"transform": "wavelet3d"}, "detect": {"k": 4.0, "min_area": 6}, "camera": {"model": "polynomial"}}
    p = shimmer.Pipeline(config)
    assert p.config["detect"]["k"] == 4.0 and p.config["detect"]["window"] == 5  # the rest keep their defaults
    toml = tmp_path / "my.toml"
    toml.write_text(p.to_toml())
    assert shimmer.Pipeline(toml).config == p.config
    cli("detect", tiny_clip / "frames", "--out", tmp_path / "run", "--config", toml, "--no-report")
    r = p.run(shimmer.read_frames(tiny_clip / "frames"))
    assert shimmer.to_mot(r.tracks) == (tmp_path / "run" / "tracks.txt").read_text()
    assert shimmer.to_mot(r.detections) == (tmp_path / "run" / "detections.txt").read_text()


def test_a_preset_key_starts_the_config_from_that_preset(cli, tmp_path):
    # As `shimmer detect --config` reads `preset = "realtime"`: the preset, then the other keys.
    p = shimmer.Pipeline({"preset": "realtime", "detect": {"k": 4.0}})
    c = p.config
    assert c["decompose"]["transform"] == "causal" and c["flow"]["method"] == "dis"
    assert c["detect"]["k"] == 4.0 and c["detect"]["integrate"] == 5
    toml = tmp_path / "rt.toml"
    toml.write_text('preset = "realtime"\n[detect]\nk = 4.0\n')
    assert shimmer.Pipeline(toml).config == c
    printed = cli("detect", "--print-config", "--preset", "realtime", "--config", toml)
    assert shimmer.Pipeline({}).to_toml() != printed
    (tmp_path / "printed.toml").write_text(printed)
    assert shimmer.Pipeline(tmp_path / "printed.toml").config == c
    with pytest.raises(ValueError, match="fastest"):
        shimmer.Pipeline({"preset": "fastest"})


def test_to_toml_prints_what_print_config_prints(cli):
    assert shimmer.Pipeline().to_toml() == cli("detect", "--print-config")


def test_stage_volumes_on_request(tiny_clip):
    frames = shimmer.read_frames(tiny_clip / "frames", frames="0:8")
    r = shimmer.Pipeline({"decompose": {"transform": "none"}}).run(frames, stages=True)
    v = r.volumes
    assert v["flow"].shape == (7, 96, 96) and v["flow"].dtype == np.complex64
    assert v["cartoon"] is None and v["texture"] is None
    # V_c = V − M, field by field (outlier fields interpolated; none in 7 fields at κ = 5).
    assert np.array_equal(v["compensated"], v["flow"] - v["camera"])
    assert np.array_equal(shimmer.flow_sequence(frames).view(np.complex64)[..., 0], v["flow"])


def test_configuration_and_input_errors(tiny_clip, tmp_path):
    with pytest.raises(ValueError, match=r"config: unknown field `detection`"):
        shimmer.Pipeline({"detection": {"k": 3}})
    with pytest.raises(ValueError, match=r"configuration: detection: detection parameter k = -1: must be a finite number ≥ 0"):
        shimmer.Pipeline({"detect": {"k": -1}})
    with pytest.raises(FileNotFoundError, match=r"missing.toml"):
        shimmer.Pipeline(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[flow]\nmethod = \"lucas\"\n")
    with pytest.raises(ValueError, match=r"bad.toml: .*unknown variant `lucas`"):
        shimmer.Pipeline(bad)
    frames = shimmer.read_frames(tiny_clip / "frames", frames="0:2")
    with pytest.raises(ValueError, match=r"2 frame\(s\) given, but the pipeline needs at least 3"):
        shimmer.Pipeline().run(frames)
    with pytest.raises(ValueError, match=r"frames: frames must be \(T, H, W\) grey or \(T, H, W, 3\) RGB"):
        shimmer.Pipeline().run(frames[0])
    with pytest.raises(ValueError, match=r"decomposition: curvelet3d: volume 23×96×96 too small for 9 scales"):
        shimmer.Pipeline({"decompose": {"curvelet3d": {"nbscales": 9}}}).check(24, 96, 96)


def test_a_stream_fed_frame_by_frame_gives_shimmer_detects_tracks(cli, tiny_clip, tmp_path):
    # `shimmer detect` streams its input too: windows of 8 fields over the 23 of the clip.
    cli("detect", tiny_clip / "frames", "--out", tmp_path, "--no-report", "--window", "8", "--overlap", "2")
    frames = shimmer.read_frames(tiny_clip / "frames")
    stream = shimmer.Pipeline({"stream": {"window": 8, "overlap": 2}}).stream()
    done = [stream.push(f) for f in frames] + [stream.finish()]
    # Every field's detections become final exactly once, in order.
    assert [k for d in done for k in d["frames"]] == list(range(frames.shape[0] - 1))
    dets = [x for d in done for x in d["detections"]]
    assert shimmer.to_mot(dets) == (tmp_path / "detections.txt").read_text()
    # The kept tracks' states, one dict per state as they became final, are tracks.txt's rows.
    pieces = [t for d in done for t in d["tracks"]]
    assert len(pieces) > 0
    assert sorted(shimmer.to_mot(pieces).splitlines()) == sorted((tmp_path / "tracks.txt").read_text().splitlines())
    with pytest.raises(ValueError, match="the stream has finished"):
        stream.push(frames[0])


def test_the_default_windows_are_fitted_to_the_frame_size_as_shimmer_detect_fits_them(tiny_clip, tmp_path):
    # Within 17 MB the tiny clip's 23 fields of 96 × 96 do not fit one window (the estimate,
    # `Pipeline::memory_estimate`: (73 · 24 + 28 · 14) · 9216 B = 19.8 MB), and the longest
    # multiple of 4 that does is 16 fields, overlap 4 ((73 · 17 + 392) · 9216 B = 15.0 MB;
    # 20 fields would need 17.7 MB). The command fits the same (`SHIMMER_MEMORY_LIMIT`).
    limit = 17_000_000
    env = dict(os.environ, SHIMMER_MEMORY_LIMIT=str(limit))
    subprocess.run([str(shimmer_bin()), "--quiet", "detect", str(tiny_clip / "frames"), "--out", str(tmp_path),
                    "--no-report"], env=env, check=True, capture_output=True)
    stream_cfg = json.loads((tmp_path / "run.json").read_text())["parameters"]["stream"]
    assert (stream_cfg["window"], stream_cfg["overlap"]) == (16, 4)
    frames = shimmer.read_frames(tiny_clip / "frames")
    r = shimmer.Pipeline().run(frames, memory_limit=limit)
    assert shimmer.to_mot(r.tracks) == (tmp_path / "tracks.txt").read_text()
    assert shimmer.to_mot(r.detections) == (tmp_path / "detections.txt").read_text()
    stream = shimmer.Pipeline().stream(memory_limit=limit)
    assert stream.window is None  # fitted when the first frame shows the size
    done = [stream.push(f) for f in frames] + [stream.finish()]
    assert stream.window == (16, 4)
    dets = [x for d in done for x in d["detections"]]
    assert shimmer.to_mot(dets) == (tmp_path / "detections.txt").read_text()
    # A first frame that is refused leaves the stream waiting for its first frame: the windows
    # are fitted to the frames it takes.
    stream = shimmer.Pipeline().stream(memory_limit=limit)
    with pytest.raises(ValueError, match="flow needs at least 16×16"):
        stream.push(np.zeros((4, 4), np.float32))
    assert stream.window is None
    again = [stream.push(f) for f in frames] + [stream.finish()]
    assert stream.window == (16, 4)
    assert [x for d in again for x in d["detections"]] == dets
    # Windows the configuration sets are taken as given; small frames keep the default's 64
    # within the default budget (3.5 GiB).
    for config, limit, expected in [({"stream": {"window": 32}}, limit, (32, 16)), (None, None, (64, 16))]:
        s = shimmer.Pipeline(config).stream(memory_limit=limit)
        s.push(frames[0])
        assert s.window == expected, (config, s.window)
