"""Cell-by-cell references for the grid tests (test_grid.py, test_ros_conversions.py)."""
import numpy as np


def cellwise_resample(values, src, dst, fill):
    """resample_aligned's definition, cell by cell: each ``dst`` cell takes the ``src`` cell under
    its centre, ``fill`` where there is none (trailing axes of ``values`` are kept)."""
    want = np.full(dst.shape + values.shape[2:], fill, dtype=values.dtype)
    for cy in range(dst.height):
        for cx in range(dst.width):
            x, y = dst.cell_center(cx, cy)
            sx, sy = src.world_to_cell(x, y)
            if src.contains(sx, sy):
                want[cy, cx] = values[sy, sx]
    return want
