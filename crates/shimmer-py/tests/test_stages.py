"""The stages after the flow, the scores, the simulator and the reader, against the command
line on the same input.

Tolerance: none, unless a test says otherwise. Each function calls the library function the
command calls on the same samples, and the library's results do not depend on the thread count,
so arrays must be equal bit for bit and MOTChallenge text byte for byte.
"""

import json

import numpy as np
import pytest

import shimmer
from conftest import read_flo_folder


@pytest.fixture(scope="module")
def flow_run(cli, tiny_clip, tmp_path_factory):
    """`shimmer flow` of the tiny clip (23 fields of 96 × 96)."""
    out = tmp_path_factory.mktemp("flow")
    cli("flow", tiny_clip / "frames", "--out", out)
    return out


@pytest.mark.parametrize("transform", ["wavelet3d", "curvelet3d", "causal"])
def test_camera_outliers_and_decomposition_equal_shimmer_decompose(cli, flow_run, tmp_path, transform):
    cli("decompose", flow_run, "--out", tmp_path, "--transform", transform, "--kappa", "4")
    flow = read_flo_folder(flow_run / "flow")  # float32 (T, H, W, 2)
    camera, compensated = shimmer.camera_model(flow)
    assert np.array_equal(camera, read_flo_folder(tmp_path / "camera"))
    assert np.array_equal(compensated, read_flo_folder(tmp_path / "compensated"))  # outliers: none at κ = 4
    repaired, report = shimmer.repair_outliers(compensated, kappa=4)
    outliers = json.loads((tmp_path / "outliers.json").read_text())
    assert report["flagged"] == outliers["flagged"] and report["frame_max"] == outliers["frame_max"]
    cartoon, texture = shimmer.decompose(repaired, transform=transform)
    assert cartoon.dtype == np.float32 and cartoon.shape == flow.shape
    assert np.array_equal(cartoon, read_flo_folder(tmp_path / "cartoon"))
    assert np.array_equal(texture, read_flo_folder(tmp_path / "texture"))


def test_both_layouts_give_the_same_results_in_their_own_layout(flow_run):
    pairs = read_flo_folder(flow_run / "flow")[:8]
    z = pairs[..., 0] + 1j * pairs[..., 1]
    z = z.astype(np.complex64)
    cam_p, comp_p = shimmer.camera_model(pairs, model="polynomial", fence=2.0)
    cam_z, comp_z = shimmer.camera_model(z, model="polynomial", fence=2.0)
    assert cam_z.dtype == np.complex64 and cam_z.shape == z.shape
    assert np.array_equal(cam_z.view(np.float32).reshape(pairs.shape), cam_p)
    u_p, v_p = shimmer.decompose(comp_p, transform="wavelet2d1d", lam=0.5, iterations=3, spatial_levels=2)
    u_z, v_z = shimmer.decompose(comp_z, transform="wavelet2d1d", lam=0.5, iterations=3, spatial_levels=2)
    assert np.array_equal(u_z.view(np.float32).reshape(pairs.shape), u_p)
    assert np.array_equal(v_z.view(np.float32).reshape(pairs.shape), v_p)
    # A non-contiguous input (every other field) reads as its contiguous copy.
    assert np.array_equal(shimmer.camera_model(pairs[::2])[0], shimmer.camera_model(pairs[::2].copy())[0])
    assert np.array_equal(shimmer.camera_model(z[::2])[0], shimmer.camera_model(z[::2].copy())[0])
    # One field, without the time axis, comes back without it.
    one = shimmer.camera_model(pairs[3])[0]
    assert one.shape == pairs[3].shape and np.array_equal(one, shimmer.camera_model(pairs[3:4])[0][0])
    # The inputs are never modified.
    assert np.array_equal(pairs, read_flo_folder(flow_run / "flow")[:8])


def test_stage_errors_name_what_is_wrong():
    v = np.zeros((4, 32, 32), np.complex64)
    with pytest.raises(ValueError, match=r"volume: a flow volume is complex64 \(T, H, W\) or float32 \(T, H, W, 2\).*float64"):
        shimmer.decompose(np.zeros((4, 32, 32, 2)))
    with pytest.raises(ValueError, match=r"decompose: transform: unknown variant `curvelets`"):
        shimmer.decompose(v, transform="curvelets")
    with pytest.raises(ValueError, match=r"parameter lambda = -1: must be a finite number > 0"):
        shimmer.decompose(v, lam=-1)
    with pytest.raises(ValueError, match=r"decompose \(wavelet3d\): unknown field `nbscales`"):
        shimmer.decompose(v, transform="wavelet3d", nbscales=3)
    with pytest.raises(ValueError, match=r"camera_model: model: unknown variant `affine`"):
        shimmer.camera_model(v, model="affine")
    bad = v.copy()
    bad[2, 5, 7] = np.inf
    with pytest.raises(ValueError, match=r"flow field 2 holds a non-finite or unknown value at row 5, column 7"):
        shimmer.camera_model(bad)
    with pytest.raises(ValueError, match=r"parameter kappa = 0: must be a finite number > 0"):
        shimmer.repair_outliers(v, kappa=0)
    with pytest.raises(ValueError, match=r"detection parameter window = 0: must be at least 1"):
        shimmer.detect(v, window=0)
    with pytest.raises(ValueError, match=r"give both image_flow and camera_flow"):
        shimmer.detect(v, image_flow=v)
    with pytest.raises(ValueError, match=r"the camera flow volume is \(4, 32, 31\)"):
        shimmer.detect(v, image_flow=v, camera_flow=v[:, :, :31])


@pytest.fixture(scope="module")
def detect_run(cli, tiny_clip, tmp_path_factory):
    """`shimmer detect` of the tiny clip with its truth, and `Pipeline.run` on the same frames
    with every stage's volume."""
    out = tmp_path_factory.mktemp("detect")
    cli("detect", tiny_clip / "frames", "--out", out, "--truth", tiny_clip / "gt.txt", "--no-report")
    result = shimmer.Pipeline().run(shimmer.read_frames(tiny_clip / "frames"), stages=True)
    return out, result


def test_detect_on_the_pipelines_cartoon_gives_its_detections(detect_run):
    out, r = detect_run
    v = r.volumes
    found = shimmer.detect(v["cartoon"], image_flow=v["flow"], camera_flow=v["camera"])
    assert found == r.detections
    assert shimmer.to_mot(found) == (out / "detections.txt").read_text()
    # The structured array holds the same detections, and reads back as them.
    rows = shimmer.detect(v["cartoon"], image_flow=v["flow"], camera_flow=v["camera"], as_array=True)
    assert len(rows) == len(found) and rows["area"].tolist() == [d["area"] for d in found]
    assert shimmer.to_mot(rows) == shimmer.to_mot(found)
    # Without the motion volumes the detections are the same regions, without region flows.
    plain = shimmer.detect(v["cartoon"])
    assert [d["bbox"] for d in plain] == [d["bbox"] for d in found] and all(d["flow"] is None for d in plain)
    assert np.isnan(shimmer.detect(v["cartoon"], as_array=True)["image_vx"]).all()


def test_the_tracker_fed_frame_by_frame_and_the_motion_check_give_the_pipelines_tracks(detect_run):
    out, r = detect_run
    tracker = shimmer.Tracker()
    fields = r.volumes["flow"].shape[0]
    for k in range(fields):
        tracker.step([d for d in r.detections if d["frame"] == k])
    assert tracker.frame == fields - 1
    tracks = shimmer.motion_check(tracker.finish())
    assert tracks == r.tracks
    assert shimmer.to_mot(tracks) == (out / "tracks.txt").read_text()
    with pytest.raises(ValueError, match=r"the tracker has finished"):
        tracker.step([])
    # Frames must follow one another; a detection must belong to the frame it is given for.
    t = shimmer.Tracker(gate=10.0, min_hits=2)
    assert t.params["gate"] == 10.0
    t.step([], frame=3)
    with pytest.raises(ValueError, match=r"tracker: frame 5 follows frame 3; frames must be consecutive"):
        t.step([], frame=5)
    with pytest.raises(ValueError, match=r"tracker: a detection of frame 0 was given for frame 4"):
        t.step(r.detections[:1])
    with pytest.raises(ValueError, match=r"tracker parameter gate = 0: must be a finite number > 0"):
        shimmer.Tracker(gate=0)
    # The identity options (issue 14 item 6) are keys too, validated like the others.
    t = shimmer.Tracker(size_gate=0.5, merge_overlap=0.5, reid_frames=10)
    assert (t.params["size_gate"], t.params["merge_overlap"], t.params["reid_frames"]) == (0.5, 0.5, 10)
    with pytest.raises(ValueError, match=r"tracker parameter merge_overlap = 2: must be a number in \[0, 1\]"):
        shimmer.Tracker(merge_overlap=2.0)


def test_camera_aware_tracking_takes_the_camera_flow_of_each_step(detect_run):
    _, r = detect_run
    camera = r.volumes["camera"]
    whole, stepped = shimmer.Tracker(camera_aware=True), shimmer.Tracker(camera_aware=True)
    for k in range(camera.shape[0]):
        dets = [d for d in r.detections if d["frame"] == k]
        whole.step(dets, camera=camera)
        stepped.step(dets, camera=camera[k - 1] if k > 0 else None)
    assert whole.finish() == stepped.finish()
    t = shimmer.Tracker(camera_aware=True)
    t.step(r.detections[:1])
    with pytest.raises(ValueError, match=r"camera-aware prediction needs the camera motion from frame 0 to frame 1"):
        t.step([], frame=1)


def test_evaluate_equals_shimmer_evaluate_json(cli, tiny_clip, detect_run):
    out, r = detect_run
    report = json.loads(cli("evaluate", "--truth", tiny_clip / "gt.txt", "--pred", out / "tracks.txt", "--json"))
    scores = shimmer.evaluate(tiny_clip / "gt.txt", str(out / "tracks.txt"))
    assert scores == {k: report[k] for k in ["paper", "mot", "hota"]}
    # Tracks and arrays of rows are the same input as the files.
    rows = np.loadtxt(out / "tracks.txt", delimiter=",", ndmin=2)
    assert shimmer.evaluate(tiny_clip / "gt.txt", r.tracks) == scores
    assert shimmer.evaluate(tiny_clip / "gt.txt", rows) == scores
    strict = json.loads(cli("evaluate", "--truth", tiny_clip / "gt.txt", "--pred", out / "tracks.txt", "--json",
                            "--min-iou", "0.7", "--dont-care", "drop"))
    assert shimmer.evaluate(tiny_clip / "gt.txt", r.tracks, min_iou=0.7, dont_care="drop")["mot"] == strict["mot"]
    with pytest.raises(ValueError, match=r"scoring parameter min_iou = 0: must lie in \(0, 1\]"):
        shimmer.evaluate([], [], min_iou=0)
    with pytest.raises(FileNotFoundError, match=r"nowhere/gt.txt"):
        shimmer.evaluate("nowhere/gt.txt", [])
    with pytest.raises(ValueError, match=r"pred: line 1: frame 0 is not a whole number ≥ 1"):
        shimmer.evaluate([], np.array([[0, 1, 2, 3, 4, 5, 1]]))


def test_simulate_scene_gives_the_frames_and_truth_of_shimmer_simulate(cli, tmp_path):
    cli("simulate", "scene", "--preset", "tiny", "--seed", "11", "--frames", "8", "--objects", "2", "--out", tmp_path)
    frames, truth = shimmer.simulate_scene("tiny", seed=11, frames=8, objects=2)
    assert frames.shape == (8, 96, 96) and frames.dtype == np.float32
    # The command writes 8-bit PNGs: its frames are ours rounded and clamped to [0, 255].
    written = shimmer.read_frames(tmp_path / "frames")
    assert np.array_equal(written, np.clip(np.round(frames), 0, 255))
    assert shimmer.to_mot(truth) == (tmp_path / "gt.txt").read_text()
    assert {t["id"] for t in truth} == {1, 2}
    with pytest.raises(ValueError, match=r"simulate_scene: preset: unknown preset \"marsh\""):
        shimmer.simulate_scene("marsh")
    with pytest.raises(ValueError, match=r"simulate_scene: .*frames.*must lie in \[2, 100000\]"):
        shimmer.simulate_scene("tiny", frames=1)


def test_read_frames_selects_and_crops_as_the_command_line(tiny_clip):
    every = shimmer.read_frames(tiny_clip / "frames")
    assert every.shape == (24, 96, 96)
    part = every[2:6, 4:52, 8:72]
    for frames in ["2:6", (2, 6), slice(2, 6)]:
        got = shimmer.read_frames(tiny_clip / "frames", frames=frames, crop=(8, 4, 64, 48))
        assert np.array_equal(got, part)
    assert np.array_equal(shimmer.read_frames(str(tiny_clip / "frames"), frames=(20, None), crop="8,4,64,48"),
                          every[20:, 4:52, 8:72])
    half = shimmer.read_frames(tiny_clip / "frames", frames=":2", scale=0.5)
    assert half.shape == (2, 48, 48)
    with pytest.raises(FileNotFoundError, match=r"no-such-clip"):
        shimmer.read_frames(tiny_clip / "no-such-clip")
    with pytest.raises(ValueError, match=r"crop"):
        shimmer.read_frames(tiny_clip / "frames", crop=(90, 0, 20, 20))
    with pytest.raises(ValueError, match=r"read_frames: frames: empty frame range \"6:2\""):
        shimmer.read_frames(tiny_clip / "frames", frames="6:2")
    with pytest.raises(OSError, match=r"gt.txt"):
        shimmer.read_frames(tiny_clip / "gt.txt")
