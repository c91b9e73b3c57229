"""shimmer: find and track moving objects in video through atmospheric turbulence.

Numpy in, numpy out. Frames are ``uint8``, ``uint16`` or ``float32`` arrays, ``(T, H, W)``
grey or ``(T, H, W, 3)`` RGB (one frame: ``(H, W)`` / ``(H, W, 3)``), turned into grey levels
in [0, 255] as the command reads files (16-bit / 257, Rec. 601 luma). Flow volumes are
``complex64 (T, H, W)`` (V_x + i·V_y) or ``float32 (T, H, W, 2)``; results come back in the
layout given. Field k maps frame k to frame k + 1: I1(x + u) ≈ I0(x), u along +x (columns),
v along +y (rows), pixels.

Symbols are the paper's (Ferrante, Gilles, Parameswaran; after Gilles et al. 2018): V the
optical flow, M the camera-motion flow, V_c = V − M, Ṽ = V_cx + i·V_cy, u the cartoon, v the
texture, λ, μ, N_max of Algorithm 2, κ of Algorithm 3, T_i = 𝔐_i + k·σ_i the detection
threshold. Heavy calls run without the GIL. Errors: ValueError (bad arguments or data),
OSError / FileNotFoundError (files), with the library's message naming what is wrong.
"""

import os
from typing import Any, Literal, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str
MIN_FRAMES: int
"""The least number of frames :meth:`Pipeline.run` accepts (3)."""
LARGE_BLOCKS_RETURNED: bool
"""Whether importing the module set glibc's mmap threshold to 8 MiB (so that freed planes go back
to the system); False off glibc or when ``MALLOC_MMAP_THRESHOLD_`` is in the environment."""

Frame = npt.NDArray[Union[np.uint8, np.uint16, np.float32]]
"""One frame: (H, W) grey or (H, W, 3) RGB."""
Frames = Union[npt.NDArray[Union[np.uint8, np.uint16, np.float32]], Sequence[Frame]]
"""(T, H, W) or (T, H, W, 3), or a sequence of frames."""
FlowArray = Union[npt.NDArray[np.complex64], npt.NDArray[np.float32]]
"""complex64 (T, H, W) or float32 (T, H, W, 2); one field without T."""
PathLike = Union[str, "os.PathLike[str]"]

class BBox(TypedDict):
    left: float
    top: float
    width: float
    height: float

class RegionFlow(TypedDict):
    image: list  # [vx, vy]: mean optical flow V̄ over the region, px/frame
    camera: list  # [vx, vy]: mean camera flow M̄ over the region

class Detection(TypedDict):
    frame: int  # 0-based; a detection on field k belongs to frame k
    centroid: list  # [x, y], pixels
    bbox: BBox
    area: int  # pixels
    score: float  # max ‖F‖ / T_i over the region
    flow: Optional[RegionFlow]

class Measurement(TypedDict, total=False):
    centroid: list  # [x, y] of the matched detection
    flow: RegionFlow  # absent when the detector did not measure region flows

class TrackState(TypedDict):
    frame: int
    bbox: BBox
    position: list  # [x, y], the Kalman filter's
    velocity: list  # [vx, vy], px/frame
    matched: bool  # False: coasting (predicted only)
    measurement: Optional[Measurement]  # None for coasting states and ground truth

class Track(TypedDict):
    id: int  # from 1, in order of confirmation
    states: list  # of TrackState, by frame

Rows = Union[PathLike, Sequence[Track], Sequence[Detection], np.ndarray]
"""A MOTChallenge file, tracks, detections (list or structured array), or (N, 7..10) rows."""

def set_num_threads(n: int) -> None:
    """Threads of shimmer's heavy calls (default: RAYON_NUM_THREADS or the cores). Results do
    not depend on it."""

def get_num_threads() -> int:
    """Threads of shimmer's heavy calls."""

def flow(frame0: Frame, frame1: Frame, method: Literal["tvl1", "hs", "dis"] = "tvl1", **params: Any) -> npt.NDArray[np.float32]:
    """Optical flow V from frame0 to frame1, float32 (H, W, 2), as ``shimmer flow``.

    params: the method's keys of ``[flow.tvl1]`` (tau τ, lam/lambda λ, theta θ, epsilon ε,
    scales, zoom, warps, max_iterations), ``[flow.horn_schunck]`` (alpha α, tolerance, ...),
    or ``[flow.dis]`` plus ``preset`` ("ultrafast", "fast", "medium")."""

def flow_sequence(frames: Frames, method: Literal["tvl1", "hs", "dis"] = "tvl1", **params: Any) -> npt.NDArray[np.float32]:
    """Flows between consecutive frames, float32 (T − 1, H, W, 2)."""

def camera_model(
    flow: FlowArray, model: Literal["gaussian", "analytic", "polynomial", "segmented", "none"] = "gaussian", **params: Any
) -> Tuple[FlowArray, FlowArray]:
    """(M, V_c = V − M): the camera-motion flow of each field and the compensated flow.
    params: the keys of ``[camera]`` (smoothing, region, fence, segments)."""

def repair_outliers(flow: FlowArray, kappa: float = 5.0) -> Tuple[FlowArray, dict]:
    """Algorithm 3: (repaired volume, report) — fields with |M_i − M̃| > κ·S̃ interpolated
    in time; report keys kappa, frame_max, leave_one_out_mean, mean, std, flagged."""

def decompose(
    volume: FlowArray,
    transform: Literal["curvelet3d", "curvelet2d", "wavelet3d", "wavelet2d1d", "causal"] = "curvelet3d",
    lam: float = 1.0,
    mu: float = 1.0,
    iterations: int = 5,
    tolerance: float = 1e-4,
    **params: Any,
) -> Tuple[FlowArray, FlowArray]:
    """Algorithm 2: (cartoon u, texture v) of Ṽ with the frame 𝒞 = transform, weights λ, μ,
    at most N_max = iterations iterations. params: the transform's keys of
    ``[decompose.<transform>]`` (wavelet, levels, spatial_levels, temporal_levels, nbscales,
    nbdstz_coarse, finest)."""

def detect(
    volume: FlowArray,
    *,
    image_flow: Optional[FlowArray] = None,
    camera_flow: Optional[FlowArray] = None,
    as_array: bool = False,
    **params: Any,
) -> Union[list, np.ndarray]:
    """Detections on F (u or V_c), thresholded at T_i = 𝔐_i + k·σ_i, as a list of
    :class:`Detection` dicts (or a structured array). With image_flow V and camera_flow M each
    carries its region flows. params: the keys of ``[detect]`` (k, window, open_radius,
    close_radius, min_area, grow_k, statistics, integrate). The volume is read in place."""

def motion_check(tracks: Sequence[Track], **params: Any) -> list:
    """The ``[filter]`` stage: keeps tracks that moved with V̄ rather than with M̄.
    params: motion_check, travel, progress, straightness."""

def evaluate(truth: Rows, pred: Rows, *, min_iou: float = 0.5, dont_care: Literal["ignore", "drop", "keep"] = "ignore") -> dict:
    """Every score (``paper``, ``mot``, ``hota``), as ``shimmer evaluate --json``."""

def to_mot(rows: Rows) -> str:
    """MOTChallenge text, as ``shimmer detect`` writes tracks.txt / detections.txt."""

def simulate_scene(
    preset: str = "tiny",
    *,
    seed: Optional[int] = None,
    frames: Optional[int] = None,
    width: Optional[int] = None,
    height: Optional[int] = None,
    objects: Optional[int] = None,
    object_speed: Optional[float] = None,
    camera: Optional[str] = None,
    camera_speed: Optional[float] = None,
    turbulence: bool = True,
) -> Tuple[npt.NDArray[np.float32], list]:
    """(frames float32 (T, H, W), ground-truth tracks), as ``shimmer simulate scene``."""

def read_frames(
    path: PathLike,
    *,
    frames: Union[str, Tuple[Optional[int], Optional[int]], slice, None] = None,
    crop: Union[str, Tuple[int, int, int, int], None] = None,
    scale: float = 1.0,
) -> npt.NDArray[np.float32]:
    """Frames of a folder of images or a video, float32 (T, H, W) grey levels, as every
    command reads (``--frames``, ``--crop``, ``--scale``)."""

class Tracker:
    """The Kalman + Hungarian tracker of §4.2, one frame at a time. params: the keys of
    ``[track]`` (model, gate, min_hits, max_misses, noise levels, camera_aware,
    report_coasting, size_gate, size_noise, merge_overlap, reid_frames)."""

    def __init__(self, **params: Any) -> None: ...
    def step(
        self,
        detections: Union[Sequence[Detection], np.ndarray],
        frame: Optional[int] = None,
        camera: Optional[FlowArray] = None,
    ) -> None:
        """The detections of one frame (default: the frame after the last step's). camera:
        with camera_aware, M from the previous frame to this one, or the whole volume."""
    def finish(self) -> list:
        """Ends every track; returns the confirmed :class:`Track` dicts by id."""
    @property
    def frame(self) -> Optional[int]:
        """The last frame stepped."""
    @property
    def params(self) -> dict: ...

class PipelineResult:
    tracks: list
    """Confirmed tracks after the motion check."""
    detections: list
    """Detections before tracking."""
    outliers: list
    """Fields flagged by Algorithm 3 and interpolated."""
    thresholds: list
    """T_i of each field with 𝔐_i (``mean``) and σ_i (``std``)."""
    peaks: list
    """The largest magnitude of each field detection ran on, px/frame."""
    timings: dict
    """Seconds per stage, in the order the stages ran."""
    volumes: Optional[dict]
    """With ``run(..., stages=True)``: flow V, camera M, compensated V_c, cartoon u, texture v
    (complex64 (T, H, W); the last two None without a decomposition)."""

class Pipeline:
    """The whole pipeline, as ``shimmer detect``. config: a dict or a TOML path with any keys
    of ``shimmer detect --print-config``."""

    def __init__(self, config: Union[dict, PathLike, None] = None) -> None: ...
    @property
    def config(self) -> dict:
        """Every parameter in force."""
    def to_toml(self) -> str:
        """The configuration as ``shimmer detect --print-config`` prints it."""
    def check(self, frames: int, height: int, width: int) -> None:
        """Raises ValueError unless every stage can run on that clip shape."""
    def run(self, frames: Frames, *, stages: bool = False, memory_limit: Optional[int] = None) -> PipelineResult:
        """Every stage on frames (at least MIN_FRAMES); the default windows fitted to the frame size
        within ``memory_limit`` bytes (3.5 GiB), as ``shimmer detect --no-report`` fits them."""
    def stream(self, first_frame: int = 0, memory_limit: Optional[int] = None) -> "Stream":
        """A stream: push frames one at a time (issue 15); the default windows fitted at the first
        frame within ``memory_limit`` bytes (3.5 GiB)."""

class Stream:
    """The pipeline on a stream of frames, in temporal windows of ``stream.window`` fields.
    ``push`` and ``finish`` return ``{"frames": [...], "detections": [...], "tracks": [...]}``:
    what became final (tracks: the kept tracks' new states, one dict per state). Both run without
    the GIL; a stream may be used from any thread, one call at a time."""

    def push(self, frame: np.ndarray) -> dict: ...
    def finish(self) -> dict: ...
    @property
    def window(self) -> Optional[Tuple[int, int]]:
        """``(window, overlap)`` in fields, as fitted or configured; None before the first frame."""
