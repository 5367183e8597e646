"""Compiled per-point loops (numba) for the point-cloud steps on the CPU.

Eager torch makes one pass over memory per operation: a crop is a dozen passes over every
point, a voxel grid a sort. Here each is one loop over the points (or pixels), cloud by cloud,
that gives what the torch code in :mod:`~lerobot_pointflowmatch.geometry.pointcloud` gives: the
same rows in the same order, the same float arithmetic in the same order (the back-projection:
to float32 rounding, see :func:`depth_to_points`); ``tests/geometry/test_cpu_kernels.py`` holds
them equal. The torch code stays for other devices and dtypes.

Clouds are NaN-padded C-ordered arrays, (B, N, C) float32 or float64, C >= 3: a row is a point
when the sum of its xyz is finite, as
:func:`~lerobot_pointflowmatch.geometry.pointcloud.finite_points` has it. Each kernel is
compiled on first use for each dtype and cached on disk (numba's ``cache=True``), so a later
process loads it instead.
"""

from __future__ import annotations

import numba
import numpy as np

# Dense voxel tables up to this many cells per cloud (an int32 each); a larger extent sorts.
DENSE_VOXEL_CELLS = 1 << 22
RADIX_BITS = 8
MAX_CELL = 2.0**40  # beyond, keys would overflow: a cloud not cropped to a workspace
TOO_FAR = "the cloud spans too many voxels for a voxel grid; crop it to the workspace first."


@numba.njit(cache=True, nogil=True)
def _is_point(cloud: np.ndarray, b: int, i: int) -> bool:
    return np.isfinite(cloud[b, i, 0] + cloud[b, i, 1] + cloud[b, i, 2])


@numba.njit(cache=True, nogil=True)
def finite_rows(cloud: np.ndarray) -> np.ndarray:
    """(B, N) True where a row is a point (its xyz sum finite), one pass over the cloud."""
    b_size, n, _ = cloud.shape
    out = np.empty((b_size, n), dtype=np.bool_)
    for b in range(b_size):
        for i in range(n):
            out[b, i] = _is_point(cloud, b, i)
    return out


@numba.njit(cache=True, nogil=True)
def _inside(cloud: np.ndarray, b: int, i: int, low: np.ndarray, high: np.ndarray) -> bool:
    x, y, z = cloud[b, i, 0], cloud[b, i, 1], cloud[b, i, 2]
    return (
        np.isfinite(x + y + z)
        and low[0] <= x <= high[0]
        and low[1] <= y <= high[1]
        and low[2] <= z <= high[2]
    )


@numba.njit(cache=True, nogil=True)
def crop(cloud: np.ndarray, low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points with ``low <= xyz <= high``, moved to the front of each cloud in their order.

    Args:
        cloud: (B, N, C). low, high: (3,), the cloud's dtype.
    Returns:
        (B, M, C) with NaN rows after each cloud's points, M the largest count; when some cloud
        keeps all N points nothing moves (the dropped rows become NaN in place), as
        :func:`~lerobot_pointflowmatch.geometry.pointcloud.compact` does. And the counts (B,).
    """
    b_size, n, c = cloud.shape
    out = np.empty((b_size, n, c), dtype=cloud.dtype)  # pages past the kept rows are never touched
    counts = np.zeros(b_size, dtype=np.int64)
    for b in range(b_size):
        kept = 0
        for i in range(n):
            if _inside(cloud, b, i, low, high):
                for k in range(c):
                    out[b, kept, k] = cloud[b, i, k]
                kept += 1
        counts[b] = kept
    m = counts.max() if b_size else 0
    if m == n:  # a cloud kept every point: nothing moves, the dropped rows become NaN in place
        for b in range(b_size):
            for i in range(n):
                inside = _inside(cloud, b, i, low, high)
                for k in range(c):
                    out[b, i, k] = cloud[b, i, k] if inside else np.nan
        return out, counts
    for b in range(b_size):
        out[b, counts[b] : m] = np.nan
    return out[:, :m].copy(), counts  # contiguous: the next step's kernel takes C-ordered arrays


@numba.njit(cache=True, nogil=True)
def _radix_order(keys: np.ndarray, bound: int) -> np.ndarray:
    """The indices that sort ``keys`` (distinct, in [0, bound)): an LSD radix sort, a few
    passes over a voxel list instead of a comparison sort's log2(len) passes."""
    v = len(keys)
    order, scratch = np.arange(v), np.empty(v, dtype=np.int64)
    buckets = 1 << RADIX_BITS
    shift = 0
    while shift == 0 or (bound - 1) >> shift:
        start = np.zeros(buckets + 1, dtype=np.int64)
        for i in range(v):
            start[((keys[order[i]] >> shift) & (buckets - 1)) + 1] += 1
        for d in range(buckets):
            start[d + 1] += start[d]
        for i in range(v):
            d = (keys[order[i]] >> shift) & (buckets - 1)
            scratch[start[d]] = order[i]
            start[d] += 1
        order, scratch = scratch, order
        shift += RADIX_BITS
    return order


@numba.njit(cache=True, nogil=True)
def voxel_downsample(
    cloud: np.ndarray, voxel_size: float, origin: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One point per occupied voxel: the centroid (every channel) of its points, each cloud's
    voxels first in the order of their cells (x, then y, then z), NaN rows after.

    The cell of a point is ``floor((xyz - origin) / voxel_size)`` computed in the cloud's
    dtype; a voxel's sums add its points in their order, as torch's ``index_add_`` does.

    Args:
        cloud: (B, N, C). voxel_size: metres, > 0. origin: (3,), the cloud's dtype.
    Returns:
        (B, max(M, 1), C), M the largest voxel count, and the counts (B,).
    """
    b_size, n, c = cloud.shape
    size = cloud.dtype.type(voxel_size)
    cells = np.empty((n, 3), dtype=np.int64)
    points = np.empty(n, dtype=np.int64)
    voxel_keys = np.empty(n, dtype=np.int64)
    sums = np.empty((n, c), dtype=cloud.dtype)  # one cloud's voxels, in the order first met
    sizes = np.empty(n, dtype=np.int64)
    centroids = np.empty((b_size, n, c), dtype=cloud.dtype)  # each cloud's, in cell order
    counts = np.zeros(b_size, dtype=np.int64)
    table = np.full(0, -1, dtype=np.int32)
    lo = np.empty(3, dtype=np.int64)
    span = np.empty(3, dtype=np.int64)
    for b in range(b_size):
        p = 0
        for i in range(n):
            if _is_point(cloud, b, i):
                for axis in range(3):
                    cell = np.floor((cloud[b, i, axis] - origin[axis]) / size)
                    if not abs(cell) < MAX_CELL:
                        raise ValueError(TOO_FAR)
                    cells[p, axis] = np.int64(cell)
                points[p] = i
                p += 1
        if p == 0:
            continue
        for axis in range(3):
            low, high = cells[0, axis], cells[0, axis]
            for j in range(1, p):
                low, high = min(low, cells[j, axis]), max(high, cells[j, axis])
            lo[axis], span[axis] = low, high - low + 1
        keys = np.empty(p, dtype=np.int64)
        for j in range(p):
            keys[j] = ((cells[j, 0] - lo[0]) * span[1] + cells[j, 1] - lo[1]) * span[2] + cells[j, 2] - lo[2]
        if float(span[0]) * float(span[1]) * float(span[2]) >= 2.0**62:
            raise ValueError(TOO_FAR)
        volume = span[0] * span[1] * span[2]
        v, in_cell_order = 0, False
        if volume <= DENSE_VOXEL_CELLS:  # a table of cells: one pass, no sort of the points
            if len(table) < volume:
                table = np.full(volume, -1, dtype=np.int32)
            for j in range(p):
                slot = table[keys[j]]
                if slot < 0:
                    slot = v
                    table[keys[j]] = v
                    voxel_keys[v] = keys[j]
                    sizes[v] = 0
                    for k in range(c):
                        sums[v, k] = 0
                    v += 1
                sizes[slot] += 1
                for k in range(c):
                    sums[slot, k] += cloud[b, points[j], k]
            for s in range(v):  # the table back to empty for the next cloud
                table[voxel_keys[s]] = -1
        else:  # a stable sort keeps each voxel's points in their order
            last, in_cell_order = -1, True
            for j in np.argsort(keys, kind="mergesort"):
                if v == 0 or keys[j] != last:
                    last = keys[j]
                    voxel_keys[v] = last
                    sizes[v] = 0
                    for k in range(c):
                        sums[v, k] = 0
                    v += 1
                sizes[v - 1] += 1
                for k in range(c):
                    sums[v - 1, k] += cloud[b, points[j], k]
        order = np.arange(v) if in_cell_order else _radix_order(voxel_keys[:v], volume)
        for r in range(v):
            s = order[r]
            count = cloud.dtype.type(sizes[s])
            for k in range(c):
                centroids[b, r, k] = sums[s, k] / count
        counts[b] = v
    m = max(counts.max() if b_size else 0, 1)
    out = np.full((b_size, m, c), np.nan, dtype=cloud.dtype)
    for b in range(b_size):
        out[b, : counts[b]] = centroids[b, : counts[b]]
    return out, counts


@numba.njit(cache=True, nogil=True)
def sample_by_keys(cloud: np.ndarray, valid: np.ndarray, keys: np.ndarray, num_points: int) -> np.ndarray:
    """``num_points`` rows per cloud: its valid rows in the order of their ``keys``, smallest
    first, repeated cyclically when it has fewer; from uniform keys, the random subset that
    :func:`~lerobot_pointflowmatch.geometry.pointcloud.sample_points` takes.

    Args:
        cloud: (B, N, C). valid: (B, N) bool. keys: (B, N), one per row. num_points: >= 1.
    Returns:
        (B, num_points, C); a cloud without valid rows gets NaN rows.
    """
    b_size, n, c = cloud.shape
    out = np.full((b_size, num_points, c), np.nan, dtype=cloud.dtype)
    rows = np.empty(n, dtype=np.int64)
    row_keys = np.empty(n, dtype=keys.dtype)
    for b in range(b_size):
        count = 0
        for i in range(n):
            if valid[b, i]:
                rows[count], row_keys[count] = i, keys[b, i]
                count += 1
        if count == 0:
            continue
        take = min(count, num_points)
        if take < count:  # only the keys at or below the take-th smallest are sorted
            threshold = np.partition(row_keys[:count], take - 1)[take - 1]
            kept = 0
            for j in range(count):
                if row_keys[j] <= threshold:
                    rows[kept], row_keys[kept] = rows[j], row_keys[j]
                    kept += 1
            count = kept
        order = np.argsort(row_keys[:count], kind="mergesort")[:take]
        for r in range(num_points):
            source = rows[order[r % take]]
            for k in range(c):
                out[b, r, k] = cloud[b, source, k]
    return out


@numba.njit(cache=True, nogil=True)
def _has_return(d: np.float32, min_depth: np.float32, max_depth: np.float32) -> bool:
    return np.isfinite(d) and d > 0 and d <= max_depth and d > min_depth


@numba.njit(cache=True, nogil=True)
def _jumps(d: np.float32, e: np.float32, ratio: np.float32) -> bool:
    return abs(d - e) > ratio * min(d, e)


@numba.njit(cache=True, nogil=True)
def depth_to_points(
    depth: np.ndarray,
    rays: np.ndarray,
    origins: np.ndarray,
    min_depth: float,
    max_depth: float,
    edge_jump: float,
) -> tuple[np.ndarray, np.ndarray]:
    """World points ``origin + z * ray`` of the pixels with a return, NaN rows elsewhere: the
    torch :func:`~lerobot_pointflowmatch.geometry.pointcloud.depth_to_points` in one pass. The
    same returns exactly; the same points to float32 rounding (torch's ``addcmul`` rounds once
    where the CPU has fused multiply-add, as this does).

    A pixel has a return when its depth z is finite, > 0, > ``min_depth`` and <= ``max_depth``
    (pass -inf / inf for no bound); with ``edge_jump`` > 0 (0: off) it is dropped too where a
    4-neighbour with a return differs from it by more than ``edge_jump`` times the nearer depth.

    Args:
        depth: (B, V, H, W) float32 metres. rays: (B' , V, H, W, 3) float32 world rays of unit
            depth, B' 1 or B. origins: (B', V, 3) float32 camera centres.
    Returns:
        points (B, V*H*W, 3) float32 and valid (B, V*H*W).
    """
    b_size, v_size, h, w = depth.shape
    lo, hi, ratio = np.float32(min_depth), np.float32(max_depth), np.float32(edge_jump)
    points = np.empty((b_size, v_size * h * w, 3), dtype=np.float32)
    valid = np.empty((b_size, v_size * h * w), dtype=np.bool_)
    for b in range(b_size):
        rb = b if rays.shape[0] > 1 else 0
        for v in range(v_size):
            for r in range(h):
                for col in range(w):
                    i = (v * h + r) * w + col
                    d = depth[b, v, r, col]
                    ok = _has_return(d, lo, hi)
                    if ok and ratio > 0:
                        for dr, dc in ((0, -1), (0, 1), (-1, 0), (1, 0)):
                            rr, cc = r + dr, col + dc
                            if 0 <= rr < h and 0 <= cc < w:
                                e = depth[b, v, rr, cc]
                                if _has_return(e, lo, hi) and _jumps(d, e, ratio):
                                    ok = False
                                    break
                    valid[b, i] = ok
                    for k in range(3):  # in float64, rounded once: the fused multiply-add of addcmul
                        fused = np.float64(origins[rb, v, k]) + np.float64(d) * np.float64(
                            rays[rb, v, r, col, k]
                        )
                        points[b, i, k] = np.float32(fused) if ok else np.nan
    return points, valid


@numba.njit(cache=True, nogil=True)
def _shell_gap(x: float, low: float, size: float, cell: int) -> float:
    """How far ``x`` lies inside its cell (``cell``-th of ``size`` from ``low``) along one axis."""
    start = low + cell * size
    return max(0.0, min(x - start, start + size - x))


@numba.njit(cache=True, nogil=True)
def _outside(x: float, low: float, size: float, cell: int) -> float:
    """How far ``x`` lies outside a cell along one axis (0 inside), less a rounding margin: a
    point's cell comes from a division, so it may sit a hair beyond the cell's computed bounds."""
    start = low + cell * size
    return max(0.0, start - x - 1e-9 * size, x - start - size - 1e-9 * size)


@numba.njit(cache=True, nogil=True)
def _grid(xyz: np.ndarray, low: np.ndarray, size: float, dims: np.ndarray):
    """The points' cells, each cell's first row in cell order (and one past the last), and the
    rows in cell order."""
    n = xyz.shape[0]
    cells = np.empty((n, 3), dtype=np.int64)
    starts = np.zeros(dims[0] * dims[1] * dims[2] + 1, dtype=np.int64)
    for i in range(n):
        for a in range(3):
            cells[i, a] = min(int((xyz[i, a] - low[a]) / size), dims[a] - 1)
        starts[(cells[i, 0] * dims[1] + cells[i, 1]) * dims[2] + cells[i, 2] + 1] += 1
    for c in range(1, starts.shape[0]):
        starts[c] += starts[c - 1]
    filled = starts[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = (cells[i, 0] * dims[1] + cells[i, 1]) * dims[2] + cells[i, 2]
        order[filled[c]] = i
        filled[c] += 1
    return cells, starts, order


@numba.njit(cache=True, nogil=True)
def _dims(low: np.ndarray, high: np.ndarray, size: float) -> np.ndarray:
    dims = np.empty(3, dtype=np.int64)
    for a in range(3):
        dims[a] = min(int((high[a] - low[a]) / size) + 1, 1024)
    return dims


@numba.njit(cache=True, nogil=True)
def knn_distances(xyz: np.ndarray, num_neighbors: int, per_cell: float = 8.0) -> np.ndarray:
    """Each point's distances to its ``num_neighbors`` nearest points (itself included), sorted,
    exact: what scipy's ``cKDTree(xyz).query(xyz, k)`` returns, bit for bit.

    A uniform grid of about ``per_cell`` points per occupied cell (sized for a volume, then once
    more for what it found: clouds of surfaces fill few cells); each query searches shells of
    cells around its own, nearest first, until no unsearched cell can hold a point nearer than
    its k-th.

    Args:
        xyz: (N, 3) float64, N >= 1, finite. num_neighbors: k, 1 <= k <= N.
    Returns:
        (N, k) float64, ascending along each row.
    """
    n, k = xyz.shape[0], num_neighbors
    low, high = np.empty(3), np.empty(3)
    for a in range(3):
        low[a], high[a] = xyz[0, a], xyz[0, a]
    for i in range(1, n):
        for a in range(3):
            low[a], high[a] = min(low[a], xyz[i, a]), max(high[a], xyz[i, a])
    span = max(high[0] - low[0], high[1] - low[1], high[2] - low[2], 1e-12)
    volume = 1.0
    for a in range(3):
        volume *= max(high[a] - low[a], span * 1e-3)  # a flat cloud still gets a volume
    size = max((volume * per_cell / n) ** (1.0 / 3.0), span / 1023.0)  # at most 1024 cells a side
    dims = _dims(low, high, size)
    cells, starts, order = _grid(xyz, low, size, dims)
    occupied = 0
    for c in range(starts.shape[0] - 1):
        occupied += starts[c + 1] > starts[c]
    if n / occupied < 0.5 * per_cell:  # sparser than a volume: a surface's points per cell grow
        size = max(size * np.sqrt(per_cell * occupied / n), span / 1023.0)  # with the cell's area
        dims = _dims(low, high, size)
        cells, starts, order = _grid(xyz, low, size, dims)
    grid = np.empty((n, 3))  # the points in cell order, for locality
    for j in range(n):
        for a in range(3):
            grid[j, a] = xyz[order[j], a]

    out = np.empty((n, k))
    best = np.empty(k)
    widest = max(dims[0], dims[1], dims[2])
    for q in range(n):
        i = order[q]  # queries in cell order too
        best[:] = np.inf
        cx, cy, cz = cells[i, 0], cells[i, 1], cells[i, 2]
        x, y, z = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        gap = min(
            _shell_gap(x, low[0], size, cx), _shell_gap(y, low[1], size, cy), _shell_gap(z, low[2], size, cz)
        )
        r = 0
        while True:
            for gx in range(max(cx - r, 0), min(cx + r, dims[0] - 1) + 1):
                for gy in range(max(cy - r, 0), min(cy + r, dims[1] - 1) + 1):
                    on_x_or_y = abs(gx - cx) == r or abs(gy - cy) == r
                    for gz in range(max(cz - r, 0), min(cz + r, dims[2] - 1) + 1):
                        if not on_x_or_y and abs(gz - cz) != r:
                            continue  # inside the shell: searched before
                        ox = _outside(x, low[0], size, gx)
                        oy = _outside(y, low[1], size, gy)
                        oz = _outside(z, low[2], size, gz)
                        if ox * ox + oy * oy + oz * oz > best[k - 1]:
                            continue  # no point of this cell can be among the k nearest
                        c = (gx * dims[1] + gy) * dims[2] + gz
                        for j in range(starts[c], starts[c + 1]):
                            dx, dy, dz = grid[j, 0] - x, grid[j, 1] - y, grid[j, 2] - z
                            d2 = dx * dx + dy * dy + dz * dz  # in cKDTree's order
                            if d2 < best[k - 1]:
                                slot = k - 1
                                while slot > 0 and best[slot - 1] > d2:
                                    best[slot] = best[slot - 1]
                                    slot -= 1
                                best[slot] = d2
            # Every point outside the searched cells lies at least r * size + gap away (less a
            # rounding margin); the search is also over once it covered the whole grid.
            reach = max(0.0, r * size + gap - 1e-9 * size)
            if best[k - 1] <= reach * reach or r >= widest:
                break
            r += 1
        for m in range(k):
            out[i, m] = np.sqrt(best[m])
    return out
