"""No copy of the input volume where a view suffices (peak memory on a large volume), and heavy
calls run without the GIL.

Peak memory is measured in a fresh interpreter: the input is made, the kernel's record of the
peak resident set (VmHWM) is reset to the current size (`/proc/self/clear_refs`), the call
runs, and the growth of the peak over the size before the call is what the call added at its
worst moment, in units of the input volume's bytes.
"""

import json
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import shimmer

SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    import shimmer

    def rss(field):
        for line in open("/proc/self/status"):
            if line.startswith(field):
                return int(line.split()[1]) * 1024

    layout, call = sys.argv[1], sys.argv[2]
    t, h, w = 48, 512, 512
    z = np.empty((t, h, w), np.complex64)
    rng = np.random.default_rng(1)
    for k in range(t):  # field by field: no volume-sized temporaries before the call
        z[k].real = rng.standard_normal((h, w), dtype=np.float32)
        z[k].imag = rng.standard_normal((h, w), dtype=np.float32)
    z[:, 200:240, 300:330] += 40  # an object, so that there are detections
    vol = z if layout == "complex" else z.view(np.float32).reshape(t, h, w, 2)
    shimmer.set_num_threads(2)
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # resets VmHWM to the current resident set
    before = rss("VmRSS")
    if call == "detect":
        out = shimmer.detect(vol, statistics="paper")
    else:
        out = shimmer.decompose(vol, transform="wavelet3d", iterations=2)
    peak = rss("VmHWM")
    print(json.dumps({"added": (peak - before) / z.nbytes, "volume_bytes": z.nbytes}))
""")


def peak_added(layout, call):
    p = subprocess.run([sys.executable, "-c", SCRIPT, layout, call], capture_output=True, text=True)
    if p.returncode != 0 and "clear_refs" in p.stderr:
        pytest.skip(f"cannot reset the peak resident set here: {p.stderr.strip().splitlines()[-1]}")
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)["added"]


@pytest.mark.parametrize("layout", ["complex", "pairs"])
def test_detect_reads_the_volume_in_place(layout):
    # The detector with the paper's statistics makes each field's magnitudes where it uses them
    # (512 × 512 float32, 1/96 of the 96 MiB volume), and masks per field; measured: 0.19
    # volume added at the peak for both layouts (2 threads' per-field work and the allocator's
    # per-thread arenas). A copy of the input would add 1.0 more; the bound 0.5 sits halfway.
    added = peak_added(layout, "detect")
    assert added < 0.5, f"detect added {added:.2f} volumes at its peak"


def test_decompose_copies_its_input_once_whatever_the_layout():
    # The decomposition takes its input by value (its memory becomes the cartoon), so one copy
    # is needed; the float32 (…, 2) layout must not add a second one, nor must the results
    # (returned as views of the library's buffers). Both layouts: the same peak within 0.1
    # volume (allocator noise; a copy is 1.0).
    complex_peak, pairs_peak = peak_added("complex", "decompose"), peak_added("pairs", "decompose")
    assert abs(complex_peak - pairs_peak) < 0.1, (complex_peak, pairs_peak)
    # Measured: 3.19 volumes added at the peak (the one copy, which the library turns into the
    # cartoon u, then v, the coefficients and the loop's work, shimmer::decompose::besov), for
    # both layouts. A second copy of the input, or a copy of a result on its way to numpy,
    # would add 1.0: the bound 3.6 leaves 0.4 for the allocator. (If the library's loop
    # changes its buffers, this figure moves with it: measure again.)
    assert complex_peak < 3.6, complex_peak


def gil_free_while(call):
    """How many times a Python loop ran in the main thread while `call` ran in another."""
    done = threading.Event()
    errors = []

    def work():
        try:
            call()
        except BaseException as e:  # noqa: BLE001 - reported below (PyO3's PanicException too,
            # which is no Exception: uncaught, it would leave `done` unset and the loop spinning)
            errors.append(e)
        done.set()

    th = threading.Thread(target=work)
    spins = 0
    th.start()
    time.sleep(0.01)  # let the call enter the library
    while not done.is_set():
        spins += 1
    th.join()
    assert not errors, errors
    return spins


def test_heavy_calls_release_the_gil():
    # While a call holds the GIL the main thread cannot run a single Python bytecode, so its
    # loop counts (almost) nothing; released, the loop runs millions of times in the ~0.1–1 s
    # of each call. 1000 spins separate the two by orders of magnitude.
    frames, _ = shimmer.simulate_scene("tiny", frames=12)
    flow = shimmer.flow_sequence(frames)
    for name, call in [
        ("flow_sequence", lambda: shimmer.flow_sequence(frames)),
        ("decompose", lambda: shimmer.decompose(flow)),
        ("Pipeline.run", lambda: shimmer.Pipeline().run(frames)),
        ("simulate_scene", lambda: shimmer.simulate_scene("tiny", frames=40)),
    ]:
        assert gil_free_while(call) > 1000, f"{name} held the GIL"
    # A stream's window runs inside the `push` that completes it, or in `finish`: in windows of
    # 16 fields the 17th frame completes the first (its decomposition and detection, well over
    # the 10 ms the helper waits), and `finish` runs the rest of the 40 frames.
    frames, _ = shimmer.simulate_scene("tiny", frames=40)
    stream = shimmer.Pipeline({"stream": {"window": 16, "overlap": 4}}).stream()
    for f in frames[:16]:
        stream.push(f)
    done = {}
    assert gil_free_while(lambda: done.update(stream.push(frames[16]))) > 1000, "Stream.push held the GIL"
    assert done["frames"], "the push completed a window, so some fields became final"
    for f in frames[17:]:
        stream.push(f)
    assert gil_free_while(stream.finish) > 1000, "Stream.finish held the GIL"


def test_results_do_not_depend_on_the_thread_count():
    frames, _ = shimmer.simulate_scene("tiny", frames=8)
    shimmer.set_num_threads(1)
    assert shimmer.get_num_threads() == 1
    one = shimmer.flow_sequence(frames), shimmer.Pipeline().run(frames).tracks
    shimmer.set_num_threads(2)
    two = shimmer.flow_sequence(frames), shimmer.Pipeline().run(frames).tracks
    assert np.array_equal(one[0], two[0]) and one[1] == two[1]
    with pytest.raises(ValueError, match=r"n must be at least 1"):
        shimmer.set_num_threads(0)
