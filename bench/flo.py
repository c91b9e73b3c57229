"""The Middlebury `.flo` reader the bench scripts share."""
import numpy as np


def read_flo(path):
    """The flow of a `.flo` file as an `(H, W, 2)` float32 array (u, v per pixel)."""
    with open(path, "rb") as f:
        if np.frombuffer(f.read(4), "<f4")[0] != 202021.25:
            raise SystemExit(f"{path}: not a Middlebury .flo file")
        w, h = np.frombuffer(f.read(8), "<i4")
        return np.frombuffer(f.read(), "<f4").reshape(h, w, 2)
