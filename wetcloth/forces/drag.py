"""Air drag: a small linear drag against the air, F = -c A v per point."""

import numpy as np


def add_drag(drag_n_s_m: np.ndarray, v: np.ndarray, f: np.ndarray) -> None:
    f -= drag_n_s_m[:, None] * v
