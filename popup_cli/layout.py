"""The room shell (DESIGN.md §8): floor, ceiling and one closed wall polygon.

:func:`room_layout` works on a fitted bundle in the aligned frame (``popup
predict`` aligns by default; ``popup fit`` makes the planes). The evidence, per
image column:

1. The floor and the ceiling are the largest horizontal planes below and above
   the camera (or, when no plane was fitted there, the median height of the
   pixels looking steeply down or up).
2. In each column the wall that meets the ceiling is the vertical plane just
   below the ceiling's lower edge: furniture rarely reaches the ceiling and a
   doorway has a lintel above it, so walls are found behind clutter and openings
   do not cut the polygon. Where the ceiling is not seen, the wall meeting the
   floor is used, then the farthest vertical plane in the column. A vertical
   plane wholly above the camera with ceiling below it is the face of a stepped
   ceiling (a soffit), part of the ceiling, not a wall.
3. The columns' walls form runs around the camera; runs narrower than a few
   columns are absorbed by their neighbours and runs of one wall line merged.
   Consecutive walls meet at the intersection of their lines; two parallel ones
   (a wall hidden behind a nearer corner) are joined along the ray between them.
4. ``manhattan``: every wall along x or z; ``atlanta``: walls keep their own
   directions; ``auto``: walls within 15° of x or z snap when the alignment
   found a Manhattan frame. Snapped walls' distances are re-fitted on their
   pixels (median).
5. When the fitted walls do not close a room that agrees with the measured
   per-column wall distances (a network's rough planes, the usual case on
   photos), the room is outlined from those distances: the fewest straight
   walls that explain them (:func:`_line_polygon`; points seen beyond its first
   outline weigh more in a second pass, and a wall seen past a nearer corner
   meets it in a jog straight back from that corner), doorways bridged (also
   a network's blurred, stepped or slanted view through one).

Lengths come out in metres when the camera height is known, else in units of
the camera height (``"metric": false``).
"""

from __future__ import annotations

import math

import numpy as np

from popup_cli.errors import InputError, ProcessingError
from popup_cli.polygon import (is_simple, point_in_polygon, polygon_area, ray_distance,
                               triangulate)
from popup_cli.sphere import (check_equirect_shape, equirect_lonlat, equirect_rays, lonlat2pixel,
                              pixel2lonlat)

__all__ = ["room_layout", "layout_bundle", "layout_depth", "plan_svg", "plan_png",
           "shell_mesh", "polygon_iou", "MODES"]

MODES = ("auto", "manhattan", "atlanta")
OUTLINES = ("lines", "trace")
LEVEL_COS = math.cos(math.radians(15))  # a horizontal plane's |n_y| at least
WALL_SIN = math.sin(math.radians(15))  # a vertical plane's |n_y| at most
CEILING_SLOPED = True  # a wall meets a sloped ceiling (a plane above, facing down, no wall) as
# it meets a level one when the columns choose their walls (False: only level ones)
SNAP_DEG = 15.0  # auto mode in a Manhattan frame: walls this close to x or z snap
# ... and so do off-axis edges of the columns' outline seen within this of end-on (where
# the outline jumps between walls at two depths: on HorizonNet's demo 2D IoU 0.714 ->
# 0.750; 24 aligned synth rooms, network-like maps: mean 0.851 -> 0.847, exact 0.942 ->
# 0.941; 0 turns it off)
GRAZING_EDGE_DEG = 30.0
MIN_RUN = 0.01  # narrowest wall run, as a share of the columns


def _planes_by_kind(planes, areas):
    up = np.flatnonzero(planes[:, 1] >= LEVEL_COS)
    down = np.flatnonzero(planes[:, 1] <= -LEVEL_COS)
    walls = np.flatnonzero(np.abs(planes[:, 1]) <= WALL_SIN)
    floor = int(up[np.argmax(areas[up])]) if len(up) else None
    ceiling = int(down[np.argmax(areas[down])]) if len(down) else None
    return floor, ceiling, walls, up, down


PLANE_AXES_SHARE = 0.9  # unaligned (align refused): walls along two perpendicular directions
# when this share of the walls' area lies within PLANE_AXES_DEG of them (inf: off; Manhattan
# synth rooms give 0.99-1.0, rooms with free walls 0.48-0.76)
PLANE_AXES_DEG = 8.0
PLANE_OTHER_SHARE = 0.03  # (and each other direction of walls with this share of their area,
# as align's wall_directions_deg holds each direction the image's lines vanish at)


def _plane_directions(planes, walls, areas):
    """The walls' two perpendicular directions from the fitted vertical planes, for a
    bundle that :func:`popup_cli.align.align_bundle` left as it was (too few lines in a
    dark or bare room): degrees in the plan from +x towards +z, [θ, θ + 90], where
    PLANE_AXES_SHARE of the walls' area runs within PLANE_AXES_DEG of them, then the
    direction of each other group of walls (5° apart) with PLANE_OTHER_SHARE of their
    area (a chamfered corner); None when no such pair (a room of free angles)."""
    if not len(walls) or not PLANE_AXES_SHARE <= 1:
        return None
    n = planes[walls]
    t = np.degrees(np.arctan2(n[:, 2], n[:, 0])) % 90.0  # a wall's normal, modulo 90°
    wts = np.asarray(areas, float)[walls]
    if not wts.sum() > 0:
        return None
    grid = np.arange(0.0, 90.0, 0.5)
    dev = (t[None, :] - grid[:, None] + 45.0) % 90.0 - 45.0
    near = np.abs(dev) <= PLANE_AXES_DEG
    share = (near * wts).sum(1) / wts.sum()
    k = int(np.argmax(share))
    if share[k] < PLANE_AXES_SHARE:
        return None
    theta = (grid[k] + np.average(dev[k][near[k]], weights=wts[near[k]])) % 90.0
    out = [float(theta), float(theta + 90.0)]
    along = (np.degrees(np.arctan2(n[:, 2], n[:, 0])) + 90.0) % 180.0  # each wall's run
    for i in np.argsort(-wts):
        if near[k][i]:
            continue
        apart = [abs((along[i] - d + 90.0) % 180.0 - 90.0) for d in out]
        if min(apart) < 5.0:
            continue
        group = np.abs((along - along[i] + 90.0) % 180.0 - 90.0) <= 5.0
        if wts[group & ~near[k]].sum() >= PLANE_OTHER_SHARE * wts.sum():
            out.append(float(along[i]))
    return out


FRAME_TILT_DEG = 2.0  # an aligned Manhattan frame turns onto the fitted walls' own axes where
# the walls within this of its axes (half their area at least) ... (0: the alignment's as it is)
FRAME_TILT_RMS = 0.2  # ... agree on them within this (degrees, area-weighted RMS: exact planes)


def _frame_tilt(planes, walls, areas):
    """Degrees the fitted walls' own axes lie turned from the aligned frame's (from +x
    towards +z): the area-weighted mean of the walls within FRAME_TILT_DEG of an axis,
    where those hold half the walls' area and agree within FRAME_TILT_RMS; 0 otherwise
    (a network's rough planes scatter by degrees). The alignment's vanishing points
    can be 0.5-1° off in yaw, a few centimetres at a far wall; exact planes are not."""
    if not len(walls) or FRAME_TILT_DEG <= 0:
        return 0.0
    n = planes[walls]
    dev = (np.degrees(np.arctan2(n[:, 2], n[:, 0])) + 45.0) % 90.0 - 45.0
    wts = np.asarray(areas, float)[walls]
    near = np.abs(dev) <= FRAME_TILT_DEG
    if not wts.sum() > 0 or wts[near].sum() < 0.5 * wts.sum():
        return 0.0
    mean = float(np.average(dev[near], weights=wts[near]))
    rms = math.sqrt(float(np.average((dev[near] - mean) ** 2, weights=wts[near])))
    return mean if rms <= FRAME_TILT_RMS and abs(mean) >= 0.05 else 0.0


def _height_from_pixels(depth, lat, sign):
    """Median |y| of the pixels looking more than 50° down (sign −1) or up (+1)."""
    m = (depth > 0) & (sign * lat > math.radians(50))
    if m.sum() < 10:
        return None
    return float(np.median(np.abs(depth[m] * np.sin(lat[m]))))


def _wall_line(planes, k):
    n = planes[k, [0, 2]].astype(np.float64)
    norm = np.linalg.norm(n)
    return n / norm, float(planes[k, 3]) / norm


SOFFIT_SHARE = 0.5  # a vertical plane with ceiling below it along this share of its foot ...
SOFFIT_RISE = 0.25  # ... and wholly this many camera heights above the camera is a soffit
SOFFIT_LOW_PCT = 1.0  # ("wholly": this percentile of its pixels' heights; 0: its lowest)


def _kind_pixels(labels, *kinds):
    """Per kind of plane (a (K,) bool array over the planes: walls, ceiling, floor),
    the (H, W) bool map of its planes' pixels (label 0, no plane: none)."""
    lab, known = np.maximum(labels - 1, 0), labels > 0
    return [np.asarray(kind)[lab] & known for kind in kinds]


def _angle_diff(a, ref):
    """The signed angle from ``ref`` to ``a`` (radians, in [−π, π), wrapping around the
    circle)."""
    return (np.asarray(a) - ref + np.pi) % (2 * np.pi) - np.pi


def _lon_offset(lon, ref):
    """The absolute angle between longitudes ``lon`` and ``ref`` (radians, in [0, π],
    wrapping around the circle)."""
    return np.abs(_angle_diff(lon, ref))


def _soffits(labels, depth, lat, is_ceiling, is_wall, fy):
    """The vertical planes that are the faces of a stepped ceiling (a soffit or
    bulkhead): wholly above the camera, with ceiling pixels just below their lower
    edge (the lower part of the ceiling runs on beyond them towards the walls). A
    wall above tall furniture has the furniture below it, not the ceiling."""
    h = labels.shape[0]
    k = len(is_wall)
    lab = labels - 1
    (ceil_px,) = _kind_pixels(labels, is_ceiling)
    y = depth * np.sin(lat)
    out = np.zeros(k, bool)
    # a plane with enough pixels under SOFFIT_RISE that its SOFFIT_LOW_PCT percentile
    # (numpy's linear one, between sorted values floor(q (n - 1)) and the next) lies
    # under it too is no soffit: counted for all planes at once, the masks below are
    # made only for the planes that may be
    valid = (labels > 0) & (depth > 0)
    count = np.bincount(lab[valid], minlength=k)[:k]
    low = np.bincount(lab[valid & (y < SOFFIT_RISE * fy)], minlength=k)[:k]
    surely_low = low >= np.floor(SOFFIT_LOW_PCT / 100 * np.maximum(count - 1, 0)) + 2
    for i in np.flatnonzero(is_wall & ~surely_low):
        m = (lab == i) & valid
        # (its 1st percentile: a few pixels of the wall below it can carry its label)
        if not m.any() or np.percentile(y[m], SOFFIT_LOW_PCT) < SOFFIT_RISE * fy:
            continue
        cols = np.flatnonzero(m.any(0))
        bottom = h - 1 - np.argmax(m[::-1, cols], axis=0)  # lowest row per column
        below = np.zeros(len(cols), bool)
        for step in (1, 2, 3):
            below |= ceil_px[np.clip(bottom + step, 0, h - 1), cols]
        out[i] = below.mean() >= SOFFIT_SHARE
    return out


def _leading_run(mask):
    """Per column of an (H, W) bool map the length of its run of True from the top
    row down (the first False row's index; H where there is none)."""
    return np.where(mask.all(0), mask.shape[0], np.argmin(mask, axis=0))


def _ceiling_run_end(ceil_px, wall_px, floor_px):
    """Per column the first row below the top run of ceiling pixels (0: none)."""
    rows = np.arange(ceil_px.shape[0])[:, None]
    return _leading_run(ceil_px | ((rows < 1) & ~wall_px & ~floor_px))


EDGE_LABEL_SLIVER = True  # a one-pixel wall label at a column's edge gives way to the wall
# below it, where its plane is a strip along the edge (False: taken)
EDGE_LABEL_SLIVER_PX = 2.0  # ... a strip under this many pixels thick (its pixels over the
# rows and columns it is seen in)


def _column_walls(labels, is_ceiling, is_floor, is_wall, depth, lat):
    """Per column the wall plane id (0-based) meeting the ceiling, else the floor,
    else the farthest wall pixel; −1 where none."""
    h, w = labels.shape
    lab = labels - 1
    out = np.full(w, -1, np.int64)
    ceil_px, floor_px, wall_px = _kind_pixels(labels, is_ceiling, is_floor, is_wall)
    rows = np.arange(h)[:, None]
    below_c = _ceiling_run_end(ceil_px, wall_px, floor_px)
    if EDGE_LABEL_SLIVER:  # planes whose labels form a strip this thin (pixels over the
        # rows and columns they are seen in)
        k = int(lab.max()) + 1
        count = np.bincount(lab.ravel() + 1, minlength=k + 1)[1:]
        in_col, in_row = np.zeros((k + 1, w), bool), np.zeros((k + 1, h), bool)
        in_col[lab + 1, np.broadcast_to(np.arange(w), lab.shape)] = True
        in_row[lab + 1, np.broadcast_to(rows, lab.shape)] = True
        thin = count < EDGE_LABEL_SLIVER_PX * np.maximum(in_col[1:].sum(1) + in_row[1:].sum(1), 1)
    rev = (floor_px[::-1] | ((rows < 1) & ~wall_px[::-1] & ~ceil_px[::-1]))
    above_f = h - 1 - _leading_run(rev)
    cols = np.arange(w)
    for source in ("ceiling", "floor"):
        idx = below_c if source == "ceiling" else above_f
        ok = (idx >= 0) & (idx < h) & (out < 0)
        seen = ceil_px.any(0) if source == "ceiling" else floor_px.any(0)
        ok &= seen
        ii = np.clip(idx, 0, h - 1)
        hit = wall_px[ii, cols] & ok
        if EDGE_LABEL_SLIVER:  # a wall label one pixel thick along the edge, another wall's
            # two pixels below it (a segment left along a blurred edge): the latter's
            s = 1 if source == "ceiling" else -1
            j1, j2 = np.clip(ii + s, 0, h - 1), np.clip(ii + 2 * s, 0, h - 1)
            l0, l1, l2 = lab[ii, cols], lab[j1, cols], lab[j2, cols]
            sliver = hit & wall_px[j1, cols] & wall_px[j2, cols] & (l1 == l2) & (l0 != l1) & \
                thin[np.maximum(l0, 0)]
            out[sliver] = l1[sliver]
        # allow a row or two of label noise at the edge
        for step in (1, 2):
            jj = np.clip(ii + (step if source == "ceiling" else -step), 0, h - 1)
            more = ~hit & ok & wall_px[jj, cols]
            out[more] = lab[jj, cols][more]
            hit |= more
        out[hit & (out < 0)] = lab[ii, cols][hit & (out < 0)]
    # last resort: the farthest wall pixel of the column
    far = np.where(wall_px, depth * np.cos(lat), -1.0)
    best = far.argmax(0)
    free = (out < 0) & (far.max(0) > 0)
    out[free] = lab[best, cols][free]
    return out


def _runs(ids):
    """Circular runs of equal ids: list of [id, start, length]."""
    w = len(ids)
    change = np.flatnonzero(ids != np.roll(ids, 1))
    if len(change) == 0:
        return [[int(ids[0]), 0, w]]
    runs = []
    for a, b in zip(change, np.r_[change[1:], change[0] + w]):
        runs.append([int(ids[a]), int(a), int(b - a)])
    return runs


MERGE_FARTHER = True  # neighbouring runs on one line keep the farther plane (False: the longer
# run's)


def _keeps_second(line_a, line_b, len_a, len_b):
    """Whether two wall runs merged into one keep the second's plane: the farther
    (MERGE_FARTHER), else the longer run's (``len_a``, ``len_b`` columns)."""
    return line_b[1] > line_a[1] if MERGE_FARTHER else len_b > len_a


def _mid_lon(lon, run):
    """The longitude of a run's middle column (``lon``: every column's)."""
    return lon[(run[1] + run[2] // 2) % len(lon)]


def _clean_runs(runs, w, lines, same_tol):
    """Drop unknown and narrow runs (their columns go to the neighbours) and merge
    neighbours on one line: the merged run keeps the farther plane (MERGE_FARTHER),
    the wall behind what stands flush against it (a door leaf or a frame a few
    centimetres proud of it), else the longer run's."""
    min_len = max(2, int(MIN_RUN * w))
    changed = True
    while changed and len(runs) > 1:
        changed = False
        for i, r in enumerate(runs):
            if r[0] < 0 or r[2] < min_len:
                j = (i - 1) % len(runs) if runs[(i - 1) % len(runs)][2] >= \
                    runs[(i + 1) % len(runs)][2] else (i + 1) % len(runs)
                if j == (i - 1) % len(runs):
                    runs[j][2] += r[2]
                else:
                    runs[j][1] = r[1]
                    runs[j][2] += r[2]
                del runs[i]
                changed = True
                break
        if changed:
            continue
        for i in range(len(runs)):
            a, b = runs[i], runs[(i + 1) % len(runs)]
            if a is b:
                break
            if a[0] == b[0] or same_tol(lines[a[0]], lines[b[0]]):
                if a[0] != b[0] and _keeps_second(lines[a[0]], lines[b[0]], a[2], b[2]):
                    a[0] = b[0]
                a[2] += b[2]
                runs.remove(b)
                changed = True
                break
    return runs


PILLAR_SHARE = 0.04  # two wall runs this narrow together (of the columns) in front of a corner
PILLAR_NEAR = 4.0  # ... or up to this many times wider in view, near the camera (1: no wider)
PILLAR_WIDTH = 0.5  # ... and then at most this wide (camera heights)
PILLAR_BESIDE = True  # ... or beside it, in front of the wall whose columns they take (False: no)
PILLAR_ALONE = 0.5  # one such face goes where it stands at most this share of the corner's
# distance away along the corner's ray (0: never; a chamfer lies near the corner it cuts)


def _drop_pillars(runs, lines, w, fy=None, hidden=None):
    """The fitted walls' runs without a pillar or tall furniture standing in front of
    a room's corner: two consecutive runs, together under PILLAR_SHARE of the columns,
    whose neighbours' lines meet on a ray through their columns, behind both faces'
    lines along it: the two go and the neighbours take their columns, split at that
    ray (0: none dropped); or meet outside them, where both faces stand in front of the
    wall on their side (a wardrobe beside the corner, PILLAR_BESIDE): that wall takes
    their columns. One narrow run alone is the room's (a chamfer, a short wall), unless
    it stands at most PILLAR_ALONE of the corner's distance away along the corner's
    ray, which passes through it: a pillar whose side is unseen. Two faces
    up to PILLAR_NEAR times wider in view go where they stand at most half the corner's
    distance away and PILLAR_WIDTH camera heights (``fy``, the camera height in the
    lines' units) wide: a pillar near the camera (one face alone, too). ``hidden`` (W,)
    bool, when given, gets the dropped faces' columns (the room's walls there are
    hidden behind them)."""
    lon = _column_lon(w)
    changed = True
    while changed and len(runs) >= 4 and PILLAR_SHARE > 0:
        changed = False
        n = len(runs)
        for i, m in ((i, m) for i in range(n) for m in (2, 1)):
            if m == 2 and n < 5 or m == 1 and PILLAR_ALONE <= 0:
                continue
            a, b = runs[(i - 1) % n], runs[(i + m) % n]
            faces = [runs[(i + s) % n] for s in range(m)]
            span = sum(q[2] for q in faces)
            wide = span > PILLAR_SHARE * w
            if a[0] < 0 or b[0] < 0 or span > PILLAR_SHARE * w * PILLAR_NEAR or \
                    wide and fy is None:
                continue
            c = _intersect(lines[a[0]], lines[b[0]])
            if c is None:
                continue
            cols = (faces[0][1] + np.arange(span)) % w
            lc = math.atan2(c[0], -c[1])
            off = _lon_offset(lon[cols], lc)
            k = int(np.argmin(off))
            beside = off[k] > 2 * math.pi / w  # the corner's ray passes outside the faces
            if m == 1:  # one face: well in front of the corner, on the corner's ray
                f = _ray_point(lines[faces[0][0]], lc)
                if beside or f is None or np.hypot(*f) > PILLAR_ALONE * np.hypot(*c):
                    continue
            if wide:  # a pillar near the camera: half the corner's distance, PILLAR_WIDTH
                near = [_ray_point(lines[q[0]], _mid_lon(lon, q)) for q in faces]
                if beside or any(f is None for f in near):
                    continue
                dn = max(float(np.hypot(*f)) for f in near)
                if dn > 0.5 * float(np.hypot(*c)) or \
                        len(cols) * 2 * math.pi / w * dn > PILLAR_WIDTH * fy:
                    continue
            if beside:
                # the corner's ray passes outside the two runs: furniture beside the
                # corner, where each face stands in front of the wall behind it
                if not PILLAR_BESIDE:
                    continue
                k = 0 if (lc - lon[cols[0]] + math.pi) % (2 * math.pi) < math.pi else len(cols)
                side = (b if k == 0 else a)[0]
                hits = [(_ray_point(lines[q[0]], _mid_lon(lon, q)),
                         _ray_point(lines[side], _mid_lon(lon, q))) for q in faces]
                if any(f is None or g is None or np.hypot(*f) >= np.hypot(*g)
                       for f, g in hits):
                    continue  # a face at or behind the wall: the room's own
            else:
                rc = float(np.hypot(*c))
                if any(f is None or np.hypot(*f) >= rc
                       for f in (_ray_point(lines[q[0]], lc) for q in faces)):
                    continue  # a face at or behind the corner: the room's own walls
            a[2] += k
            if k < len(cols):
                b[1], b[2] = int(cols[k]), b[2] + len(cols) - k
            if hidden is not None:
                hidden[cols] = True
            runs = [r for r in runs if all(r is not q for q in faces)]
            changed = True
            break
    return runs


PILLAR_FRONT = True  # a narrow run in front of one wall seen on both sides of it goes (False:
# stays)


def _drop_fronts(runs, lines, w, same, hidden=None):
    """The fitted walls' runs without a pillar, a column or a duct standing in front of
    a wall, or a door leaf standing out of it: a run under PILLAR_SHARE of the columns
    whose plane lies in front of its two neighbours', where those lie on one line
    (``same``), along the ray through its middle: the wall runs on behind it, and the
    three runs become one on the farther of the neighbours' planes (MERGE_FARTHER).
    A protrusion seen from in front shows no sides either; at most PILLAR_SHARE of the
    view wide it is taken as furniture, as :func:`_drop_pillars` takes two narrow faces
    in front of a corner. ``hidden`` (W,) bool, when given, gets the dropped run's
    columns."""
    lon = _column_lon(w)
    changed = True
    while changed and PILLAR_FRONT and PILLAR_SHARE > 0 and len(runs) >= 4:
        changed = False
        n = len(runs)
        for i in range(n):
            a, p, b = runs[(i - 1) % n], runs[i], runs[(i + 1) % n]
            if a[0] < 0 or b[0] < 0 or p[0] < 0 or p[2] > PILLAR_SHARE * w or \
                    not same(lines[a[0]], lines[b[0]]):
                continue
            mid = _mid_lon(lon, p)
            wall, face = _ray_point(lines[a[0]], mid), _ray_point(lines[p[0]], mid)
            if wall is None or face is None or \
                    np.hypot(*face) >= (1 - 0.01) * np.hypot(*wall):
                continue  # not in front: a wall of the room
            if _keeps_second(lines[a[0]], lines[b[0]], a[2], b[2]):
                a[0] = b[0]
            a[2] += p[2] + b[2]
            if hidden is not None:
                hidden[(p[1] + np.arange(p[2])) % w] = True
            runs = [r for r in runs if r is not p and r is not b]
            changed = True
            break
    return runs


def _intersect(l1, l2):
    (n1, d1), (n2, d2) = l1, l2
    m = np.array([n1, n2])
    if abs(np.linalg.det(m)) < math.sin(math.radians(8)):
        return None
    return np.linalg.solve(m, -np.array([d1, d2]))


def _ray_point(line, lon):
    """Where the horizontal ray at longitude lon meets the line (None if not ahead)."""
    n, d = line
    u = np.array([math.sin(lon), -math.cos(lon)])
    nu = n @ u
    if nu > -1e-9:
        return None
    return u * (-d / nu)


SNAPPED_MERGE = True  # neighbouring fitted walls snapped onto one line merge (False: they meet)
CORNER_MERGE = 0.01  # fitted walls' corners this near (camera heights) are one (1e-6: as before)
SNAP_FIT_TOL = 0.01  # a fitted wall snaps onto an axis only where its pixels lie within this
# (relative to its distance, median) of the axis line beyond their own plane's (inf: always)


def _snap(lines, mode, manhattan_frame):
    out = []
    for n, d in lines:
        ang = math.degrees(math.atan2(n[1], n[0]))
        near = round(ang / 90.0) * 90.0
        if mode == "manhattan" or (mode == "auto" and manhattan_frame
                                   and abs(ang - near) <= SNAP_DEG):
            t = math.radians(near)
            out.append((np.array([math.cos(t), math.sin(t)]), None))
        else:
            out.append((n, d))
    return out


def room_layout(depth, labels, planes, *, areas=None, mode="auto", manhattan_frame=False,
                scale=1.0, metric=False, outline="lines", boundary=None, fuse=False,
                wall_directions=None, rgb=None, segments=None):
    """The room shell of a fitted panorama.

    When the fitted walls do not close a star-shaped polygon around the camera
    that agrees with the measured wall distances, the polygon is traced from
    the per-column wall distances instead (``"evidence": "columns"``).

    Parameters
    ----------
    depth : (H, W) float
        Range along the ray (metres, or the scene's units); 0 = unknown. W = 2H.
    labels : (H, W) int
        Plane ids: 0 = no plane, 1..K = plane k.
    planes : (K, 4) float
        In the aligned frame (``n·X + d = 0``, n unit facing the camera, d in
        depth units).
    areas : (K,) float or None, optional
        Plane areas, to pick the floor and the ceiling (default: pixel counts).
    mode : {"auto", "manhattan", "atlanta"}, optional
        Wall directions: ``"manhattan"``, every wall along x or z; ``"atlanta"``,
        walls keep their own directions; ``"auto"``, walls within 15° of x or z
        snap when ``manhattan_frame``, and the per-column outline's walls run
        along ``wall_directions`` when those hold both axes (a free wall only
        where it explains FREE_WALL_PENALTY walls' worth more; narrow bumps and
        notches bridged, jogs under MIN_WALL camera heights merged).
    manhattan_frame : bool, optional
        Whether the alignment found a Manhattan frame (``meta["align"]``).
    scale : float, optional
        Output units per depth unit (metres per unit, or 1/camera height).
    metric : bool, optional
        Whether the output units are metres; recorded as ``"metric"``.
    outline : {"lines", "trace"}, optional
        How the per-column fallback outlines the room: ``"lines"`` (default), the
        fewest straight walls that explain the columns' wall distances (dynamic
        programming; openings in a wall bridged, furniture in front of it
        discounted); ``"trace"``, the distances traced and simplified by
        Douglas-Peucker (popup's earlier fallback, which follows every bend).
    boundary : dict or None, optional
        The network's room shell per column (``meta["layout_boundary"]`` of a bundle
        from a model with a ``layout`` output): ``floor_lat`` and ``ceiling_lat``, W
        latitudes in radians where the walls meet the floor and the ceiling. Given,
        the walls' distance per column is the floor plane's distance over
        tan(−floor_lat) and the ceiling's height the median of the distance times
        tan(ceiling_lat) (HorizonNet's geometry), instead of the network's depth and
        fitted walls (``"evidence": "boundary"``).
    fuse : bool, optional
        With ``boundary``: the per-column wall distance is the geometric mean of the
        boundary's and the network depth's (two independent estimates), and the
        layout goes on as without a boundary (fitted walls, checked against it; the
        fallback polygon then says ``"evidence": "columns+boundary"``).
    wall_directions : list of float or None, optional
        The horizontal directions the image's lines vanish at, degrees in the plan
        from +x towards +z (``meta["align"]["wall_directions_deg"]``).
    rgb : (H, W, 3) uint8 or None, optional
        The panorama in the same frame. Given, each wall of the per-column outline
        moves onto the image's floor and ceiling edges along it where both agree
        within EDGE_WINDOW of the depth's distance (:func:`_fit_edges`): the line
        segments are exact where the network's depth is not, and furniture in front
        of a wall rarely hides its ceiling edge and its floor edge both. A floor
        line places its wall EDGE_FOOT_DEPTH camera heights behind it (a baseboard's
        depth), with ``segments`` or an ``rgb`` EDGE_FOOT_DEPTH_COLUMNS wide or more.
    segments : (N, 2, 3) float or None, optional
        The image's line segments as their end rays in the same frame
        (``meta["segments"]``, found by predict on the photo at up to 1024 columns,
        :func:`bundle_segments`): used with ``rgb`` instead of the segments found on
        ``rgb`` itself at the bundle's size.

    Returns
    -------
    dict
        The DESIGN.md §8 dict without ``frame`` and ``rotation``: ``metric``,
        ``camera_height``, ``floor_y``, ``ceiling_y``, ``polygon`` ([x, z]
        corners), ``walls``, ``manhattan``, ``area``, ``perimeter``, in the
        output units; plus ``mode``, ``ceiling_seen`` (whether a ceiling plane
        was fitted; without one the ceiling's height comes from the pixels looking
        steeply up, or is 1.6 camera heights above the camera when none do; the
        columns' outline may scale it by the factor of walls' feet seen in front of
        their ceiling edges, or of those that confirm them, EDGE_FOOT_CEILING and
        EDGE_PAIR_CEILING),
        ``"unit_scale"`` (= scale) and, for the fallback polygon,
        ``"evidence": "columns"``; with ``rgb``, ``"photo_edges"`` on each wall
        (``{"floor": f, "ceiling": c}``, the shares of its view that the image's lines
        confirm, :func:`edge_support`) and on the room (the share of all its walls'
        view with either).

    Raises
    ------
    InputError
        When ``mode`` is unknown or ``depth`` is not (H, W) with W = 2H.
    ProcessingError
        When there are no planes, no walls or no floor in sight, or the walls do
        not close a polygon around the camera.
    """
    if mode not in MODES:
        raise InputError(f"layout mode must be one of {', '.join(MODES)}, got {mode!r}")
    if outline not in OUTLINES:
        raise InputError(f"outline must be one of {', '.join(OUTLINES)}, got {outline!r}")
    h, w = check_equirect_shape(depth.shape, "depth")
    planes = np.asarray(planes, np.float64).reshape(-1, 4)
    if len(planes) == 0:
        raise ProcessingError("no planes: run popup fit first")
    if areas is None:
        areas = np.bincount(labels.ravel(), minlength=len(planes) + 1)[1:].astype(float)
    areas = np.asarray(areas, float)
    lon, lat = equirect_lonlat(h, w)
    floor, ceiling, walls, ups, downs = _planes_by_kind(planes, areas)
    fy = planes[floor, 3] if floor is not None else _height_from_pixels(depth, lat, -1)
    cy = planes[ceiling, 3] if ceiling is not None else _height_from_pixels(depth, lat, 1)
    if fy is None:
        raise ProcessingError("no floor in sight: cannot make a layout")
    if cy is None:
        cy = 1.6 * fy  # no ceiling seen at all: a typical room, said in the result
    edges = image_edges(rgb, segments) if rgb is not None else None
    if edges is not None and (segments is not None or
                               np.shape(rgb)[1] >= EDGE_FOOT_DEPTH_COLUMNS):
        # a floor line is a baseboard's foot: its wall lies behind it
        edges["k"] = np.where(edges["floor"], edges["k"] + EDGE_FOOT_DEPTH, edges["k"])
        edges["sharp"] = True  # (and a corner's vertical edge is one to trust: _corner_feet)
    if boundary is not None and not fuse:
        dist, c_height = _boundary_distance(boundary, fy, w)
        out = _column_polygon(dist, fy, c_height if c_height else cy, scale, metric, mode,
                              manhattan_frame, bool(c_height) or ceiling is not None, outline,
                              wall_directions, edges)
        out["evidence"] = "boundary"
        return out
    if len(walls) == 0:
        raise ProcessingError("no vertical planes (walls) were fitted: cannot make a layout")
    k = len(planes)
    is_c, is_f, is_w = np.zeros(k, bool), np.zeros(k, bool), np.zeros(k, bool)
    is_c[downs], is_f[ups], is_w[walls] = True, True, True
    # a stepped ceiling's vertical face is part of the ceiling, not a wall
    soffit = _soffits(labels, depth, lat, is_c, is_w, fy)
    is_c |= soffit
    is_w &= ~soffit
    walls = np.flatnonzero(is_w)
    if len(walls) == 0:
        raise ProcessingError("no vertical planes (walls) were fitted: cannot make a layout")
    meets_c = is_c | (planes[:, 1] < -WALL_SIN) if CEILING_SLOPED else is_c
    cols = _column_walls(labels, meets_c, is_f, is_w, depth, lat)
    lines = {int(i): _wall_line(planes, i) for i in walls}

    def same(l1, l2):
        return abs(l1[0] @ l2[0]) > math.cos(math.radians(5)) and l1[0] @ l2[0] > 0 and \
            abs(l1[1] - l2[1]) < 0.05 * max(l1[1], l2[1])

    # the measured wall distance per column: the fallback's polygon and the check
    # of the fitted walls' polygon both use it
    reach, met = _ceiling_reach(depth, labels, is_w, lat, is_c, is_f)
    quartile = _column_wall_quartile(depth, labels, is_w, lat)
    measured = _column_wall_distance(depth, labels, is_w, lat, reach, quartile)
    # (the walls' own distances, without the ceiling's reach: none where no wall or
    # horizon pixel has a depth, and then no column is hidden)
    walls_only = _fill_and_smooth(quartile) if np.isfinite(quartile).any() else \
        np.full(w, np.nan)
    hidden = _hidden_columns(measured, walls_only, reach, met)
    if boundary is not None:  # fuse: both estimates of the walls' distances
        measured = np.sqrt(measured * _boundary_distance(boundary, fy, w)[0])

    def fallback():  # the polygon of the columns' wall distances
        out = _column_polygon(measured, fy, cy, scale, metric, mode, manhattan_frame,
                              ceiling is not None, outline, wall_directions, edges,
                              ceiling_reach=reach, hidden=hidden,
                              ceiling_met=np.where(met, reach, np.nan))
        if boundary is not None:
            out["evidence"] = "columns+boundary"
        return out

    runs = _clean_runs(_runs(cols), w, lines, same)
    behind = np.zeros(w, bool)  # columns whose walls dropped faces hide
    runs = _drop_fronts(_drop_pillars(runs, lines, w, fy, behind), lines, w, same, behind)
    runs = [r for r in runs if r[0] >= 0]
    if len(runs) < 2:
        return fallback()
    # the walls' lines in output order; snapped ones re-fitted on their pixels
    seq = [lines[r[0]] for r in runs]
    snapped = _snap(seq, mode, manhattan_frame)
    rays = equirect_rays(h, w, np.float64)
    final = []
    for r, (n, d) in zip(runs, snapped):
        if d is None:
            m = (labels == r[0] + 1) & (depth > 0)
            pts = (depth[m, None] * rays[m])[:, [0, 2]]
            d = float(-np.median(pts @ n)) if len(pts) else lines[r[0]][1]
            if d <= 0:
                n, d = lines[r[0]]
            elif mode == "auto" and len(pts) and np.isfinite(SNAP_FIT_TOL):
                n0, d0 = lines[r[0]]  # a wall its own pixels say is off the axis stays so
                if np.median(np.abs(pts @ n + d)) > \
                        np.median(np.abs(pts @ n0 + d0)) + SNAP_FIT_TOL * d0:
                    n, d = n0, d0
        final.append((n, d))
    # neighbours that snapping put on one line (a door leaf turned a few degrees off
    # its wall) are one wall, on the farther line (MERGE_FARTHER)
    i = 0
    while SNAPPED_MERGE and len(runs) > 3 and i < len(runs):
        j = (i + 1) % len(runs)
        if final[i][0] @ final[j][0] > math.cos(1e-3) and same(final[i], final[j]):
            keep = j if _keeps_second(final[i], final[j], runs[i][2], runs[j][2]) else i
            runs[i] = [runs[keep][0], runs[i][1], runs[i][2] + runs[j][2]]
            final[i] = final[keep]
            del runs[j], final[j]
            i = 0 if j < i else i  # (the run before the start merged into the last)
        else:
            i += 1
    # corners: consecutive lines meet; parallel ones are joined along the ray
    corners = []
    col_lon = lon[0]
    for i in range(len(runs)):
        a, b = final[i], final[(i + 1) % len(final)]
        p = _intersect(a, b)
        edge_col = (runs[(i + 1) % len(runs)][1]) % w
        ray_lon = col_lon[edge_col] - math.pi / w
        if p is None or np.linalg.norm(p) > 50 * max(fy, 1e-6):
            pa, pb = _ray_point(a, ray_lon), _ray_point(b, ray_lon)
            if pa is None or pb is None:
                continue
            corners.extend([pa, pb])
        else:
            corners.append(p)
    # (two walls a few millimetres apart, as two near-parallel ones meeting, give two
    # corners: one)
    poly = _drop_duplicates(np.array(corners), CORNER_MERGE * fy) if len(corners) >= 3 \
        else None
    if poly is not None and len(poly) > 4:
        poly = _drop_slivers(poly, SLIVER * fy)
    if poly is None or len(poly) < 3 or polygon_area(poly) <= 0 or \
            not point_in_polygon(poly, 0.0, 0.0) \
            or not _star_shaped(poly) or not _agrees(poly, measured, behind):
        # the fitted walls do not close a room (typical of a network's rough planes):
        # the polygon of the columns' wall distances instead
        return fallback()
    return _result(poly, fy, cy, scale, metric, mode, manhattan_frame,
                   ceiling is not None, edges)


SLIVER = 0.1  # a fitted wall this short (camera heights) between two that meet is a corner's
# (0: kept)
SLIVER_BEND_DEG = 1.0  # ... and one between two that bend by this to EDGE_NEIGHBOUR_DEG (where
# their lines' crossing is ill-posed) becomes the corner at its middle (90: kept)


def _drop_slivers(poly, max_len):
    """An outline without walls shorter than ``max_len`` between two neighbours that
    meet at EDGE_NEIGHBOUR_DEG or more within ``max_len`` of it, shortest first: their
    corner instead (a plane fitted across a room's corner cuts it by a few centimetres;
    a chamfer that short is none). Between two that meet at a shallower angle (a bend
    of a few degrees: their lines' crossing moves far with a small error in either;
    the fitted planes leave a step there), the middle of the short wall is their corner
    where they bend by SLIVER_BEND_DEG or more (a jog between parallel walls stays).
    At least 4 walls stay."""
    poly = np.asarray(poly, float)
    sin_min = math.sin(math.radians(EDGE_NEIGHBOUR_DEG))
    sin_bend = math.sin(math.radians(SLIVER_BEND_DEG))
    while len(poly) > 4:
        n = len(poly)
        length = np.hypot(*(np.roll(poly, -1, 0) - poly).T)
        for i in np.argsort(length):
            if length[i] >= max_len:
                return poly
            a, b = poly[i], poly[(i + 1) % n]
            prev, nxt = _edge_line(poly[(i - 1) % n], a), _edge_line(b, poly[(i + 2) % n])
            cross = abs(prev[0][0] * nxt[0][1] - prev[0][1] * nxt[0][0])
            if cross >= sin_min:
                x = _intersect(prev, nxt)
                if x is None or np.hypot(*(x - (a + b) / 2)) > max_len:
                    continue
            elif cross >= sin_bend and prev[0] @ nxt[0] > 0:
                x = (a + b) / 2  # a shallow bend
            else:
                continue
            cand = np.array([x if k == i else poly[k] for k in range(n) if k != (i + 1) % n])
            if is_simple(cand) and point_in_polygon(cand, 0.0, 0.0):
                poly = cand
                break
        else:
            return poly
    return poly


def _star_shaped(poly):
    """Every corner visible from the camera in order: the angles keep turning one way."""
    ang = np.unwrap(np.arctan2(poly[:, 0], -poly[:, 1]))
    steps = np.diff(np.r_[ang, ang[0] + 2 * np.pi * np.sign(ang[-1] - ang[0] or 1)])
    return bool((steps > 0).all() or (steps < 0).all())


def _arc_columns(w, lon_a, lon_b):
    """The columns (of W) seen between longitudes lon_a and lon_b, the shorter way
    round: their mask and their rays' unit plan directions (n, 2)."""
    lon = _column_lon(w)
    start, view = _arc(lon_a, lon_b)
    cols = (lon - start) % (2 * math.pi) < view
    return cols, np.stack([np.sin(lon[cols]), -np.cos(lon[cols])], 1)


def _column_lon(w):
    """Longitude of each of W columns' centres (radians, −π..π)."""
    return pixel2lonlat(0, np.arange(w), 1, w)[0]


def _fit_line(x, y, wt):
    """The weighted total-least-squares line through points (x, y): (n, d, rms) with
    n·p + d = 0, n unit, d ≥ 0 (the camera on the line's positive side), rms the
    weighted RMS of the orthogonal residuals."""
    c = np.array([np.sum(wt * x), np.sum(wt * y)]) / wt.sum()
    q = np.c_[x - c[0], y - c[1]]
    ev, vec = np.linalg.eigh((q * wt[:, None]).T @ q)
    nrm = vec[:, 0]
    dd = -float(nrm @ c)
    if dd < 0:
        nrm, dd = -nrm, -dd
    return nrm, dd, math.sqrt(max(ev[0], 0.0) / wt.sum())


def _trace_polygon(dist):
    """The columns' outline simplified by Douglas-Peucker (tolerance 3 % of the
    median distance): popup's earlier fallback, which follows every bend of a
    network's wavy depth (a rectangular room of network-like maps: 17-27 corners)."""
    import cv2

    lon = _column_lon(len(dist))
    pts = np.c_[dist * np.sin(lon), -dist * np.cos(lon)]
    eps = 0.03 * float(np.median(dist))
    scale_px = 1000.0 / float(dist.max())
    approx = cv2.approxPolyDP((pts * scale_px).astype(np.float32).reshape(-1, 1, 2),
                              eps * scale_px, True).reshape(-1, 2) / scale_px
    return approx.astype(np.float64)


# a new wall must explain this much squared residual (see _line_polygon), the outline
# taken at LINE_UNIT units per camera height (so that the walls do not depend on the
# depth's unit: metres after fit --camera-height, the network's own units without it)
LINE_PENALTY = 0.08
LINE_UNIT = 1.5
MAX_OUTLINE_POINTS = 256


OPENING_RATIO = 1.25  # points this much farther than the nearest around them ...
OPENING_MAX_SHARE = 1 / 8  # ... over at most this share of the circle, in one wall line
OPENING_FLANK_RMS = 0.02  # (its two flanks on one line within this relative RMS, each
OPENING_FLANK_DEG = 8.0  # along the line between them within this angle), its points at
OPENING_DEPTH = 1.4  # least this much farther than the wall line along their rays: an opening


def _wall_runs(x, y, d, odd, depth_ok):
    """Runs of ``odd`` outline points (narrow, at most OPENING_MAX_SHARE of the circle)
    whose two flanks lie on one straight wall line and for which ``depth_ok(ratio)``
    holds, ratio = each point's distance over the wall line's along its ray (median):
    the mask of those runs' points."""
    n = len(d)
    out = np.zeros(n, bool)
    if not odd.any() or odd.all():
        return out
    start = int(np.flatnonzero(~odd)[0])  # walk the circle from a point that is not odd
    runs, cur = [], []
    for i in (start + np.arange(n)) % n:
        if odd[i]:
            cur.append(i)
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    k = max(4, n // 32)

    def direction(idx):  # the direction of a few points' line (unweighted)
        nrm = _fit_line(x[idx], y[idx], np.ones(len(idx)))[0]
        return np.array([-nrm[1], nrm[0]])

    for run in runs:
        if len(run) > OPENING_MAX_SHARE * n:
            continue
        a, b = run[0], run[-1]
        left, right = (a - 1 - np.arange(k)) % n, (b + 1 + np.arange(k)) % n
        # (up to the next odd run, e.g. a corner: flank points are the wall's own)
        left = left[:np.argmax(odd[left])] if odd[left].any() else left
        right = right[:np.argmax(odd[right])] if odd[right].any() else right
        if len(left) < 3 or len(right) < 3:
            continue
        flank = np.r_[left, right]
        # one wall on both sides: each flank runs along the chord between them (two
        # compact clusters fit any line: a corner must not pass for a wall)
        chord = np.array([x[right].mean() - x[left].mean(), y[right].mean() - y[left].mean()])
        chord /= max(np.linalg.norm(chord), 1e-12)
        if min(abs(direction(left) @ chord), abs(direction(right) @ chord)) < \
                math.cos(math.radians(OPENING_FLANK_DEG)):
            continue
        nrm, dd, rms = _fit_line(x[flank], y[flank], 1.0 / d[flank] ** 2)
        if rms > OPENING_FLANK_RMS:
            continue  # the flanks are not one wall (a corner)
        run = np.array(run)
        along = -(x[run] * nrm[0] + y[run] * nrm[1]) / np.maximum(d[run], 1e-12)
        with np.errstate(divide="ignore"):
            to_line = np.where(along > 1e-9, dd / np.maximum(along, 1e-12), np.inf)
        if depth_ok(float(np.median(d[run] / to_line))):
            out[run] = True
    return out


def _opening_free(x, y, d):
    """Mask of the outline points (x, y; distances d; in column order around the
    camera) that belong to the room's walls. A doorway or window in a straight wall
    shows the space behind it as a narrow run of points much farther than the wall;
    furniture standing in front of a wall (a wardrobe, a bed's headboard, a lamp)
    as a narrow run much nearer. When the points flanking such a run lie on one line
    (the wall) and the run is well behind it (1.4×: a shallow recess of the room is
    kept) or well in front of it, the run is dropped and the wall continued across
    it. A corner (flanks on two walls), an L-shaped room's inner corner or a wide view
    into its other arm is kept."""
    n = len(d)
    half = max(2, n // 16)
    window = np.stack([np.roll(d, s) for s in range(-half, half + 1)])
    far = d > OPENING_RATIO * window.min(axis=0)
    near = d < window.max(axis=0) / OPENING_RATIO
    drop = _wall_runs(x, y, d, far, lambda r: r >= OPENING_DEPTH)
    drop |= _wall_runs(x, y, d, near, lambda r: r <= 1 / OPENING_DEPTH)
    return ~drop


CORNER_REACH = 0.35  # lines meet within this share of the distance of the points between runs
OCCLUSION_JOG = True  # parallel walls meet in a jog at the nearer one's end (False: mid-ray)
# in a Manhattan frame (auto mode) a wall along none of the image's vanishing
# directions (align's wall_directions_deg) costs this many walls more than one along
# them: such a wall must explain that much more of the outline (0: every run its best
# line, popup's outline before)
FREE_WALL_PENALTY = 5.0
# and its walls at least this long, in camera heights (0: any)
MIN_WALL = 0.4
# and its bumps and notches narrower than this, in camera heights, bridged (0: none)
OPENING_WIDTH = 1.2
OPENING_DEPTH_RATIO = 0.5  # a bump out at least this deep for its width (a view through)
OPENING_SEEN_DEG = 75.0  # and its opening seen within this angle from the camera
ENVELOPE_TOL = 0.03
ENVELOPE_ITERATIONS = 3
# points this much (relative) beyond the outline, at least FREE_SPACE_RUN of them in a
# row, weigh FREE_SPACE_WEIGHT times in a second pass (1: no second pass, as before)
FREE_SPACE_TOL = 0.15
FREE_SPACE_RUN = 4
FREE_SPACE_WEIGHT = 10.0


def _line_polygon(dist, penalty=None, directions=None, free_penalty=math.inf, weights=None):
    """The columns' outline as the fewest straight walls that explain it: the
    circular sequence of wall points (one per column, or the median of a few) cut
    by dynamic programming into runs, each a weighted total-least-squares line
    (weights 1/distance², so residuals count relative to the distance, as the
    depth error does), minimising the residuals plus ``penalty`` per wall; with
    ``directions`` (the walls' directions in degrees, from +x towards +z: the
    image's vanishing directions) each run is a line along one of them, or a free
    line at ``free_penalty`` more walls' cost (inf: never), whichever costs least;
    consecutive lines meet at their intersection, or, when nearly parallel (a wall
    hidden behind a nearer corner), are joined along the ray between the runs.
    None when the lines do not close a simple polygon around the camera."""
    w = len(dist)
    g = max(1, -(-w // MAX_OUTLINE_POINTS))
    n = w // g
    s = np.sort(dist[:n * g].reshape(n, g), axis=1)
    d = (s[:, (g - 1) // 2] + s[:, g // 2]) / 2  # the median of each group
    col_wt = np.ones(n) if weights is None else \
        np.asarray(weights, float)[:n * g].reshape(n, g).min(1)
    lon = _column_lon(n)
    x, y = d * np.sin(lon), -d * np.cos(lon)
    keep = _opening_free(x, y, d)
    x, y, d, lon, col_wt = x[keep], y[keep], d[keep], lon[keep], col_wt[keep]
    n = len(d)
    if n < 12:
        return None
    wt = base = col_wt / np.maximum(d, 1e-9) ** 2
    hid = col_wt < 0.5  # points whose walls are hidden: their distances are lower bounds

    def behind_hidden(p):
        """Whether corner p lies behind a hidden point: on the ray of one, no nearer."""
        k = int(np.argmin(_lon_offset(lon, math.atan2(p[0], -p[1]))))
        return bool(hid[k]) and float(np.hypot(*p)) >= (1 - ENVELOPE_TOL) * d[k]
    cols = None

    def residuals(i, j):
        """Runs [i, j) of the doubled sequence (i and j arrays or ints): the relative
        squared residuals, summed, of their best free line and of a line along each
        of ``normals`` (a line of unit normal (u, v) leaves u²a + 2uvb + v²cc)."""
        sw, sx, sy, sxx, sxy, syy = (c[j] - c[i] for c in cols)
        sw = np.maximum(sw, 1e-300)
        a, b, cc = sxx - sx * sx / sw, sxy - sx * sy / sw, syy - sy * sy / sw
        lam = (a + cc) / 2 - np.sqrt(((a - cc) / 2) ** 2 + b * b)
        along = [np.maximum(u * u * a + 2 * u * v * b + v * v * cc, 0.0) / mw
                 for u, v in normals or ()]
        return np.maximum(lam, 0.0) / mw, along

    def cost(i, j):
        free, along = residuals(i, j)
        best = free + free_pen if along else free
        for r in along:
            best = np.minimum(best, r)
        return best

    min_run = 3
    mw = float(np.mean(base))
    normals = None if directions is None else \
        [(-math.sin(math.radians(t)), math.cos(math.radians(t))) for t in directions]
    # residuals are summed over points: the penalty scales with their count
    pen = (LINE_PENALTY if penalty is None else penalty) * n / 256
    free_pen = free_penalty * pen

    # the cost of every run the passes below can ask for, by its end j and its length m
    # (reversed, so that for an end the runs from starts 0, 1, ... are one slice)
    ends = np.arange(2 * n + 1)[:, None]
    first = ends - np.arange(n, -1, -1)[None, :]  # run [first, end): lengths n .. 0
    band = None

    def prepare(weights):
        nonlocal wt, cols, band
        wt = weights
        # prefix sums over the sequence taken twice (runs may cross the start)
        cols = [np.r_[0.0, np.cumsum(np.tile(a, 2))] for a in
                (wt, wt * x, wt * y, wt * x * x, wt * x * y, wt * y * y)]
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            band = np.where(first >= 0, cost(np.maximum(first, 0), ends), np.inf)

    def segment(start):
        best = np.full(n + 1, np.inf)
        prev = np.zeros(n + 1, np.int64)
        best[0] = 0.0
        for j in range(min_run, n + 1):
            # runs [start + i, start + j) for i = 0 .. j - min_run: lengths j .. min_run
            tot = best[:j - min_run + 1] + band[start + j, n - j:n - min_run + 1]
            k = int(np.argmin(tot))
            best[j], prev[j] = tot[k] + pen, k
        cuts, j = [], int(prev[n])
        while j > 0:
            cuts.append(j)
            j = int(prev[j])
        return best[n], sorted((start + c) % n for c in [0] + cuts)

    def tls(idx, along=None):  # along: the normal of an axis line, None a free one
        if along is None:
            return _fit_line(x[idx], y[idx], wt[idx])[:2]
        dd = -float(np.sum(wt[idx] * (x[idx] * along[0] + y[idx] * along[1]))
                    / np.sum(wt[idx]))
        return (along, dd) if dd >= 0 else (-along, -dd)

    def direction(i, j):  # the normal the cost of run [i, j) chose (None: free)
        if normals is None:
            return None
        free, along = residuals(i, j)
        k = int(np.argmin(along))
        if free + free_pen < along[k]:
            return None
        return np.array(normals[k])

    def outline(weights):
        """The polygon of the optimal runs under these weights."""
        prepare(weights)
        total, cuts = segment(0)
        for s in cuts[1:2]:  # the optimum again from a start on one of its own cuts
            t2, c2 = segment(s)
            if t2 < total - 1e-12:
                total, cuts = t2, c2
        cuts = sorted(set(cuts))
        if len(cuts) < 3:
            return None
        runs = [(cuts[k], cuts[(k + 1) % len(cuts)] + (n if k == len(cuts) - 1 else 0))
                for k in range(len(cuts))]
        return join(runs, [run_line(i, j) for i, j in runs])

    def run_line(i, j):
        idx = np.arange(i, j) % n
        along = direction(i, j)
        nrm, dd = tls(idx, along)
        for _ in range(ENVELOPE_ITERATIONS):
            # furniture stands in front of a wall: refit on the points not nearer the
            # camera than the line by more than ENVELOPE_TOL of their distance
            front = (x[idx] * nrm[0] + y[idx] * nrm[1] + dd) > ENVELOPE_TOL * d[idx]
            keep = idx[~front]
            if len(keep) < max(min_run, len(idx) // 2) or len(keep) == len(idx):
                break
            nrm, dd = tls(keep, along)
        return nrm, dd

    def join(runs, lines):
        corners = []
        for k, (_, j) in enumerate(runs):
            a, b = lines[k], lines[(k + 1) % len(lines)]
            p = _intersect(a, b) if abs(a[0][0] * b[0][1] - a[0][1] * b[0][0]) > \
                math.sin(math.radians(10)) else None
            la, lb = lon[(j - 1) % n], lon[j % n]  # the ray between the runs
            ray_lon = la + ((lb - la) % (2 * np.pi)) / 2
            seen = np.array([x[(j - 1) % n] + x[j % n], y[(j - 1) % n] + y[j % n]]) / 2
            if p is not None and hid[(j - 1) % n] and hid[j % n] and behind_hidden(p):
                corners.append(p)  # a corner hidden behind tall furniture
                continue
            # a corner is where the points pass from one wall to the next: lines that
            # meet far from there (two walls of a smooth bulge) are joined along the
            # ray instead
            reach = CORNER_REACH * np.linalg.norm(seen)
            if p is None and OCCLUSION_JOG:
                # parallel walls, one seen past the end of the other (a corner hides
                # the wall between them): the nearer wall ends at that corner, on the
                # ray of its last point, and the hidden wall runs from there straight
                # back to the farther one (a jog anywhere else would stand in front
                # of the farther wall's seen points or leave the nearer one's)
                near_a = a[1] <= b[1]
                k_near = (j - 1) % n if near_a else j % n
                near, far = (a, b) if near_a else (b, a)
                pt = np.array([x[k_near], y[k_near]])
                c = _ray_point(near, lon[k_near])
                if c is not None and np.linalg.norm(c - pt) <= CORNER_REACH * d[k_near]:
                    foot = c - (far[0] @ c + far[1]) * far[0]
                    corners.extend([c, foot] if near_a else [foot, c])
                    continue
            if p is None or np.linalg.norm(p - seen) > reach:
                pa, pb = _ray_point(a, ray_lon), _ray_point(b, ray_lon)
                if pa is None or pb is None or max(np.linalg.norm(pa - seen),
                                                   np.linalg.norm(pb - seen)) > reach:
                    # lines nearly along the ray: the feet of the seen point on each
                    pa, pb = (seen - (ln[0] @ seen + ln[1]) * ln[0] for ln in (a, b))
                corners.extend([pa, pb])
            else:
                corners.append(p)
        poly = _drop_duplicates(np.array(corners, float), 1e-6 * float(np.median(d)))
        if len(poly) < 3 or polygon_area(poly) <= 0 or not is_simple(poly) or \
                not point_in_polygon(poly, 0.0, 0.0):
            return None
        return poly

    poly = outline(base)
    if poly is None or FREE_SPACE_WEIGHT <= 1:
        return poly
    # seen free space: the walls' points lie on or inside the room. Points well beyond
    # the polygon (a wall seen past a nearer corner, absorbed as a few cheap far
    # points into a neighbour's line) count FREE_SPACE_WEIGHT times in a second pass
    reach = ray_distance(poly, np.stack([x, y], 1) / np.maximum(d, 1e-12)[:, None])
    out = _long_runs(d > (1 + FREE_SPACE_TOL) * reach, FREE_SPACE_RUN)
    if not out.any():
        return poly
    # (a hidden column's point is a lower bound: beyond the polygon it counts in full)
    again = outline(np.where(out, FREE_SPACE_WEIGHT / np.maximum(d, 1e-9) ** 2, base))
    return poly if again is None else again


def _long_runs(mask, min_len):
    """``mask`` with its circular runs shorter than ``min_len`` cleared."""
    n = len(mask)
    if mask.all() or not mask.any():
        return mask.copy()
    out = np.zeros(n, bool)
    start = int(np.flatnonzero(~mask)[0])
    run = []
    for i in (start + np.arange(n + 1)) % n:
        if mask[i] and i != start:
            run.append(int(i))
            continue
        if len(run) >= min_len:
            out[run] = True
        run = []
    return out


FRAME_AXES = True  # one listed axis of a Manhattan frame brings the other (False: both listed)


def _column_polygon(dist, fy, cy, scale, metric, mode, manhattan_frame, ceiling_seen,
                    outline="lines", wall_directions=None, edges=None, ceiling_reach=None,
                    hidden=None, ceiling_met=None):
    """Fallback: per column the horizontal distance of its wall pixels between the
    floor and ceiling edges (their upper quartile, so furniture in front counts
    little), smoothed, and its outline as straight walls (``outline="lines"``,
    :func:`_line_polygon`; ``"trace"``: Douglas-Peucker, as before). ``hidden``: the
    columns whose walls tall furniture hides (:func:`_hidden_columns`), which weigh
    HIDDEN_WEIGHT in the outline (their distances are lower bounds: the walls on either
    side run on to meet behind them); ``ceiling_met``: the ceiling's reach where a wall
    is seen meeting it (NaN elsewhere), for the rules on notches (NOTCH_MET); ``edges``:
    the image's lines (:func:`image_edges`), which the walls move onto; where some
    walls' feet lie in front of their ceiling edges (EDGE_FOOT_CEILING), or at least
    EDGE_PAIR_CEILING walls' feet confirm theirs (each over EDGE_PAIR_CEILING_SHARE of
    its view, their median EDGE_PAIR_CEILING_MIN or more off), the ceiling's height
    ``cy`` is scaled by the median of their factors and the walls move onto the edges
    again; where a foot under a ceiling line that meets its neighbour's at a corner says
    another height (:func:`_ceiling_from_corners`), that is the ceiling's, the walls move
    onto the edges at it, and walls that no line places move onto such lines
    (:func:`_onto_ceiling_corners`)."""
    if mode == "manhattan":
        directions, free = [0.0, 90.0], math.inf
    elif mode == "auto" and manhattan_frame and wall_directions is not None and \
            ({0.0, 90.0} <= set(wall_directions) or
             FRAME_AXES and {0.0, 90.0} & set(wall_directions)):
        # an axis of align's Manhattan frame that the lines confirm brings the other one,
        # also where that had too few lines to be listed
        directions = list(wall_directions) + [a for a in (0.0, 90.0)
                                              if FRAME_AXES and a not in wall_directions]
        free = FREE_WALL_PENALTY
    else:
        directions, free = None, math.inf
    axes = directions is not None
    # the outline in units of LINE_UNIT per camera height: the dynamic programming's
    # residuals are lengths², so the same room in metres and in the network's own
    # units (fit --camera-height or not) would otherwise get different walls
    unit = LINE_UNIT / fy
    weights = None if hidden is None else np.where(hidden, HIDDEN_WEIGHT, 1.0)
    poly = _line_polygon(dist * unit, directions=directions, free_penalty=free,
                         weights=weights) \
        if outline == "lines" else None
    poly = poly / unit if poly is not None else None
    if poly is None:
        poly = _trace_polygon(dist)
    if mode == "manhattan":
        square = _manhattanise(poly)
        poly = square if is_simple(square) else poly
    elif mode == "auto" and manhattan_frame:  # only the edges near x or z snap
        poly = _snap_near_axes(poly, SNAP_DEG, min_free=0.5 * float(np.median(dist)),
                               grazing_deg=GRAZING_EDGE_DEG)
    notch_met = ceiling_met if NOTCH_MET else None
    if axes:
        poly = _bridge_openings(poly, max(OPENING_WIDTH, MIN_WALL) * fy, ceiling_reach,
                                notch_met, OPENING_WIDE * fy, ceiling_met)
    poly = _bridge_views(poly, max(OPENING_WIDTH, MIN_WALL) * fy, ceiling_reach,
                         OPENING_WIDE * fy, ceiling_met)
    if axes:
        poly = _drop_ramp_jogs(_drop_short_walls(poly, MIN_WALL * fy, notch_met), dist)
    if edges is not None and len(poly) >= 3 and point_in_polygon(poly, 0.0, 0.0):
        def onto_edges(c, ratios=None):
            p = _merge_jogs(_fill_notches(poly, edges, fy, c, notch_met), edges, fy, c)
            p = _corner_feet(_fit_edges(p, edges, fy, c, dist, ratios), edges, fy, c)
            if mode != "manhattan":
                p = _cut_corners(p, edges, fy, c, dist)
            return _snap_occluding_corners(p, edges, fy, c)
        ratios = []
        moved = onto_edges(cy, ratios)
        front = [r for r, in_front in ratios if in_front]
        paired = [r for r, in_front in ratios if not in_front]
        factors = front + (paired if EDGE_PAIR_CEILING and len(paired) >= EDGE_PAIR_CEILING
                           and abs(math.log(np.median(paired))) >= math.log(EDGE_PAIR_CEILING_MIN)
                           else [])
        if factors and EDGE_FOOT_CEILING:  # feet in front of their ceiling edges, or
            # enough of the feet that place walls: the ceiling plane is off by their factor
            cy *= float(np.median(factors))
            moved = onto_edges(cy)
        corners, window = _ceiling_from_corners(moved, edges, fy, cy), EDGE_CEILING_ALONE_WINDOW
        if corners != cy:  # the ceiling lines meeting at the corners say another height
            again = onto_edges(corners)  # (judged before the walls it would then move)
            if _support_share(edge_support(again, edges, fy, corners)) >= \
                    _support_share(edge_support(moved, edges, fy, cy)) + CEILING_CORNER_GAIN:
                cy, moved, window = corners, again, EDGE_WINDOW_WIDE  # the network is off
        poly = _onto_ceiling_corners(moved, edges, fy, cy, window)
        if EDGE_SLIVERS:  # a wall the edges' moves left a few centimetres long goes
            poly = _drop_slivers(poly, SLIVER * fy)
    if len(poly) < 3 or not point_in_polygon(poly, 0.0, 0.0):
        raise ProcessingError("the walls do not close a polygon around the camera")
    out = _result(poly, fy, cy, scale, metric, mode, manhattan_frame, ceiling_seen, edges)
    out["evidence"] = "columns"
    return out


# -- the image's floor and ceiling edges ------------------------------------------------

EDGE_DIR_DEG = 2.0  # an image line's direction in the plan within this of the wall's
EDGE_WINDOW = 1.35  # a wall moves to the image's edges at most this factor nearer or farther
EDGE_WINDOW_WIDE = 2.0  # ... and, with no evidence in that window, up to this factor farther
# onto a ceiling edge its foot confirms (EDGE_FLOOR_RISE; 1.35: off)
EDGE_TOL = 0.02  # lines within this relative distance of each other count as one edge
EDGE_SLIVERS = True  # walls under SLIVER left by the moves onto the edges go (False: stay)
EDGE_KEEP = 0.02  # a wall this near its edges' distance stays (LSD's scatter; 0: moves)
EDGE_BRACKET = 0.12  # a wall between its ceiling edge and a foot line this near beyond stays
# (-1: off)
EDGE_FLOOR_RISE = 1.12  # floor-side lines up to this factor beyond the ceiling edge confirm it
EDGE_FLOOR_RISE_FAR = 1.2  # ... and up to this one where no ceiling edge has lines that near
# (a tall baseboard or cable duct, a ceiling's height a few % high; 0: off)
EDGE_CEILING_SHARE = 0.25  # the ceiling edge's lines span at least this share of the view
EDGE_MIN_DEG = 2.0  # the floor-side and the ceiling lines each span at least this
EDGE_MIN_LAT_DEG = 3.0  # floor lines below, ceiling lines above this latitude
EDGE_NEIGHBOUR_DEG = 20.0  # a wall moves only between neighbours at least this far off
EDGE_FOOT_SHARE = 0.5  # no ceiling edge: a floor line this share of the view, with a line up to
# EDGE_FLOOR_RISE beyond it (the top of its baseboard), is the wall's foot (inf: no foot alone) ...
EDGE_FOOT_SHARE_SHARP = 0.35  # ... or this share where the lines are sharp (edges["sharp"]:
# their baseboard tops are found with them; EDGE_FOOT_SHARE: as before; inf with it: no
# foot alone)
EDGE_FOOT_KEEP = 0.06  # ... where the wall is farther than this from it (a baseboard's own depth
# and its shadow put the foot's line 1-3 % in front of the wall) ...
EDGE_FOOT_KEEP_SHARP = 0.02  # ... or this where the lines are sharp (edges["sharp"]: there
# EDGE_FOOT_DEPTH takes a typical baseboard's depth off, and a wall 3-6 % beyond its foot
# stood on its baseboard's top; EDGE_FOOT_KEEP: as before)


def image_edges(rgb, segments=None):
    """The panorama's horizontal line segments, as candidate floor and ceiling edges.

    rgb : (H, W, 3) uint8 in the bundle's (aligned) frame; ``segments`` ((N, 2, 3) end
    rays in that frame, :func:`bundle_segments`), when given, are the segments instead
    of those LSD finds on ``rgb``. Returns a dict of arrays, one
    entry per segment wholly below or above the horizon: ``normal`` (N, 2) the plan
    normal of its line pointing away from the camera, ``k`` (N,) its distance from the
    camera per unit of height (a line at height |y| lies k·|y| away in the plan;
    :func:`room_layout` adds EDGE_FOOT_DEPTH to the floor lines', their walls'),
    ``floor`` (N,) bool (below the horizon), ``lon`` (N,) the longitude of its middle,
    ``span`` (N,) its angular length in radians, ``ends`` (N, 2) the longitudes of its
    two ends; and the vertical segments (a room's corners, a door's jambs):
    ``v_lon`` (M,) their longitudes, ``v_lat`` (M, 2) the latitudes of their ends,
    lower first.
    """
    from popup_cli.align import line_normals, segment_normals

    if segments is None:
        n, weight, ends = line_normals(rgb)
    else:
        ends = np.asarray(segments, np.float64).reshape(-1, 2, 3)
        n, weight = segment_normals(ends)
    lat = np.arcsin(np.clip(ends[..., 1], -1, 1))
    vert = np.abs(n[:, 1]) < math.sin(math.radians(VERTICAL_DEG))
    v_mid = ends[vert].sum(1)
    verticals = {"v_lon": np.arctan2(v_mid[:, 0], -v_mid[:, 2]), "v_lat": np.sort(lat[vert], 1)}
    horiz = np.hypot(n[:, 0], n[:, 2])
    low = math.radians(EDGE_MIN_LAT_DEG)
    floor, ceil = (lat < -low).all(1), (lat > low).all(1)
    keep = (floor | ceil) & (horiz > 1e-6)
    n, weight, ends, floor, horiz = n[keep], weight[keep], ends[keep], floor[keep], horiz[keep]
    mid = ends.sum(1)
    plan = n[:, [0, 2]] / horiz[:, None]
    plan *= np.where((plan * mid[:, [0, 2]]).sum(1) < 0, -1.0, 1.0)[:, None]
    return {"normal": plan, "k": np.abs(n[:, 1]) / horiz, "floor": floor,
            "lon": np.arctan2(mid[:, 0], -mid[:, 2]), "span": weight,
            "ends": np.arctan2(ends[..., 0], -ends[..., 2]), **verticals}


VERTICAL_DEG = 1.0  # a line segment whose great circle's normal lies this near the horizon
# is vertical (an aligned panorama's: within its alignment's error)
CORNER_SNAP_DEG = 1.5  # an occluding corner of the columns' outline moves onto a vertical
# segment this near it in longitude ... (0: stays)
CORNER_SNAP_COVER = 0.5  # ... that covers this share of the wall's height seen at the corner


def _vertical_edge(edges, lon, r, fy, cy, tol_deg):
    """The image's vertical edge at a room corner seen at longitude ``lon``, ``r`` away
    (the floor −fy, the ceiling cy): of the vertical segments within ``tol_deg`` of it,
    grouped by longitude (lines that cross an edge split it), the group covering most
    of the corner's height as seen. Returns (the share of that height it covers, its
    cover-weighted longitude, the height its top reaches as a share of the corner's from
    floor to ceiling), or None where no segment is near."""
    low, high = -math.atan2(fy, r), math.atan2(cy, r)
    rel = _angle_diff(edges["v_lon"], lon)
    cover = np.maximum(np.minimum(edges["v_lat"][:, 1], high) -
                       np.maximum(edges["v_lat"][:, 0], low), 0.0)
    near_v = np.flatnonzero((np.abs(rel) <= math.radians(tol_deg)) & (cover > 0))
    if not len(near_v):
        return None
    group = np.abs(rel[near_v][:, None] - rel[near_v][None, :]) < math.radians(VERTICAL_DEG / 2)
    total = group @ cover[near_v]
    k = int(np.argmax(total))
    members = near_v[group[k]]
    top = min(float(edges["v_lat"][members, 1].max()), high)
    return float(total[k] / (high - low)), \
        lon + float(np.average(rel[members], weights=cover[members])), \
        (r * math.tan(top) + fy) / (cy + fy)


def _snap_occluding_corners(poly, edges, fy, cy):
    """The columns' outline with each occluding corner (the nearer end of a wall the
    camera cannot see: a jog along a ray, or one seen from behind) moved along its
    wall onto the image's vertical edge there: of the vertical segments within
    CORNER_SNAP_DEG of it, grouped by longitude (lines that cross an edge split it),
    the group covering most of the corner's height from floor (−fy) to ceiling (cy) as
    seen, where that is CORNER_SNAP_COVER of it or more. The jog's far end follows on
    the far wall, along the new ray (a jog along a ray) or square to the far wall. The
    columns put the corner at a jump of their distances, a column or two off on exact
    maps and more where a network's depth blurs the jump; the photo's edge is sharp."""
    poly = np.asarray(poly, float)
    n = len(poly)
    if CORNER_SNAP_DEG <= 0 or edges is None or not len(edges.get("v_lon", ())) or n < 4:
        return poly

    def steps(poly):  # each corner's longitude and the turn to the next corner's
        lon = np.arctan2(poly[:, 0], -poly[:, 1])
        return lon, _angle_diff(np.roll(lon, -1), lon)
    lon, step = steps(poly)
    turn = 1.0 if np.sum(step) > 0 else -1.0  # the order the visible walls go round
    for i in range(n):  # the wall from corner i to i + 1
        if turn * step[i] > math.radians(0.2):
            continue  # seen from in front
        j = (i + 1) % n
        near, far = (i, j) if np.hypot(*poly[i]) < np.hypot(*poly[j]) else (j, i)
        side = (near - 1) % n if near == i else (near + 1) % n  # its visible wall's far end
        beyond = (far + 1) % n if far == j else (far - 1) % n
        c, r = poly[near], float(np.hypot(*poly[near]))
        got = _vertical_edge(edges, lon[near], r, fy, cy, CORNER_SNAP_DEG)
        if got is None or got[0] < CORNER_SNAP_COVER:
            continue
        t = got[1]
        near_line, far_line = _edge_line(poly[side], c), _edge_line(poly[far], poly[beyond])
        c2 = _ray_point(near_line, t)
        if c2 is None or np.hypot(*(c2 - c)) > 0.1 * r:
            continue
        if abs(step[i]) < math.radians(0.2):  # along the ray: the far end on the new ray
            f2 = _ray_point(far_line, t)
        else:  # square to the far wall
            f2 = c2 - (far_line[0] @ c2 + far_line[1]) * far_line[0]
        if f2 is None:
            continue
        cand = poly.copy()
        cand[near], cand[far] = c2, f2
        if is_simple(cand) and point_in_polygon(cand, 0.0, 0.0):
            poly = cand
            lon, step = steps(poly)
    return poly


def _meets(prev, nxt, u):
    """Whether the neighbouring walls (lines ``prev`` and ``nxt``) meet a wall of plan
    normal u at EDGE_NEIGHBOUR_DEG or more (a wall moves only between such)."""
    return min(abs(prev[0][0] * u[1] - prev[0][1] * u[0]),
               abs(nxt[0][0] * u[1] - nxt[0][1] * u[0])) >= \
        math.sin(math.radians(EDGE_NEIGHBOUR_DEG))


def _moved_wall(poly, i, prev, line, nxt):
    """The outline with wall i on ``line`` (its corners where the neighbours ``prev`` and
    ``nxt`` meet it), or None where they do not meet it, or the outline would not stay
    simple, around the camera and every edge its own way round."""
    pa, pb = _intersect(prev, line), _intersect(line, nxt)
    if pa is None or pb is None:
        return None
    n = len(poly)
    cand = poly.copy()
    cand[i], cand[(i + 1) % n] = pa, pb
    old_t = np.roll(poly, -1, 0) - poly
    new_t = np.roll(cand, -1, 0) - cand
    if (np.sum(old_t * new_t, 1) <= 0).any() or not is_simple(cand) or \
            not point_in_polygon(cand, 0.0, 0.0):
        return None
    return cand


CORNER_FOOT_DEG = 0.8  # a wall that no edge places moves onto a floor line along it where that
# puts one of its corners within this of the image's vertical edge there (0: never) ...
CORNER_FOOT_COVER = 0.5  # ... covering this share of the corner's height as seen (its
# segments' covers summed)
CORNER_FOOT_TOP = 0.8  # ... and reaching this share of its height from the floor to the
# ceiling (a door's jamb or a wardrobe's side stops short of the ceiling; 0: anywhere) ...
CORNER_FOOT_NEARER = 1.2  # ... when the foot lies at most this factor nearer than the wall
# (farther: up to EDGE_WINDOW; a foot far in front is furniture's: the hotel's wardrobe)


def _corner_feet(poly, edges, fy, cy):
    """The outline with each wall that the image's edges do not place (neither
    :func:`_edge_offset` nor :func:`_foot_offset`, nor within EDGE_KEEP of a long ceiling
    edge alone, :func:`_ceiling_alone`, or of the edges in EDGE_WINDOW_WIDE: a far wall
    whose foot spans too little of its view to tell it from a bench's, and no ceiling edge)
    moved onto a floor line along it (a cluster of lines within EDGE_TOL spanning
    EDGE_MIN_DEG, in :func:`_wall_lines`' window, at most CORNER_FOOT_NEARER nearer) where
    the corner it then makes with a neighbour lies within CORNER_FOOT_DEG of a vertical edge
    covering CORNER_FOOT_COVER of the corner's height as seen and reaching CORNER_FOOT_TOP
    of the way up to the ceiling (:func:`_vertical_edge`): a foot and a room's corner agree,
    where a bench's foot would need a room-high edge exactly at its end. A wall already on
    such a line, or with a corner already on such an edge, stays; the longest lines first,
    the widest walls in view first, each move keeping the outline simple, around the camera
    and every edge its own way round. Only where the lines are sharp (``edges["sharp"]``: a
    photo's segments, or LSD on EDGE_FOOT_DEPTH_COLUMNS): at 512 columns CORNER_FOOT_DEG is
    about a pixel, and a neighbour a few per cent off (or a tall cupboard's edge) put a wall
    that lay right on its depth onto a foot in front."""
    poly = np.asarray(poly, float)
    n = len(poly)
    if CORNER_FOOT_DEG <= 0 or edges is None or not edges.get("sharp") or \
            not len(edges.get("v_lon", ())) or n < 3:
        return poly

    def on_edge(p):
        got = _vertical_edge(edges, math.atan2(p[0], -p[1]), float(np.hypot(*p)), fy, cy,
                             CORNER_FOOT_DEG)
        return got is not None and got[0] >= CORNER_FOOT_COVER and got[2] >= CORNER_FOOT_TOP
    lon = np.arctan2(poly[:, 0], -poly[:, 1])
    views = [_arc(lon[i], lon[(i + 1) % n])[1] for i in range(n)]
    for i in np.argsort(views)[::-1]:
        f = _wall_frame(poly, i)
        if f is None:
            continue
        u, d0 = f[0], f[1]
        view = _arc(f[2], f[3])[1]  # (its neighbours' moves change it)
        a, b = poly[i], poly[(i + 1) % n]
        prev = _edge_line(poly[(i - 1) % n], a)
        nxt = _edge_line(b, poly[(i + 2) % n])
        if not _meets(prev, nxt, u):
            continue
        idx = _wall_lines(edges, *f, fy, cy)
        if _edge_offset(edges, idx, fy, cy, view) is not None or \
                _foot_offset(edges, idx, fy, view) is not None or on_edge(a) or on_edge(b):
            continue
        wide = _wall_lines(edges, *f, fy, cy, far=EDGE_WINDOW_WIDE)
        if any(d is not None and abs(d - d0) <= EDGE_KEEP * d0 for d in
               (_ceiling_alone(edges, idx, d0, cy, view),
                _edge_offset(edges, wide, fy, cy, view, far_rise=False))):
            continue  # where _fit_edges put it: a long ceiling edge alone, or the wide window
        idx = idx[edges["floor"][idx]]
        logd, span = np.log(edges["k"][idx] * fy), edges["span"][idx]
        agree = np.abs(logd[None, :] - logd[:, None]) < EDGE_TOL
        cluster = agree.astype(float) @ span
        if (cluster[np.abs(logd - math.log(d0)) < EDGE_TOL] >= math.radians(EDGE_MIN_DEG)).any():
            continue  # on a foot already
        for j in np.argsort(-cluster):
            if cluster[j] < math.radians(EDGE_MIN_DEG):
                break
            d = _mean_distance(logd, span, agree[j])
            if d * CORNER_FOOT_NEARER < d0:
                continue
            cand = _moved_wall(poly, i, prev, (u, -d), nxt)
            if cand is not None and (on_edge(cand[i]) or on_edge(cand[(i + 1) % n])):
                poly = cand
                break
    return poly


CUT_DEG = 10.0  # a corner's cut (a chamfer) runs at least this far off both walls it joins
# (0: no cuts) ...
CUT_SHARE = 0.5  # ... where ceiling lines along it (within EDGE_DIR_DEG and EDGE_TOL) cover
# this share of its view
CUT_STEPS = 2  # ... in place of one corner or of up to this many walls between the two, each
# at most EDGE_JOG_MAX long (a staircase of jogs the columns' outline made of a chamfer on a
# Manhattan frame's axes; 0: corners only)
CUT_RMS = 0.8  # ... where it explains the columns' distances with at most this share of the
# corner's relative RMS error (1: as well; inf: no test)
CUT_TURN_DEG = 135.0  # ... and the two walls turn by at most this (a spike's walls, nearly
# end-on, need no chamfer)


def _cut_corners(poly, edges, fy, cy, measured=None):
    """The outline with its corners cut where the ceiling's lines say so. A cut (a
    chamfer) is a wall CUT_DEG or more off the two walls it joins, which turn by at
    most CUT_TURN_DEG, whose ceiling lines cover CUT_SHARE of its view (the lines that
    propose it span EDGE_MIN_DEG or more). It meets both walls within their lengths,
    leaving each at least MIN_WALL camera heights (``fy``), in place of the corner
    between them or of up to CUT_STEPS walls there, each at most EDGE_JOG_MAX camera
    heights, shorter than the cut and CUT_DEG or more off it (a staircase of jogs, not
    a wall). It is itself at least MIN_WALL long, seen at both ends at least
    GRAZING_EDGE_DEG from end-on, keeps the outline simple and around the camera, and
    explains the columns' distances ``measured`` (when given) over its view with at
    most CUT_RMS of the corner's relative RMS error (:func:`_explains_cut`). The cut
    whose lines cover the widest view first, until none is left. (On a Manhattan
    frame's axes the columns' outline makes a short wall at another angle a corner or
    a staircase of jogs: large room 16's 1.3 m chamfer 3.6 m away, 34° off one wall.)"""
    poly = np.asarray(poly, float)
    if CUT_DEG <= 0 or edges is None or not len(edges["k"]) or len(poly) < 4:
        return poly
    ceil = np.flatnonzero(~edges["floor"] & (edges["span"] >= math.radians(EDGE_MIN_DEG)))
    normal, dist, lon = edges["normal"], edges["k"] * cy, edges["lon"]
    sin_cut, cos_dir = math.sin(math.radians(CUT_DEG)), math.cos(math.radians(EDGE_DIR_DEG))
    sin_grazing = math.sin(math.radians(GRAZING_EDGE_DEG))
    cos_turn = math.cos(math.radians(CUT_TURN_DEG))
    min_len = MIN_WALL * fy
    for _ in range(len(poly)):
        n, best = len(poly), None
        for i in range(n):
            r = np.roll(poly, -i, 0)  # wall A = r[0] r[1], corners r[1] .. r[m], wall B after
            for m in range(1, min(CUT_STEPS + 1, n - 2) + 1):
                a0, a1, b0, b1 = r[0], r[1], r[m], r[(m + 1) % n]
                ta, tb = a1 - a0, b1 - b0
                la, lb = np.hypot(*ta), np.hypot(*tb)
                steps = np.diff(r[1:m + 1], axis=0)  # the walls it replaces
                step_len = np.hypot(*steps.T)
                if min(la, lb) <= min_len or ta @ tb < cos_turn * la * lb or \
                        (step_len > EDGE_JOG_MAX * fy).any():
                    continue
                c = ceil[(np.abs(normal[ceil] @ ta) >= sin_cut * la) &
                         (np.abs(normal[ceil] @ tb) >= sin_cut * lb)]
                # where each line (u·p = d) meets A and B, as shares of their lengths
                sa = (dist[c] - normal[c] @ a0) / (normal[c] @ ta)
                sb = (dist[c] - normal[c] @ b0) / (normal[c] @ tb)
                ps, qs = a0 + sa[:, None] * ta, b0 + sb[:, None] * tb
                t = qs - ps
                length = np.hypot(*t.T)
                ok = (sa * la >= min_len) & (sa < 1) & (sb > 0) & ((1 - sb) * lb >= min_len) & \
                    (length >= min_len)  # (the outline keeps no shorter wall either)
                for e in (ps, qs):  # seen off end-on at both ends (an L's hidden arm is not)
                    ok &= np.abs(t[:, 0] * e[:, 1] - t[:, 1] * e[:, 0]) >= \
                        sin_grazing * length * np.hypot(*e.T)
                for s, s_len in zip(steps, step_len):  # a staircase's jogs: shorter than
                    ok &= (s_len < length) & (np.abs(normal[c] @ s) >= sin_cut * s_len)  # and off it
                lp, lq = np.arctan2(ps[:, 0], -ps[:, 1]), np.arctan2(qs[:, 0], -qs[:, 1])
                s0, sv = _arcs(np.stack([lp, lq], 1))
                ok &= (lon[c] - s0) % (2 * math.pi) < sv  # the line proposes a cut it lies in
                for j, p, q, j0, jv in zip(c[ok], ps[ok], qs[ok], s0[ok], sv[ok]):
                    if best is not None and jv <= best[0]:
                        continue  # (covering at most all of a narrower view)
                    along = (normal @ normal[j] > cos_dir) & ~edges["floor"] & \
                        (np.abs(np.log(np.maximum(dist, 1e-12) / dist[j])) < EDGE_TOL) & \
                        ((lon - j0) % (2 * math.pi) < jv)
                    share = _covered(edges["ends"][along], j0, jv)
                    if share < CUT_SHARE or (best is not None and share * jv <= best[0]):
                        continue
                    cand = np.vstack([r[:1], p, q, r[m + 1:]])
                    if not is_simple(cand) or not point_in_polygon(cand, 0.0, 0.0):
                        continue
                    if measured is not None and not _explains_cut(measured, r, cand):
                        continue
                    best = (share * jv, cand)
        if best is None:
            return poly
        poly = best[1]
    return poly


def _explains_cut(measured, poly, cand):
    """Whether the cut outline ``cand`` (:func:`_cut_corners`: its corners 1 and 2 the
    cut's ends) explains the columns' distances ``measured`` over the cut's view with
    at most CUT_RMS of ``poly``'s relative RMS error there (True with under 3 columns
    there)."""
    cols, rays = _arc_columns(len(measured), math.atan2(cand[1, 0], -cand[1, 1]),
                              math.atan2(cand[2, 0], -cand[2, 1]))
    if cols.sum() < 3:
        return True
    with np.errstate(divide="ignore", invalid="ignore"):
        old = np.log(ray_distance(poly, rays) / measured[cols])
        new = np.log(ray_distance(cand, rays) / measured[cols])
    if not (np.isfinite(old).all() and np.isfinite(new).all()):
        return False
    return math.sqrt(np.mean(new ** 2)) <= CUT_RMS * math.sqrt(np.mean(old ** 2))


def _wall_frame(poly, i):
    """Wall i of an outline: its plan normal u away from the camera, its distance d0
    and the longitudes of its two ends (None when it faces away)."""
    n = len(poly)
    a, b = poly[i], poly[(i + 1) % n]
    nrm, d = _edge_line(a, b)
    u, d0 = (nrm, -d) if d < 0 else (-nrm, d)
    if d0 <= 0:
        return None
    return u, d0, math.atan2(a[0], -a[1]), math.atan2(b[0], -b[1])


def _wall_lines(edges, u, d0, lon_a, lon_b, fy, cy, dir_deg=EDGE_DIR_DEG, far=None):
    """The indices of the image's lines along a wall (plan normal u, d0 away, seen
    between longitudes lon_a and lon_b; along it: within ``dir_deg`` of its direction)
    whose middles lie in its view and whose distances (floor lines at −fy, ceiling lines
    at cy) are within EDGE_WINDOW of d0."""
    lon_a, view = _arc(lon_a, lon_b)  # the shorter arc: the camera sees the wall's face
    inside = (edges["lon"] - lon_a) % (2 * math.pi) < view
    along = edges["normal"] @ u > math.cos(math.radians(dir_deg))
    dist = edges["k"] * np.where(edges["floor"], fy, cy)
    ratio = np.log(np.maximum(dist, 1e-12) / d0)
    near = (ratio > -math.log(EDGE_WINDOW)) & \
        (ratio < math.log(max(EDGE_WINDOW, far or EDGE_WINDOW)))
    return np.flatnonzero(inside & along & near)


EDGE_FOOT_FRONT = 1.08  # no floor-side lines confirm a ceiling edge: a long foot up to this
# factor in front of it places the wall (the ceiling plane too high; 1: never) ...
EDGE_FOOT_FRONT_MIN = 0.05  # ... where more than EDGE_TOL and this (camera heights) in front,
EDGE_FOOT_FRONT_VIEW = 30.0  # ... along a wall seen over this many degrees (a short wall's
# view is easily a piece of furniture's foot)
EDGE_FOOT_CEILING = True  # such feet set the ceiling's height: the plane's times the median of
# their distances over their ceiling edges', the edges then fitted again (False: the plane's)
EDGE_PAIR_CEILING = 3  # ... and so do the feet that confirm their walls' ceiling edges
# (EDGE_PAIR_FOOT's window), where at least this many walls have one (0, or EDGE_PAIR_FOOT
# = 1: never) ...
EDGE_PAIR_CEILING_SHARE = 0.1  # ... spanning this share of the wall's view (also where too
# short to place the wall; the median of all these factors and those of feet in front) ...
EDGE_PAIR_CEILING_MIN = 1.01  # ... when their median is at least this factor off (nearer is
# LSD's scatter; the walls then move onto the edges again, and a change of 0.2 % in the
# ceiling's height moved an exact chamfer by 8 cm)
EDGE_FOOT_DEPTH = 0.01  # a wall lies this far (camera heights) behind a floor line: its foot
# is its baseboard's, which stands that far in front (1.5 cm at 1.5 m; 0: on the line) ...
EDGE_FOOT_DEPTH_COLUMNS = 1024  # ... where LSD ran on an RGB this wide, or the lines are a
# photo's segments (predict finds them at up to 1024 columns; the bundle does not record
# how many, so a photo narrower than 1024 counts too); at fewer, a far wall's baseboard is
# a pixel or two tall and LSD's line at its foot lies up to a pixel beyond it


EDGE_PAIR_FOOT = 1.04  # a wall whose floor-side lines confirm its ceiling edge goes onto the
# nearest of them, its foot, where that lies up to this factor beyond the edge (1: onto the
# ceiling edge, as before) ...
EDGE_PAIR_FOOT_SHARE = 0.25  # ... and spans, with the lines within EDGE_TOL of it, this share
# of the view (a baseboard's top lies 4-12 % beyond its foot; the ceiling edge, taken at the
# ceiling plane, lies as far off as that plane, 2-4 % on a network's maps)


def _mean_distance(logd, span, m):
    """The distance of the lines ``m`` of an edge as one: the mean of their log distances
    ``logd``, weighted by their ``span``."""
    return float(np.exp(np.average(logd[m], weights=span[m])))


def _edge_offset(edges, idx, fy, cy, view, foot=False, far_rise=True, ratios=None):
    """The distance of a wall from its image edges (lines ``idx`` along it, seen over
    ``view`` radians), or None: the distance of its ceiling lines (taken at cy; those
    within EDGE_TOL of each other, spanning EDGE_CEILING_SHARE of the view) that its
    floor-side lines (taken at −fy) confirm at that distance or up to EDGE_FLOOR_RISE
    beyond, as a wall's foot and the top of its baseboard lie; the pair with the most
    span of both, each at least EDGE_MIN_DEG. The nearest of those floor-side lines
    (from EDGE_TOL in front of the edge), when it lies at most EDGE_PAIR_FOOT beyond the
    edge's distance and spans EDGE_PAIR_FOOT_SHARE of the view with the lines within
    EDGE_TOL of it, is the wall's foot, and their distance (span-weighted) is the wall's:
    taken at the floor, it needs no ceiling height, while the ceiling edge lies as far
    off as the ceiling plane (a network's, 2-4 % off). Else, along a wall seen over
    EDGE_FOOT_FRONT_VIEW, where a long foot (its lines within EDGE_TOL of the farthest,
    spanning EDGE_FOOT_SHARE of the view) lies in front of such a ceiling edge by more
    than EDGE_TOL and EDGE_FOOT_FRONT_MIN camera heights, up to EDGE_FOOT_FRONT, the
    foot's distance (:func:`_foot_in_front`): the ceiling plane is that much too high
    (a network's, a few per cent off), and a far wall's ceiling edge, taken at it, lies
    that much beyond the wall, while its foot needs no ceiling height. None when
    neither (a floor edge hidden by furniture, no ceiling line, a soffit in front of the
    wall): :func:`_foot_offset`, else the depth's distance stays. With ``foot``, also
    the nearest of the confirming floor-side lines' distances (the foot's own). A foot
    in front, or one that confirms the ceiling edge (EDGE_PAIR_FOOT's window) over
    EDGE_PAIR_CEILING_SHARE of the view, appends (its distance over its ceiling edge's,
    True when in front) to ``ratios`` (a list) when given: the factor the ceiling's
    height is off by."""
    if not len(idx):
        return (None, None) if foot else None
    flo = edges["floor"][idx]
    logd = np.log(edges["k"][idx] * np.where(flo, fy, cy))
    span = edges["span"][idx]
    diff = logd[None, :] - logd[:, None]  # [i, j]: line j's distance over line i's
    agree = np.abs(diff) < EDGE_TOL
    s_ceil = agree.astype(float) @ np.where(flo, 0.0, span)
    rises = (EDGE_FLOOR_RISE,) + ((EDGE_FLOOR_RISE_FAR,) if far_rise and
                                  EDGE_FLOOR_RISE_FAR > EDGE_FLOOR_RISE else ())
    for rise in rises:
        # a wall's floor-side lines lie at or above the floor (its foot, the top of a
        # baseboard or a cable duct): taken at the floor, at or beyond the wall
        above = (diff > -EDGE_TOL) & (diff < math.log(rise))
        s_floor = above.astype(float) @ np.where(flo, span, 0.0)
        score = np.where(flo | (s_ceil < EDGE_CEILING_SHARE * view), 0.0,
                         np.minimum(s_floor, s_ceil))
        best = int(np.argmax(score))
        if score[best] >= math.radians(EDGE_MIN_DEG):
            break
    else:
        got = _foot_in_front(logd, flo, span, diff, agree, s_ceil >= EDGE_CEILING_SHARE * view,
                             fy, view)
        d = None if got is None else got[0]
        if got is not None and ratios is not None:
            ratios.append((got[1], True))
        return (d, d) if foot else d
    d = _mean_distance(logd, span, agree[best])
    if EDGE_PAIR_FOOT > 1:  # its foot, taken at the floor, needs no ceiling height
        near = above[best] & flo & (logd < math.log(d * EDGE_PAIR_FOOT))
        if near.any():
            j = np.flatnonzero(near)[np.argmin(logd[near])]
            feet = agree[j] & flo
            d_foot, s_feet = _mean_distance(logd, span, feet), span[feet].sum()
            if ratios is not None and s_feet >= EDGE_PAIR_CEILING_SHARE * view:
                ratios.append((d_foot / d, False))
            if s_feet >= EDGE_PAIR_FOOT_SHARE * view:
                d = d_foot
    if not foot:
        return d
    return d, float(np.exp(logd[above[best] & flo].min()))


def _foot_in_front(logd, flo, span, diff, agree, long_ceiling, fy, view):
    """:func:`_edge_offset`'s foot in front of a ceiling edge (EDGE_FOOT_FRONT), or None:
    over the ceiling lines in ``long_ceiling``, the farthest floor line in front of
    one with those within EDGE_TOL of it spanning EDGE_FOOT_SHARE of ``view`` (at least
    EDGE_FOOT_FRONT_VIEW). Returns its distance (theirs, span-weighted) and that over
    the distance of the nearest ceiling edge it is in front of (its cluster's)."""
    if EDGE_FOOT_FRONT <= 1 or view < math.radians(EDGE_FOOT_FRONT_VIEW):
        return None
    d = np.exp(logd)
    front = (diff <= -EDGE_TOL) & (diff > -math.log(EDGE_FOOT_FRONT)) & \
        (d[:, None] - d[None, :] > EDGE_FOOT_FRONT_MIN * fy) & flo[None, :] & \
        (long_ceiling & ~flo)[:, None]
    cluster = (agree & flo[None, :]).astype(float) @ span  # a floor line's, with those at it
    feet = np.flatnonzero(front.any(0) & (cluster >= EDGE_FOOT_SHARE * view))
    if not len(feet):
        return None
    j = feet[np.argmax(logd[feet])]
    m = agree[j] & flo
    d_foot = _mean_distance(logd, span, m)
    c = np.flatnonzero(front[:, j])
    c = agree[c[np.argmin(logd[c])]] & ~flo
    return d_foot, d_foot / _mean_distance(logd, span, c)


EDGE_CEILING_ALONE = 0.5  # a ceiling edge alone over this share of the view moves a wall (inf: no)
EDGE_CEILING_ALONE_WINDOW = 1.2  # ... within this factor of the wall's distance (1.08: as before)


def _ceiling_alone(edges, idx, d0, cy, view):
    """A wall's distance from one long ceiling edge alone (its lines among ``idx``
    within EDGE_TOL of each other, spanning EDGE_CEILING_ALONE of the view, within
    EDGE_CEILING_ALONE_WINDOW of ``d0``), or None: where furniture hides the wall's foot
    all along, a ceiling edge across most of its view is still the wall's. The caller
    moves the wall only where that explains the columns' distances nearly as well
    (:func:`_explains`): a network's depth, not exact distances, which a door head or a
    soffit's line would mislead."""
    idx = idx[~edges["floor"][idx]]
    if not len(idx) or not np.isfinite(EDGE_CEILING_ALONE):
        return None
    logd, span = np.log(edges["k"][idx] * cy), edges["span"][idx]
    agree = np.abs(logd[None, :] - logd[:, None]) < EDGE_TOL
    ok = (agree @ span >= EDGE_CEILING_ALONE * view) & \
        (np.abs(logd - math.log(d0)) < math.log(EDGE_CEILING_ALONE_WINDOW))
    if not ok.any():
        return None
    j = np.flatnonzero(ok)[np.argmax((agree @ span)[ok])]
    return _mean_distance(logd, span, agree[j])


def _foot_offset(edges, idx, fy, view, share=None, top=True):
    """A wall's distance from its foot alone, where :func:`_edge_offset` finds no
    ceiling edge, or None: the nearest floor line among ``idx`` (taken at −fy, with
    those within EDGE_TOL of it) spanning EDGE_FOOT_SHARE of ``view`` radians
    (EDGE_FOOT_SHARE_SHARP with sharp lines) whose baseboard top (floor lines EDGE_TOL
    to EDGE_FLOOR_RISE beyond) spans EDGE_MIN_DEG. A floor edge alone is a bench's foot
    as often as a wall's; a long one with the line of a baseboard above it is a wall's.
    ``share`` instead of EDGE_FOOT_SHARE(_SHARP), and without the baseboard's line
    (``top=False``): the nearest floor line of that span, a foot under its wall's
    ceiling line (:func:`_ceiling_from_corners`)."""
    idx = idx[edges["floor"][idx]]
    if not len(idx):
        return None
    logd, span = np.log(edges["k"][idx] * fy), edges["span"][idx]
    diff = logd[None, :] - logd[:, None]
    agree = np.abs(diff) < EDGE_TOL
    above = (diff >= EDGE_TOL) & (diff < math.log(EDGE_FLOOR_RISE))
    if share is None:
        share = EDGE_FOOT_SHARE_SHARP if edges.get("sharp") else EDGE_FOOT_SHARE
    ok = (agree @ span >= share * view) & \
        ((above @ span >= math.radians(EDGE_MIN_DEG)) if top else True)
    if not ok.any():
        return None
    i = np.flatnonzero(ok)[np.argmin(logd[ok])]
    return _mean_distance(logd, span, agree[i])


def _arc(lon_a, lon_b):
    """The shorter arc between two longitudes: (its start, its length in radians)."""
    view = (lon_b - lon_a) % (2 * math.pi)
    return (lon_b, 2 * math.pi - view) if view > math.pi else (lon_a, view)


def _arcs(ends):
    """:func:`_arc` of each row of ``ends`` (N, 2) end longitudes: (N,) starts and (N,)
    lengths, the longitudes each line covers."""
    ends = np.asarray(ends, np.float64).reshape(-1, 2)
    view = (ends[:, 1] - ends[:, 0]) % (2 * math.pi)
    wide = view > math.pi
    return np.where(wide, ends[:, 1], ends[:, 0]), np.where(wide, 2 * math.pi - view, view)


def _covered(ends, lon_a, view):
    """The share of the arc from ``lon_a`` over ``view`` radians that the lines with
    end longitudes ``ends`` (N, 2) cover (their union, on a grid of 1/2°)."""
    if not len(ends):
        return 0.0
    grid = lon_a + np.linspace(0.0, view, max(2, int(math.degrees(view) * 2) + 1))
    start, s = (x[:, None] for x in _arcs(ends))
    return float(((grid[None, :] - start) % (2 * math.pi) <= s).any(0).mean())


CEILING_CORNER_DEG = 2.0  # two neighbouring walls' ceiling lines are the ceiling's own corner
# where both end within this of where they cross (0: off) ...
CEILING_CORNER_OFF = 1.1  # ... and a foot under one sets the ceiling's height where that puts
# it this factor or more off the plane's; a wall with no line at it moves onto such a line of
# its own (its corner with a neighbour on its line) up to EDGE_CEILING_ALONE_WINDOW, or
# EDGE_WINDOW_WIDE with a height so set ...
CEILING_CORNER_GAIN = 0.05  # ... where the photo's lines then confirm this much more of the
# walls' view (edge_support; -1: whatever they confirm)


def _support_share(support):
    """The share of the walls' view that the photo's lines confirm, from
    :func:`edge_support`'s rows (either the foot or the ceiling edge; the layout's
    ``photo_edges``)."""
    return float((support[:, 2] * support[:, 3]).sum() / max(support[:, 3].sum(), 1e-12))


def _ceiling_corner_pairs(poly, edges):
    """(i, a, b) for each corner of the outline where wall i's ceiling line ``a`` and
    the next wall's ``b`` (directions within EDGE_DIR_DEG, middles in the walls' views,
    each EDGE_MIN_DEG long) end within CEILING_CORNER_DEG of where the two cross: whatever
    the ceiling's height, the room's own ceiling edges meet at its corners, while a
    door's lintel or a picture rail stops short of them."""
    n = len(poly)
    frames = [_wall_frame(poly, i) for i in range(n)]
    ceil = ~edges["floor"] & (edges["span"] >= math.radians(EDGE_MIN_DEG)) & (edges["k"] > 1e-9)
    cosd = math.cos(math.radians(EDGE_DIR_DEG))
    tol = math.radians(CEILING_CORNER_DEG)

    def lines(f):
        s, v = _arc(f[2], f[3])
        return np.flatnonzero(ceil & ((edges["lon"] - s) % (2 * math.pi) < v) &
                              (edges["normal"] @ f[0] > cosd))

    def off(lon, ends):  # (A, B) crossings' longitudes to the nearer of each line's ends
        return np.abs((ends - lon[..., None] + math.pi) % (2 * math.pi) - math.pi).min(-1)

    out = []
    for i in range(n):
        f, g = frames[i], frames[(i + 1) % n]
        if f is None or g is None or abs(f[0] @ g[0]) > math.cos(math.radians(EDGE_NEIGHBOUR_DEG)):
            continue
        la, lb = lines(f), lines(g)
        if not len(la) or not len(lb):
            continue
        na, nb = edges["normal"][la][:, None, :], edges["normal"][lb][None, :, :]
        ka, kb = edges["k"][la][:, None], edges["k"][lb][None, :]
        det = na[..., 0] * nb[..., 1] - na[..., 1] * nb[..., 0]  # (the walls >= 20° apart)
        px = (ka * nb[..., 1] - na[..., 1] * kb) / det
        pz = (na[..., 0] * kb - ka * nb[..., 0]) / det
        lon = np.arctan2(px, -pz)
        ok = (off(lon, edges["ends"][la][:, None, :]) <= tol) & \
            (off(lon, edges["ends"][lb][None, :, :]) <= tol)
        out.extend((i, int(la[s]), int(lb[t])) for s, t in zip(*np.nonzero(ok)))
    return out


def _ceiling_from_corners(poly, edges, fy, cy):
    """The ceiling's height above the camera from the feet under the ceiling lines that
    meet at the outline's corners (:func:`_ceiling_corner_pairs`): for each such wall
    that stands on its foot (its nearest floor line, with those within EDGE_TOL of it
    spanning EDGE_PAIR_CEILING_SHARE of its view: :func:`_foot_offset`; the wall within
    EDGE_TOL of it), the foot's distance over its line's k. Their median replaces ``cy``
    where they agree within 2·EDGE_TOL and lie CEILING_CORNER_OFF to EDGE_WINDOW off it;
    else ``cy``. The hotel photo's ceiling plane is 25 % low: there the balcony door
    wall's foot pairs with its lintel's line at the plane's height, while its ceiling
    line meets the bed wall's cornice at the corner the photo shows, 1.30 camera heights
    up over that foot."""
    if not CEILING_CORNER_DEG or edges is None or not len(edges["k"]) or len(poly) < 4:
        return cy
    n = len(poly)
    vals = {}
    for i, a, b in _ceiling_corner_pairs(poly, edges):
        for w, line in ((i, a), ((i + 1) % n, b)):
            f = _wall_frame(poly, w)
            d = _foot_offset(edges, _wall_lines(edges, *f, fy, cy), fy, _arc(f[2], f[3])[1],
                             share=EDGE_PAIR_CEILING_SHARE, top=False)
            if d is not None and abs(math.log(d / f[1])) < EDGE_TOL:  # the wall on it
                vals[(w, line)] = math.log(d / edges["k"][line])
    if not vals:
        return cy
    v = np.array(list(vals.values()))
    off = abs(float(np.median(v)) - math.log(cy))
    if v.max() - v.min() > 2 * EDGE_TOL or \
            not math.log(CEILING_CORNER_OFF) <= off <= math.log(EDGE_WINDOW):
        return cy
    return float(math.exp(np.median(v)))


def _onto_ceiling_corners(poly, edges, fy, cy, window=EDGE_CEILING_ALONE_WINDOW):
    """The outline with each wall that no line of the image places (none along it within
    EDGE_TOL of its distance, and no ceiling edge with a foot, :func:`_edge_offset`)
    moved onto its ceiling line where that meets, at a corner
    (:func:`_ceiling_corner_pairs`), the ceiling line of a neighbour that stands on it
    (within EDGE_TOL, taken at ``cy``), up to ``window`` nearer or farther, where the
    lines at that distance cover EDGE_CEILING_ALONE of the wall's view as moved and both
    neighbours meet it (:func:`_meets`). A ceiling edge alone needs the columns'
    distances to agree (:func:`_ceiling_alone`); one that meets the next wall's at the
    corner the photo shows does not: 5-10 % moves on a network's maps (popup synth
    rooms at 512 columns), and with ``window`` EDGE_WINDOW_WIDE, where the ceiling's
    height was found off (:func:`_ceiling_from_corners`), a wall however far the network
    put it (the hotel photo's bed wall, hidden at its foot by the beds: 6.1 m -> 3.3
    m). EDGE_CEILING_ALONE_WINDOW (1.2) keeps a stepped ceiling's lower outline, 1.4x
    in front of its wall, from taking it."""
    poly = np.asarray(poly, float)
    if not CEILING_CORNER_DEG or edges is None or not len(edges["k"]) or len(poly) < 4:
        return poly
    for _ in range(len(poly)):
        n = len(poly)
        moved = False
        for i, a, b in _ceiling_corner_pairs(poly, edges):
            for w, line, other, o_line in ((i, a, (i + 1) % n, b), ((i + 1) % n, b, i, a)):
                f, g = _wall_frame(poly, w), _wall_frame(poly, other)
                if abs(math.log(edges["k"][o_line] * cy / g[1])) >= EDGE_TOL:
                    continue  # the neighbour is not on its ceiling line
                d_new = float(edges["k"][line] * cy)
                if not EDGE_TOL <= abs(math.log(d_new / f[1])) <= math.log(window):
                    continue  # there already, or too far off
                idx = _wall_lines(edges, *f, fy, cy)
                view = _arc(f[2], f[3])[1]
                dist = edges["k"][idx] * np.where(edges["floor"][idx], fy, cy)
                if (np.abs(np.log(dist / f[1])) < EDGE_TOL).any() or \
                        _edge_offset(edges, idx, fy, cy, view) is not None:
                    continue  # a line places it, or its edges keep it (EDGE_BRACKET)
                prev = _edge_line(poly[(w - 1) % n], poly[w])
                nxt = _edge_line(poly[(w + 1) % n], poly[(w + 2) % n])
                cand = _moved_wall(poly, w, prev, (f[0], -d_new), nxt) \
                    if _meets(prev, nxt, f[0]) else None
                if cand is None:
                    continue
                h = _wall_frame(cand, w)
                c = _wall_lines(edges, f[0], d_new, h[2], h[3], fy, cy)
                c = c[~edges["floor"][c] & (np.abs(np.log(edges["k"][c] * cy / d_new)) < EDGE_TOL)]
                if _covered(edges["ends"][c], *_arc(h[2], h[3])) >= EDGE_CEILING_ALONE:
                    poly, moved = cand, True  # (else too little of its view on its line)
                    break
            if moved:
                break
        if not moved:
            break
    return poly


EDGE_JOG_MAX = 1.0  # a jog this short (camera heights) under one straight ceiling edge goes
# (0: no jog merging and no notch filling: _merge_jogs, _fill_notches)


def _merge_jogs(poly, edges, fy, cy):
    """The outline with its short jogs removed where the image's ceiling edge runs
    straight across them: two parallel walls joined by a jog at most EDGE_JOG_MAX
    camera heights long become one wall at the distance of the ceiling lines along
    both (taken at cy, within EDGE_TOL of each other, covering EDGE_CEILING_SHARE of
    each wall's view, lying within the jog; a real step of a wall steps its ceiling
    edge too). The column
    outline makes such jogs where the depth along a wall is uneven: a bed or a
    wardrobe in front of part of it, a network's wavy depth."""
    poly = np.asarray(poly, float)
    if not EDGE_JOG_MAX or edges is None or not len(edges["k"]):
        return poly
    cos_par = math.cos(math.radians(2 * EDGE_DIR_DEG))
    changed = True
    while changed and len(poly) >= 6:
        changed = False
        n = len(poly)
        for i in range(n):
            fa, fb = _wall_frame(poly, i), _wall_frame(poly, (i + 2) % n)
            jog = np.linalg.norm(poly[(i + 2) % n] - poly[(i + 1) % n])
            if fa is None or fb is None or fa[0] @ fb[0] < cos_par or jog > EDGE_JOG_MAX * fy:
                continue
            u = (fa[0] + fb[0]) / np.linalg.norm(fa[0] + fb[0])
            best = _ceiling_cover(edges, u, (fa[1] + fb[1]) / 2, fa[2], fb[3],
                                  [_arc(f[2], f[3]) for f in (fa, fb)], fy, cy)
            lo, hi = sorted((fa[1], fb[1]))
            if best is None or not lo * (1 - EDGE_TOL) <= best <= hi * (1 + EDGE_TOL):
                continue  # (the one wall lies within the jog: its near or far side)
            prev = _edge_line(poly[(i - 1) % n], poly[i])
            nxt = _edge_line(poly[(i + 3) % n], poly[(i + 4) % n])
            line = (u, -best)
            pa, pb = _intersect(prev, line), _intersect(line, nxt)
            if pa is None or pb is None:
                continue
            # corners i .. i + 3 give way to pa, pb; the others follow in order
            cand = np.array([pa, pb] + [poly[(i + 4 + t) % n] for t in range(n - 4)])
            if len(cand) < 3 or not is_simple(cand) or not point_in_polygon(cand, 0.0, 0.0) \
                    or polygon_area(cand) <= 0:
                continue
            poly, changed = cand, True
            break
    return poly


def _ceiling_cover(edges, u, d0, lon_a, lon_b, arcs, fy, cy, beyond=None):
    """The distance of the image's ceiling lines along a wall (plan normal u, d0 away,
    its lines' middles between lon_a and lon_b) that cover EDGE_CEILING_SHARE of each
    of ``arcs`` ((start, length) pairs) at one distance (within EDGE_TOL), beyond
    ``beyond`` when given; None when no such lines. The longest line's cluster first."""
    idx = _wall_lines(edges, u, d0, lon_a, lon_b, fy, cy)
    idx = idx[~edges["floor"][idx]]
    if not len(idx):
        return None
    logd = np.log(edges["k"][idx] * cy)
    for j in np.argsort(-edges["span"][idx]):
        if beyond is not None and logd[j] <= math.log(beyond * (1 + EDGE_TOL)):
            continue
        m = np.abs(logd - logd[j]) < EDGE_TOL
        if all(_covered(edges["ends"][idx[m]], *arc) >= EDGE_CEILING_SHARE for arc in arcs):
            return _mean_distance(logd, edges["span"][idx], m)
    return None


def _fill_notches(poly, edges, fy, cy, ceiling_met=None):
    """The outline with its notches at corners filled where the image's ceiling edges
    run on behind them: walls A, B, C, D in turn, A parallel to C and B to D, B and C
    nearer than D and A (furniture standing in the corner: a wardrobe, shelves), the
    ceiling edge along A continuing across B's view or the one along D across C's,
    beyond the notch: B and C go and A meets D at their corner. A room's own
    inner corner (an L) has walls up to its ceiling and so no edge behind them; and
    with ``ceiling_met`` (the ceiling's reach where a wall is seen meeting it, NaN
    elsewhere) a notch whose B or C is seen meeting the ceiling (within NOTCH_REACH,
    :func:`_ceiling_beyond`) is the room's, whatever lines (a cabinet's top, taken
    for a ceiling edge) run across it."""
    poly = np.asarray(poly, float)
    if not EDGE_JOG_MAX or edges is None or not len(edges["k"]):
        return poly
    cos_par = math.cos(math.radians(2 * EDGE_DIR_DEG))
    changed = True
    while changed and len(poly) >= 5:
        changed = False
        n = len(poly)
        for i in range(n):
            f = [_wall_frame(poly, (i + t) % n) for t in range(4)]
            if any(x is None for x in f) or f[0][0] @ f[2][0] < cos_par or \
                    f[1][0] @ f[3][0] < cos_par or f[2][1] >= f[0][1] or f[1][1] >= f[3][1]:
                continue
            a_line = _edge_line(poly[i], poly[(i + 1) % n])
            d_line = _edge_line(poly[(i + 3) % n], poly[(i + 4) % n])
            p = _intersect(a_line, d_line)
            if p is None or np.linalg.norm(p) <= np.linalg.norm(poly[(i + 2) % n]):
                continue
            if ceiling_met is not None and np.isfinite(NOTCH_REACH) and any(
                    _ceiling_beyond(poly[(i + t) % n], poly[(i + t + 1) % n],
                                    _edge_line(poly[(i + t) % n], poly[(i + t + 1) % n]),
                                    ceiling_met, NOTCH_REACH) is False for t in (1, 2)):
                continue  # B or C holds the ceiling: the room's own corner
            # A's ceiling edge across B's view, or D's across C's (the furniture's top
            # may hide the one nearer the camera's eye line)
            if _ceiling_cover(edges, f[0][0], f[0][1], f[0][2], f[1][3],
                              [_arc(f[1][2], f[1][3])], fy, cy, f[2][1]) is None and \
                    _ceiling_cover(edges, f[3][0], f[3][1], f[2][2], f[3][3],
                                   [_arc(f[2][2], f[2][3])], fy, cy, f[1][1]) is None:
                continue
            drop = {(i + 1) % n, (i + 2) % n, (i + 3) % n}
            cand = np.array([p if k == (i + 2) % n else poly[k] for k in range(n)
                             if k not in drop or k == (i + 2) % n])
            if not is_simple(cand) or not point_in_polygon(cand, 0.0, 0.0) or \
                    polygon_area(cand) <= polygon_area(poly):
                continue
            poly, changed = cand, True
            break
    return poly


EDGE_TURN_DEG = 10.0  # a free wall turns onto its edges' direction within this (0: never)


def _turned_frame(edges, f, mid, fy, cy, view):
    """A free wall's frame (:func:`_wall_frame`'s ``f``, ``mid`` its middle) turned
    onto the direction of the image's ceiling lines along it, or None: lines in its
    view within EDGE_TURN_DEG of its direction and EDGE_WINDOW of its distance,
    spanning EDGE_CEILING_SHARE of the view; their span-weighted median direction,
    when more than EDGE_DIR_DEG off (a network's wall a few degrees astray), about the
    wall's middle. A wall along an axis (a vanishing direction) is not turned."""
    u, d0, lon_a, lon_b = f
    if EDGE_TURN_DEG <= 0 or max(abs(u[0]), abs(u[1])) > math.cos(math.radians(EDGE_DIR_DEG)):
        return None
    c = _wall_lines(edges, u, d0, lon_a, lon_b, fy, cy, dir_deg=EDGE_TURN_DEG)
    c = c[~edges["floor"][c]]
    span = edges["span"][c]
    if not len(c) or span.sum() < EDGE_CEILING_SHARE * view:
        return None
    a0 = math.atan2(u[1], u[0])
    rel = _angle_diff(np.arctan2(edges["normal"][c, 1], edges["normal"][c, 0]), a0)
    order = np.argsort(rel)
    cum = np.cumsum(span[order])
    t = float(rel[order][np.searchsorted(cum, cum[-1] / 2)])
    if abs(t) <= math.radians(EDGE_DIR_DEG):
        return None  # already along them
    u2 = np.array([math.cos(a0 + t), math.sin(a0 + t)])
    return u2, float(u2 @ mid), lon_a, lon_b


EDGE_TURN_RMS = 0.02  # ... when it explains the columns' distances this nearly as well


def _explains(measured, f, line):
    """Whether a turned wall ``line`` (u, d: u·p = d) explains the per-column wall
    distances ``measured`` over the wall's view (frame ``f``) within EDGE_TURN_RMS
    (relative RMS) of the wall as it was: exact distances keep their wall's direction;
    a network's, a few percent off anyway, let the image's lines turn it. True
    without ``measured``."""
    if measured is None:
        return True
    u, d0, lon_a, lon_b = f
    cols, rays = _arc_columns(len(measured), lon_a, lon_b)
    if cols.sum() < 3:
        return True

    def rms(n, d):
        with np.errstate(divide="ignore", invalid="ignore"):
            r = d / (rays @ n)
        ok = r > 0
        if not ok.all():
            return math.inf
        return float(np.sqrt(np.mean(np.log(r / measured[cols]) ** 2)))
    return rms(*line) <= rms(u, d0) + EDGE_TURN_RMS


def _fit_edges(poly, edges, fy, cy, measured=None, ratios=None):
    """The outline with each wall moved onto the image's floor and ceiling edges along
    it (:func:`_edge_offset`), or without a ceiling edge onto its foot when that is
    more than EDGE_FOOT_KEEP off (EDGE_FOOT_KEEP_SHARP with sharp lines;
    :func:`_foot_offset`), the widest walls in view first.
    A wall moves only when its neighbours meet it at EDGE_NEIGHBOUR_DEG or more and the
    outline stays simple, around the camera, with every edge its own way round. The
    ceiling's height stays ``cy`` here (voted from the walls' floor/ceiling line pairs
    it settled on a wrong pairing, 3 % low on a popup synth room, and moved the walls
    with it; so did each wall's ceiling lines taken at the height of the ceiling plane
    over it, on a network's ceiling fitted as several planes); :func:`_column_polygon`
    scales it by the median factor of the feet in ``ratios``. A wall that lies between its ceiling
    edge and a foot line at most EDGE_BRACKET beyond it stays: both bound it, and LSD
    places a soft ceiling edge a row off (4 % at 256x512); where the wall's distance is
    its foot's (EDGE_PAIR_FOOT), that is between the foot's lines, within EDGE_KEEP of
    them. A free wall whose own
    direction finds no edge may turn onto its lines (:func:`_turned_frame`); a wall with
    neither pair nor foot moves onto a long ceiling edge alone (:func:`_ceiling_alone`);
    both only where the columns' distances ``measured`` allow (:func:`_explains`).
    ``ratios``: a list that gets the ceiling's factor (:func:`_edge_offset`'s pairs) from
    each wall that stays or moves whose foot lies in front of its ceiling edge or
    confirms it (not from a turned wall's lines, nor from the wide window's)."""
    poly = np.asarray(poly, float)
    n = len(poly)
    if edges is None or not len(edges["k"]) or n < 3:
        return poly
    ratios = [] if ratios is None else ratios
    lon = np.arctan2(poly[:, 0], -poly[:, 1])
    views = [_arc(lon[i], lon[(i + 1) % n])[1] for i in range(n)]
    for i in np.argsort(views)[::-1]:
        f = _wall_frame(poly, i)
        if f is None:
            continue
        u = f[0]
        a, b = poly[i], poly[(i + 1) % n]
        prev = _edge_line(poly[(i - 1) % n], a)
        nxt = _edge_line(b, poly[(i + 2) % n])

        if not _meets(prev, nxt, u):
            continue
        idx = _wall_lines(edges, *f, fy, cy)
        front = []  # the ceiling's factor from this wall's foot in front (_edge_offset),
        # counted once the wall stays or moves onto that foot
        (d_new, d_foot), keep = _edge_offset(edges, idx, fy, cy, views[i], True,
                                             ratios=front), EDGE_KEEP
        turned = _turned_frame(edges, f, (a + b) / 2, fy, cy, views[i]) if d_new is None \
            else None
        if turned is not None:  # a free wall a few degrees off its edges' direction
            idx2 = _wall_lines(edges, *turned, fy, cy)
            d2, foot2 = _edge_offset(edges, idx2, fy, cy, views[i], True)
            if d2 is None:  # (_explains below judges the ceiling edge alone too)
                d2 = _ceiling_alone(edges, idx2, turned[1], cy, views[i])
            if d2 is not None and _meets(prev, nxt, turned[0]) and _explains(measured, f, (turned[0], d2)):
                f, u, d_new, d_foot, keep = turned, turned[0], d2, foot2, -1.0
        if keep >= 0 and d_new is not None and d_foot <= (1 + EDGE_BRACKET) * d_new and \
                d_new * (1 - keep) <= f[1] <= d_foot * (1 + keep):
            ratios.extend(front)
            continue  # between its ceiling edge and its foot, both near: it stays
        if d_new is None:
            d_new = _foot_offset(edges, idx, fy, views[i])
            keep = EDGE_FOOT_KEEP_SHARP if edges.get("sharp") else EDGE_FOOT_KEEP
        if d_new is None and keep >= 0:
            d_new = _ceiling_alone(edges, idx, f[1], cy, views[i])
            keep = EDGE_KEEP
            if d_new is not None and not _explains(measured, f, (u, d_new)):
                d_new = None  # the columns' distances, exact here, say otherwise
        if d_new is None and keep >= 0 and EDGE_WINDOW_WIDE > EDGE_WINDOW and \
                edges["span"][idx][edges["floor"][idx]].sum() < EDGE_FOOT_SHARE * views[i]:
            # nothing in the window, and no long floor line there (a floor line cannot be
            # seen beyond a wall: long ones near the depth's distance are its foot)
            wide = _wall_lines(edges, *f, fy, cy, far=EDGE_WINDOW_WIDE)
            d_new = _edge_offset(edges, wide, fy, cy, views[i], far_rise=False)
            keep = EDGE_KEEP
        if d_new is None or abs(d_new - f[1]) <= keep * f[1]:
            ratios.extend(front)
            continue  # (within the lines' own scatter the wall stays where it is)
        cand = _moved_wall(poly, i, prev, (u, -d_new), nxt)
        if cand is None:
            continue
        poly = cand
        ratios.extend(front)
    return poly


def _nanpercentile_columns(a, q):
    """``np.nanpercentile(a, q, axis=0)`` of a 2-D float array (linear method, the
    same numbers), by one sort instead of numpy's per-column loop (~10x faster)."""
    s = np.sort(a, axis=0)  # NaN last
    n = np.count_nonzero(~np.isnan(a), axis=0)
    out = np.full(a.shape[1], np.nan)
    ok = n > 0
    cols = np.flatnonzero(ok)
    virtual = (n[ok] - 1) * np.true_divide(q, 100)
    lo = np.floor(virtual).astype(np.int64)
    hi = np.minimum(lo + 1, n[ok] - 1)
    t = virtual - lo
    va, vb = s[lo, cols], s[hi, cols]
    diff = vb - va
    res = va + diff * t  # numpy's _lerp, the upper half from b for symmetry
    upper = t >= 0.5
    res[upper] = (vb - diff * (1 - t))[upper]
    out[cols] = res
    return out


CEILING_REACH = True  # the walls at least where the ceiling ends (False: as before)
CEILING_MEET_TOL = 0.1  # a wall meets the ceiling's edge within this relative distance


def _ceiling_reach(depth, labels, is_w, lat, is_c, is_f):
    """Per column the horizontal distance to which the ceiling, seen from straight
    up, runs (NaN where it does not reach the upper half's lower rows): where a wall
    is seen meeting it (just below, at the same distance), the wall's own distance
    there (the ceiling's last pixel lies up to a row short of the edge); elsewhere
    (its edge hidden behind the top of furniture) its seen extent, a distance the
    room reaches at least. Returns the reach and, per column, whether a wall was
    seen meeting the ceiling there (False: the seen extent, a lower bound)."""
    h, w = depth.shape
    out, met = np.full(w, np.nan), np.zeros(w, bool)
    if not is_c.any():
        return out, met
    wall, ceil_px, floor_px = _kind_pixels(labels, is_w, is_c, is_f)
    wall &= depth > 0
    ceil_px &= depth > 0
    end = _ceiling_run_end(ceil_px, wall, floor_px)
    cols = np.flatnonzero((end > 0) & (end < h // 2 - 3))
    last = end[cols] - 1  # the ceiling's last row in the column, above the horizon
    reach = depth[last, cols] * np.cos(lat[last, cols])
    for step in (2, 1, 0):
        row = end[cols] + step
        wd = depth[row, cols] * np.cos(lat[row, cols])
        ok = wall[row, cols] & (np.abs(wd - reach) <= CEILING_MEET_TOL * reach)
        reach[ok] = wd[ok]
        met[cols[ok]] = True
    out[cols] = reach
    return out, met


def _column_wall_distance(depth, labels, is_w, lat, reach=None, quartile=None):
    """Per column the horizontal distance of its wall pixels and of its pixels
    near the horizon (their upper quartile: furniture in front counts little), and
    no nearer than ``reach``, the ceiling's (:func:`_ceiling_reach`; tall furniture hides
    a wall from the floor up to near the ceiling, never the ceiling's own edge on
    it), gaps interpolated, median-smoothed over ~1/64 of the circle. ``quartile``:
    :func:`_column_wall_quartile`'s, when already computed."""
    dist = _column_wall_quartile(depth, labels, is_w, lat) if quartile is None else quartile
    if CEILING_REACH and reach is not None:
        dist = np.where(np.isnan(dist), reach, np.fmax(dist, reach))
    if np.isnan(dist).all():
        raise ProcessingError("no walls in sight: cannot make a layout")
    return _fill_and_smooth(dist)


HIDDEN_TOL = 0.1  # a column whose walls are this much nearer than the ceiling's seen extent,
HIDDEN_RUN = 4  # over this many columns in a row, ...
HIDDEN_WEIGHT = 1e-4  # ... weighs this much in the outline: its wall is hidden (1: as before)


def _hidden_columns(measured, walls_only, reach, met):
    """Per column whether its wall is hidden behind tall furniture: no wall is seen
    meeting the ceiling (``met`` False), and the wall pixels (``walls_only``, the
    distance without the ceiling's reach) lie HIDDEN_TOL nearer than the ceiling's
    seen extent, which alone set ``measured`` there: a lower bound, not a wall. Runs
    shorter than HIDDEN_RUN columns are not; each run is widened by the smoothing's
    half-width (:func:`_fill_and_smooth`: the columns at its ends mix both sides)."""
    with np.errstate(invalid="ignore"):
        hidden = np.isfinite(reach) & ~met & (walls_only < (1 - HIDDEN_TOL) * measured)
    hidden = _long_runs(hidden, HIDDEN_RUN)
    half = _smooth_kernel(len(hidden)) // 2
    return np.any([np.roll(hidden, s) for s in range(-half, half + 1)], axis=0)


def _column_wall_quartile(depth, labels, is_w, lat):
    """Per column the upper quartile of the horizontal distances of its wall pixels and
    of its pixels near the horizon (NaN where none): :func:`_column_wall_distance`'s
    raw evidence."""
    wall = _kind_pixels(labels, is_w)[0] & (depth > 0)
    band = (np.abs(lat) < np.radians(35)) & (depth > 0)
    return _nanpercentile_columns(np.where(wall | band, depth * np.cos(lat), np.nan), 75)


def _smooth_kernel(w):
    """The (odd) width in columns of :func:`_fill_and_smooth`'s median: ~1/64 of the
    circle of ``w`` columns, at least 3."""
    return max(3, w // 64) | 1


def _fill_and_smooth(dist):
    """Per-column distances (NaN where none) with the gaps interpolated around the
    circle and median-smoothed over ~1/64 of it."""
    w = len(dist)
    good = ~np.isnan(dist)
    cols = np.arange(w)
    dist = np.interp(cols, cols[good], dist[good], period=w)
    k = _smooth_kernel(w)
    return np.median(np.stack([np.roll(dist, s) for s in range(-(k // 2), k // 2 + 1)]), 0)


def _boundary_distance(boundary, fy, w):
    """Per column the horizontal distance to the walls from the network's floor
    boundary (the floor plane, ``fy`` below the camera, seen at ``floor_lat``), gaps
    interpolated and median-smoothed as :func:`_column_wall_distance`'s; and the
    ceiling's height above the camera from the ceiling boundary (None when it gives
    none)."""
    from popup_cli.predict import resample_columns
    lat = np.asarray(boundary["floor_lat"], float)
    up = boundary.get("ceiling_lat")
    up = np.full(len(lat), np.nan) if up is None else np.asarray(up, float)
    if len(lat) != w or len(up) != w:
        lat, up = resample_columns(np.stack([lat, up]), w)
    ok = np.isfinite(lat) & (lat < -np.radians(0.5))
    if not ok.any():
        raise ProcessingError("the network's floor boundary is nowhere below the horizon")
    dist = np.full(w, np.nan)
    dist[ok] = fy / np.tan(-lat[ok])
    dist = _fill_and_smooth(dist)
    seen = np.isfinite(up) & (up > np.radians(0.5))
    height = float(np.median(dist[seen] * np.tan(up[seen]))) if seen.any() else None
    return dist, height


def _reach(poly, w):
    """Horizontal distance from the camera to the polygon along each of W columns."""
    col_lon = _column_lon(w)
    return ray_distance(poly, np.stack([np.sin(col_lon), -np.cos(col_lon)], 1))


AGREE_MEDIAN = 0.02  # the fitted walls' outline within this median relative distance of the
# columns' (0.15: as before)
AGREE_NEAR_SHARE = 0.15  # the fitted walls lie 1/1.25 nearer than the seen walls on at most
# this share of the columns (1: no limit, as before)


def _agrees(poly, measured, skip=None):
    """Whether a polygon from the fitted walls agrees with the measured wall
    distances: within AGREE_MEDIAN of them in the median (exact maps' planes agree
    within 1 %, a network's rough ones by 1.4-6 %: then the columns' outline, which
    the image's edges refine, is better), and the walls' lines can meet far from
    anything seen (a network's tilted planes), which a closed, star-shaped check does
    not catch; nor may its walls stand well in front of the walls seen over more than
    AGREE_NEAR_SHARE of the columns (a stepped ceiling's face taken for a wall; a
    doorway's view beyond a wall is a few percent of them). ``skip`` (W,) bool: columns
    left out (the faces of furniture dropped in front of the walls)."""
    ratio = _reach(poly, len(measured)) / np.maximum(measured, 1e-9)
    if skip is not None and skip.any():
        ratio = ratio[~skip]
    if not np.isfinite(ratio).all():
        return False
    lr = np.log(ratio)
    return bool(np.median(np.abs(lr)) < AGREE_MEDIAN and np.percentile(lr, 95) < np.log(1.5)
                and lr.max() < np.log(2.0)
                and np.mean(lr < -math.log(1.25)) <= AGREE_NEAR_SHARE)


def _snap_near_axes(poly, snap_deg, min_free=0.0, grazing_deg=0.0):
    """Edges within ``snap_deg`` of x or z snapped to it (at their length-weighted
    mean coordinate; neighbours on one axis merged), the others kept unless shorter
    than ``min_free`` or seen from the camera (the origin) within ``grazing_deg`` of
    end-on (then snapped too: such off-axis edges of a traced outline are noise, or
    its jumps between walls at two depths); corners are the intersections of
    consecutive lines. The auto mode's
    polygon in a Manhattan frame: a room with a long 30° wall keeps it
    (``_manhattanise`` would make it a step)."""
    n = len(poly)
    lines = []  # (kind, data, length): kind 0/1 axis (z or x const), 2 a free line
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        t = b - a
        length = float(np.linalg.norm(t))
        if length < 1e-9:
            continue
        ang = math.degrees(math.atan2(t[1], t[0])) % 180.0
        off = min(ang, abs(ang - 90.0), 180.0 - ang)
        mid = (a + b) / 2
        # the angle between the edge and the camera's ray to its middle: an edge seen
        # nearly end-on is where the outline jumps between walls at two depths (an
        # opening, an occlusion), not a wall
        seen = math.degrees(math.asin(min(1.0, abs(t[0] * mid[1] - t[1] * mid[0])
                                          / max(length * float(np.linalg.norm(mid)), 1e-12))))
        if off <= snap_deg or length < min_free or seen < grazing_deg:
            axis = 0 if min(ang, 180.0 - ang) <= 45.0 else 1  # 0: along x (z const)
            coord = (a[1] + b[1]) / 2 if axis == 0 else (a[0] + b[0]) / 2
            lines.append((axis, coord, length))
        else:
            nrm = np.array([-t[1], t[0]]) / length
            lines.append((2, (nrm, -float(nrm @ a)), length))
    lines = _merge_axis_runs(lines)
    if len(lines) < 3:
        return poly

    def as_line(item):
        kind, data, _ = item
        if kind == 0:
            return np.array([0.0, 1.0]), -data  # z = c
        if kind == 1:
            return np.array([1.0, 0.0]), -data  # x = c
        return data

    corners = []
    for i in range(len(lines)):
        l1, l2 = as_line(lines[i]), as_line(lines[(i + 1) % len(lines)])
        p = _intersect(l1, l2)
        if p is None:  # (nearly) parallel neighbours: keep the original corner
            return poly
        corners.append(p)
    out = np.array(corners, float)
    # a snapped short edge can push a corner past the next line: the outline then
    # folds over itself; keep the traced polygon instead
    return out if is_simple(out) else poly


def _drop_short_walls(poly, min_len, ceiling_met=None):
    """A Manhattan-frame outline without walls shorter than ``min_len``, shortest
    first: a short wall along an axis between two parallel ones turning the same way
    (a jog; bumps are :func:`_bridge_openings`') goes and its neighbours merge at
    their length-weighted coordinate; a short off-axis wall between two walls that meet
    goes and they meet at their intersection. A removal that would leave fewer than 4
    walls, fold the outline or lose the camera (the origin) is not made. With
    ``ceiling_met`` (:func:`_fill_notches`'), a side of a notch or bump whose face is
    seen holding the ceiling (the room's own, which :func:`_bridge_openings` kept),
    at least half ``min_len`` long and NOTCH_SIDE_SHARE of the face's distance (a
    network's depth wobbles by less), is not a jog."""
    def holds_ceiling(poly, i, f, t, length, kind):  # wall f: the face of a bump or notch
        if _bump(poly, f, kind) is None:
            return False
        u, v = poly[f], poly[(f + 1) % len(poly)]
        face = _edge_line(u, v)
        if length[i] < NOTCH_SIDE_SHARE * abs(face[1]):
            return False  # shallow for its distance: a wobble of the depth
        return _ceiling_beyond(u, v, face, ceiling_met, NOTCH_REACH) is False

    def propose(poly, i, t, length, kind):
        n = len(poly)
        p, q = (i - 1) % n, (i + 1) % n
        if _is_jog(i, t, kind):
            if ceiling_met is not None and np.isfinite(NOTCH_REACH) and \
                    length[i] >= min_len / 2 and (holds_ceiling(poly, i, p, t, length, kind) or
                                                  holds_ceiling(poly, i, q, t, length, kind)):
                return None  # the side of the room's own notch
            return _merge_jog(poly, i, length, kind)
        if kind[i] == 2:
            x = _intersect(_edge_line(poly[p], poly[i]), _edge_line(poly[q], poly[(q + 1) % n]))
            return None if x is None else \
                np.array([x if k == i else poly[k] for k in range(n) if k != q])
        return None
    return _shortest_first(poly, min_len, 5, propose)


JOG_END_ON_DEG = 3.0  # a jog whose face spans at most this in view (seen end-on) ...
JOG_JUMP_SHARE = 0.5  # ... where the columns' distances change by less than this share of its
# length across it (within half the smoothing's width each side: no jump, a slope of the
# depth's error) is no step: its walls merge (0: off)


def _drop_ramp_jogs(poly, dist):
    """A Manhattan-frame outline without the jogs its columns' distances ``dist`` do
    not jump at: a jog between two parallel walls seen end-on (within JOG_END_ON_DEG)
    hides the step behind it, so a real one sits at a jump of the distances, sharp
    after the median smoothing; where they change by less than JOG_JUMP_SHARE of the
    jog's length within half the smoothing's width each side of its ray, the outline
    stepped across a slope of the depth's error (a network's low-frequency error turns
    a straight wall's distances by several per cent over tens of degrees), and the two
    walls merge at their length-weighted coordinate, as :func:`_drop_short_walls`."""
    if JOG_JUMP_SHARE <= 0:
        return poly
    w = len(dist)
    half = _smooth_kernel(w) // 2 + 1

    def propose(poly, i, t, length, kind):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        if not _is_jog(i, t, kind) or _seen_deg(a, b) > JOG_END_ON_DEG:
            return None  # no jog, or its face shows: no jump to look for
        start, view = _arc(*(math.atan2(v[0], -v[1]) for v in (a, b)))
        c0 = int(math.floor(lonlat2pixel(start, 0.0, 1, w)[1]))
        c1 = int(math.ceil(lonlat2pixel(start + view, 0.0, 1, w)[1]))
        if abs(dist[(c1 + half) % w] - dist[(c0 - half) % w]) >= JOG_JUMP_SHARE * length[i]:
            return None  # a jump: a real step
        return _merge_jog(poly, i, length, kind)
    return _shortest_first(poly, math.inf, 5, propose)


def _is_jog(i, t, kind):
    """Whether edge i of a Manhattan-frame outline (:func:`_edge_kinds`' ``t`` and
    ``kind``) is a jog: along an axis, between two walls along the other that run the
    same way (a step, not the side of a bump)."""
    n = len(kind)
    p, q = (i - 1) % n, (i + 1) % n
    return bool(kind[i] < 2 and kind[p] == kind[q] == 1 - kind[i] and t[p] @ t[q] > 0)


def _merge_jog(poly, i, length, kind):
    """The outline without jog i (:func:`_is_jog`): its two neighbours merge at their
    length-weighted coordinate (None where the result runs parallel to a wall)."""
    n = len(poly)
    p, q = (i - 1) % n, (i + 1) % n
    ax = kind[p]  # the neighbours' axis: 0 along x (z = c), 1 along z (x = c)
    c = (poly[p, 1 - ax] * length[p] + poly[q, 1 - ax] * length[q]) / \
        max(length[p] + length[q], 1e-12)
    return _replace_walls(poly, p, q, ax, c)


OPENING_WIDE = 2.5  # a view out up to this wide (camera heights) is an opening too where the
# ceiling is seen meeting a wall across it at the bridge: a lintel (0: OPENING_WIDTH only)


def _bridge_openings(poly, max_width, ceiling_reach=None, ceiling_met=None, wide=0.0,
                     lintel=None):
    """A Manhattan-frame outline with its narrow bumps and notches bridged: a wall
    along an axis narrower than ``max_width`` whose neighbours leave it on the same
    side (out to a doorway's view of the room behind it, at least
    OPENING_DEPTH_RATIO of its width deep, its opening seen within OPENING_SEEN_DEG;
    in around furniture or a pillar, unless the ceiling's reach stops at its face
    within NOTCH_REACH: then it holds the ceiling, the room's own notch; with
    ``ceiling_met``, the reach only where a wall is seen meeting the ceiling: a
    seen extent that ends at tall furniture's top is not),
    between two walls parallel to it and nearer each other than to it, goes with
    its two sides, and those two walls merge at their length-weighted
    coordinate; narrowest first. A bump out up to ``wide`` is bridged too where
    ``lintel`` (the ceiling's reach where a wall is seen meeting it) stops within
    NOTCH_REACH of the bridge over ALCOVE_SHARE of the opening: a doorway's lintel,
    whose view a deep room behind widens (the outline's view runs along the axes
    from the door's jambs to the far wall's seen span: 1.6 m for a 1 m door 1.4 m
    away, 2.4 m beyond). A
    removal that would leave fewer than 4 walls, fold the outline or lose the
    camera is not made."""
    def propose(poly, i, t, length, kind):
        n = len(poly)
        k = kind[i]
        e = _bump(poly, i, kind)
        if e is None:
            return None
        c_face = poly[i, 1 - k]
        c_a, c_b = poly[e[0], 1 - k], poly[e[3], 1 - k]
        la, lb = length[e[0]], length[e[3]]
        c = (c_a * la + c_b * lb) / max(la + lb, 1e-12)
        if abs(c_face) > abs(c):  # a bump out: a view through a door, or part of the room
            u, v = poly[(i - 1) % n], poly[(i + 2) % n]  # the opening's two ends
            seen = _seen_deg(u, v)
            if min(abs(c_face - c_a), abs(c_face - c_b)) < OPENING_DEPTH_RATIO * length[i] \
                    or seen > OPENING_SEEN_DEG:
                return None
            line = (np.array([0.0, 1.0]) if k == 0 else np.array([1.0, 0.0]), -c)
            if _ceiling_goes_on(u, v, line, ceiling_reach):
                return None  # an alcove or an arm of the room
            if length[i] >= max_width and not _under_lintel(u, v, line, lintel):
                return None  # wide: only with the lintel seen
        elif length[i] >= max_width:
            return None
        elif np.isfinite(NOTCH_REACH):  # a notch in: furniture, unless it holds the ceiling
            face = (np.array([0.0, 1.0]) if k == 0 else np.array([1.0, 0.0]), -c_face)
            if _ceiling_beyond(poly[i], poly[(i + 1) % n], face,
                               ceiling_reach if ceiling_met is None else ceiling_met,
                               NOTCH_REACH) is False:
                return None  # the ceiling stops at its face: the room's own notch
        return _replace_walls(poly, e[0], e[3], k, c)  # the face, its sides, the outer walls
    return _shortest_first(poly, max(max_width, wide), 8, propose)


def _under_lintel(u, v, line, lintel):
    """Whether the ceiling is seen meeting a wall across the opening from u to v at
    ``line`` (``lintel``: the ceiling's reach where a wall meets it, NaN elsewhere):
    it stops within NOTCH_REACH of the line over ALCOVE_SHARE of the opening's columns."""
    return lintel is not None and _ceiling_beyond(u, v, line, lintel, NOTCH_REACH) is False


def _bump(poly, i, kind):
    """Whether wall i of a Manhattan-frame outline (:func:`_edge_kinds`' ``kind``) is
    the face of a bump or a notch: its two sides along the other axis, the outer walls
    beyond them along its own, both on one side of it and nearer each other than to it
    (not a staircase, nor walls at two depths). The edge indices (outer, side, side,
    outer), or None."""
    n = len(poly)
    k = kind[i]
    e = [(i + s) % n for s in (-2, -1, 1, 2)]  # outer, side, side, outer
    if k == 2 or kind[e[1]] != 1 - k or kind[e[2]] != 1 - k or \
            kind[e[0]] != k or kind[e[3]] != k:
        return None
    # the coordinate across the face: z (index 1) for a face along x (k = 0)
    c_face = poly[i, 1 - k]
    c_a, c_b = poly[e[0], 1 - k], poly[e[3], 1 - k]
    if (c_face - c_a) * (c_face - c_b) <= 0 or \
            abs(c_a - c_b) >= min(abs(c_face - c_a), abs(c_face - c_b)):
        return None
    return e


OPENING_CHAIN = 5  # a doorway's view bridged across at most this many walls (0: none)
OPENING_PARALLEL_DEG = 5.0  # the walls on either side of it parallel within this
ALCOVE_REACH = 1.5  # a view whose ceiling runs this far beyond the bridge is the room's
ALCOVE_SHARE = 0.5  # (over this share of its columns): not bridged (inf: as before)


def _ceiling_goes_on(u, v, line, ceiling_reach):
    """Whether the ceiling, seen from above, runs on beyond ``line`` (n, d) between
    the opening's ends u and v: an alcove or another arm of the room (its ceiling
    continues into it), not a view through a doorway (its lintel stops the room's
    ceiling at the wall)."""
    if not np.isfinite(ALCOVE_REACH):
        return False
    return bool(_ceiling_beyond(u, v, line, ceiling_reach, ALCOVE_REACH))


NOTCH_REACH = 1.1  # a notch whose ceiling stops within this of its face is the room's (inf: off)
NOTCH_MET = True  # ... where a wall is seen meeting the ceiling (False: also its seen extent)
NOTCH_SIDE_SHARE = 0.25  # and a notch's side this share of its face's distance is no jog


def _ceiling_beyond(u, v, line, ceiling_reach, factor):
    """Whether the ceiling's reach (:func:`_ceiling_reach`) over the columns between
    u and v lies beyond ``factor`` times ``line``'s distance along them, over
    ALCOVE_SHARE of them; None when the ceiling is seen over fewer."""
    if ceiling_reach is None:
        return None
    cols, dirs = _arc_columns(len(ceiling_reach), *(math.atan2(p[0], -p[1]) for p in (u, v)))
    if cols.sum() < 2:
        return None
    n, d = line
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -d / (dirs @ n)  # the line's distance along each column's ray
    r = ceiling_reach[cols]
    seen = np.isfinite(r) & (s > 0)
    if seen.sum() < ALCOVE_SHARE * cols.sum():
        return None
    return bool(np.mean(r[seen] > factor * s[seen]) >= ALCOVE_SHARE)


def _bridge_views(poly, max_width, ceiling_reach=None, wide=0.0, lintel=None):
    """An outline with its narrow views out bridged whatever their shape: two walls
    on one line (parallel within OPENING_PARALLEL_DEG, offsets within a quarter of the
    view's depth) with up to OPENING_CHAIN walls between them that all lie beyond that
    line, the opening narrower than ``max_width``, at least OPENING_DEPTH_RATIO of its
    width deep and seen within OPENING_SEEN_DEG: the walls between go and the two merge
    on their length-weighted line, narrowest opening first. A network's blurred view
    through a doorway comes out slanted or stepped, which :func:`_bridge_openings`'
    face-and-two-sides bump along an axis does not match; up to ``wide`` where
    ``lintel`` shows the ceiling stopping at the line (:func:`_bridge_openings`). A
    removal that would leave fewer than 4 walls, fold the outline or lose the camera
    is not made."""
    poly = np.asarray(poly, float)
    cos_par = math.cos(math.radians(OPENING_PARALLEL_DEG))
    while len(poly) >= 6 and OPENING_CHAIN > 0:
        n = len(poly)
        t, length, _, tol = _edge_kinds(poly)
        unit = t / np.maximum(length, 1e-12)[:, None]
        found = []
        for a in range(n):
            for m in range(2, min(OPENING_CHAIN, n - 4) + 1):  # walls between
                b = (a + m + 1) % n
                if unit[a] @ unit[b] < cos_par:
                    continue
                la, lb = length[a], length[b]
                along = unit[a] * la + unit[b] * lb
                along /= max(np.linalg.norm(along), 1e-12)
                nrm = np.array([-along[1], along[0]])
                # each wall's offset along nrm at its midpoint
                c_a = nrm @ (poly[a] + poly[(a + 1) % n]) / 2
                c_b = nrm @ (poly[b] + poly[(b + 1) % n]) / 2
                c = (c_a * la + c_b * lb) / max(la + lb, 1e-12)
                sign = 1.0 if c > 0 else -1.0  # away from the camera
                inner = poly[[(a + 2 + s) % n for s in range(m - 1)]] @ nrm
                depth, reach = float(np.min(sign * (inner - c))), float(np.max(sign * (inner - c)))
                u, v = poly[(a + 1) % n], poly[b]  # the opening's two ends
                width = abs(along @ (u - v))
                if depth <= 0 or abs(c_a - c_b) > 0.25 * reach or \
                        width >= max(max_width, wide) or reach < OPENING_DEPTH_RATIO * width:
                    continue
                if _seen_deg(u, v) > OPENING_SEEN_DEG:
                    continue
                if _ceiling_goes_on(u, v, (nrm, -c), ceiling_reach):
                    continue  # an alcove or an arm of the room
                if width >= max_width and not _under_lintel(u, v, (nrm, -c), lintel):
                    continue  # wide: only with the lintel seen
                found.append((width, a, b, (nrm, -c)))
        for _, a, b, line in sorted(found, key=lambda f: f[:3]):
            cand = _replace_with_line(poly, a, b, line)
            if cand is None:
                continue
            cand = _accept(cand, tol)
            if cand is not None:
                poly = cand
                break
        else:
            return poly
    return poly


def _accept(cand, tol):
    """A simplified outline without duplicate corners (within ``tol``) if it keeps at
    least 4 walls, is simple, of positive area and has the camera (the origin)
    inside; else None."""
    cand = _drop_duplicates(cand, tol)
    if len(cand) >= 4 and is_simple(cand) and polygon_area(cand) > 0 and \
            point_in_polygon(cand, 0.0, 0.0):
        return cand
    return None


def _seen_deg(u, v):
    """The angle (degrees) between two plan points as seen from the camera."""
    return abs(math.degrees(math.atan2(u[0] * v[1] - u[1] * v[0], u @ v)))


def _shortest_first(poly, limit, min_corners, propose):
    """An outline simplified one wall at a time, shortest first among the walls shorter
    than ``limit``, while it has at least ``min_corners`` corners: ``propose(poly, i,
    t, length, kind)`` (:func:`_edge_kinds`) gives the outline without wall i, or None;
    the first proposal that keeps at least 4 walls, a simple outline of positive area
    and the camera (the origin) inside is taken, and the search starts again."""
    poly = np.asarray(poly, float)
    while len(poly) >= min_corners:
        t, length, kind, tol = _edge_kinds(poly)
        for i in np.argsort(length):
            if length[i] >= limit:
                return poly
            cand = propose(poly, int(i), t, length, kind)
            if cand is None:
                continue
            cand = _accept(cand, tol)
            if cand is not None:
                poly = cand
                break
        else:
            return poly
    return poly


def _replace_walls(poly, first, last, axis, c):
    """The outline with its walls ``first`` .. ``last`` (edge indices, in order around
    it) replaced by one wall along ``axis`` (0: along x at z = c, 1: along z at x = c),
    meeting the walls before and after them; None where it runs parallel to one."""
    merged = (np.array([0.0, 1.0]) if axis == 0 else np.array([1.0, 0.0]), -c)
    return _replace_with_line(poly, first, last, merged)


def _replace_with_line(poly, first, last, merged):
    """:func:`_replace_walls` with any line ``merged`` = (n, d), n·p + d = 0."""
    n = len(poly)
    a = _intersect(_edge_line(poly[(first - 1) % n], poly[first]), merged)
    b = _intersect(merged, _edge_line(poly[(last + 1) % n], poly[(last + 2) % n]))
    if a is None or b is None:
        return None
    # corner ``first`` and corner ``last + 1`` move onto the new wall, those between go
    gone = {(first + j) % n for j in range(1, (last - first) % n + 1)}
    end = (last + 1) % n
    return np.array([a if j == first else b if j == end else poly[j]
                     for j in range(n) if j not in gone])


def _edge_kinds(poly):
    """A polygon's edges: vectors (N, 2), lengths, kinds (0 along x, 1 along z, 2
    neither; within a relative 1e-9) and that tolerance."""
    t = np.roll(poly, -1, axis=0) - poly
    length = np.hypot(t[:, 0], t[:, 1])
    tol = 1e-9 * max(float(length.max()), 1e-12)
    kind = np.where(np.abs(t[:, 1]) <= tol, 0, np.where(np.abs(t[:, 0]) <= tol, 1, 2))
    return t, length, kind, tol


def _edge_line(a, b):
    """The line through points a and b as (n, d), n·p + d = 0."""
    t = b - a
    nrm = np.array([-t[1], t[0]]) / max(float(np.hypot(t[0], t[1])), 1e-12)
    return nrm, -float(nrm @ a)


def _merge_axis_runs(lines):
    """Consecutive ``(kind, coord, length)`` edges on one axis (kind 0: along x, z =
    coord; 1: along z, x = coord) merged into one at their length-weighted mean
    coordinate, the last with the first too (the outline is closed); free lines (kind
    2, any data) are kept as they are."""
    out = []
    for kind, data, length in lines:
        if out and kind < 2 and out[-1][0] == kind:
            _, pc, pl = out[-1]
            out[-1] = (kind, (pc * pl + data * length) / max(pl + length, 1e-12), pl + length)
        else:
            out.append((kind, data, length))
    if len(out) > 1 and out[0][0] == out[-1][0] and out[0][0] < 2:
        k0, c0, l0 = out[0]
        _, c1, l1 = out.pop()
        out[0] = (k0, (c0 * l0 + c1 * l1) / max(l0 + l1, 1e-12), l0 + l1)
    return out


def _manhattanise(poly):
    """Edges snapped to x or z: each edge takes the axis nearest its direction
    and its median coordinate; consecutive edges on one axis are merged; corners
    are the intersections (an L step is inserted between parallel edges)."""
    n = len(poly)
    edges = []
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        t = b - a
        axis = 0 if abs(t[0]) >= abs(t[1]) else 1  # 0: along x (z const), 1: along z
        coord = (a[1] + b[1]) / 2 if axis == 0 else (a[0] + b[0]) / 2
        edges.append((axis, coord, float(np.linalg.norm(t))))
    edges = _merge_axis_runs(edges)
    if len(edges) < 4:
        return poly
    corners = []
    for i in range(len(edges)):
        (ax1, c1, _), (_, c2, _) = edges[i], edges[(i + 1) % len(edges)]
        corners.append((c2, c1) if ax1 == 0 else (c1, c2))
    return np.array(corners, float)


def _drop_duplicates(poly, tol):
    keep = [0]
    for i in range(1, len(poly)):
        if np.linalg.norm(poly[i] - poly[keep[-1]]) > tol:
            keep.append(i)
    if len(keep) > 1 and np.linalg.norm(poly[keep[-1]] - poly[keep[0]]) <= tol:
        keep.pop()
    return poly[keep]


def _num(v):
    """A number for the layout's JSON: rounded to 6 decimals, never -0.0."""
    return round(float(v), 6) + 0.0


def _result(poly, fy, cy, scale, metric, mode, manhattan_frame, ceiling_seen, edges=None):
    p = poly * scale
    walls = []
    support = edge_support(poly, edges, fy, cy) if edges is not None else None
    for a, b in zip(p, np.roll(p, -1, axis=0)):
        t = b - a
        length = float(np.linalg.norm(t))
        n = np.array([-t[1], t[0]]) / max(length, 1e-12)
        d = -float(n @ a)
        if d < 0:
            n, d = -n, -d
        walls.append({"normal": [_num(n[0]), 0.0, _num(n[1])],
                      "d": _num(d), "from": [_num(v) for v in a],
                      "to": [_num(v) for v in b], "length": _num(length)})
    if support is not None:
        for wall, (f, c, _, _) in zip(walls, support):
            wall["photo_edges"] = {"floor": round(float(f), 3), "ceiling": round(float(c), 3)}
    right = all(abs(w1["normal"][0] * w2["normal"][0] + w1["normal"][2] * w2["normal"][2])
                < math.sin(math.radians(1)) for w1, w2 in zip(walls, walls[1:] + walls[:1]))
    return {"metric": bool(metric), "camera_height": _num(fy * scale),
            "floor_y": _num(-fy * scale), "ceiling_y": _num(cy * scale),
            "polygon": [[_num(x), _num(z)] for x, z in p],
            "walls": walls, "manhattan": bool(right),
            "area": _num(polygon_area(p)),
            "perimeter": _num(sum(w_["length"] for w_ in walls)),
            "mode": mode, "ceiling_seen": bool(ceiling_seen),
            "unit_scale": float(scale),
            **({} if support is None else {"photo_edges": round(_support_share(support), 3)})}


EDGE_SUPPORT_TOL = 0.03  # an image line lies on a wall's floor or ceiling edge within this
# relative distance of the wall (LSD's scatter; a baseboard's shadow moves the foot's line)
EDGE_SUPPORT_MIN = 0.2  # a wall with less of its view on either edge is the depth's alone
# (dashed on the plan)
EDGE_SUPPORT_STEP_DEG = 0.25  # the views are sampled this finely
EDGE_SUPPORT_DIR_DEG = 5.0  # a line along a wall runs within this of its direction (each sample
# judged along its own ray: a wall a few degrees off its edge still meets it over part of it)


def edge_support(poly, edges, fy, cy):
    """How much of each wall the photo's lines confirm: per wall of ``poly`` ((N, 2)
    [x, z] corners around the camera, in the units of ``fy`` and ``cy``, the floor's
    depth below and the ceiling's height above the camera) the share of its view along
    which a line of ``edges`` (:func:`image_edges`) runs along it (within
    EDGE_SUPPORT_DIR_DEG) and lies on its foot (taken at the floor) or its ceiling edge
    (taken at the ceiling) within EDGE_SUPPORT_TOL of its distance along that ray.

    Returns (N, 4) floats: the floor's share, the ceiling's, either's, and the wall's
    view in radians, both over the rays along which the camera sees it (a nearer wall
    of the outline hides it nowhere there; view 0, and shares 0, for a wall the camera
    sees edge-on, from behind or not at all). A wall whose shares are both small is
    where the layout rests on the network's depth alone.

    Examples
    --------
    >>> import numpy as np
    >>> poly = np.array([[-2.0, -3.0], [2.0, -3.0], [2.0, 1.0], [-2.0, 1.0]])
    >>> mid = np.array([[0.0, -1.0]])  # one ceiling line along the wall at z = -3, ±20°
    >>> edges = {"normal": mid, "k": np.array([3.0]), "floor": np.array([False]),
    ...          "ends": np.radians([[-20.0, 20.0]])}
    >>> s = edge_support(poly, edges, 1.0, 1.0)
    >>> round(float(s[0, 1]), 2), float(s[0, 0]), round(float(np.degrees(s[0, 3])), 1)
    (0.59, 0.0, 67.4)
    """
    n = len(poly)
    out = np.zeros((n, 4))
    dist = edges["k"] * np.where(edges["floor"], fy, cy)
    # the longitudes each line covers, between its ends (its span is its great circle's
    # angle, less than that off the horizon)
    line_start, line_len = _arcs(edges["ends"])
    tol = math.log1p(EDGE_SUPPORT_TOL)
    lon = np.arctan2(poly[:, 0], -poly[:, 1])
    nxt = np.roll(poly, -1, axis=0)
    turn = np.sign(np.sum(poly[:, 0] * nxt[:, 1] - nxt[:, 0] * poly[:, 1]))
    for i in range(n):
        f = _wall_frame(poly, i)
        a, b = poly[i], nxt[i]
        faces = ((b[0] - a[0]) * -a[1] - (b[1] - a[1]) * -a[0]) * turn  # the camera's side
        if f is None or faces <= 0:
            continue  # edge-on, or its back to the camera (beyond an inner corner)
        u, d0 = f[0], f[1]
        start, view = _arc(lon[i], lon[(i + 1) % n])
        if view <= 0:
            continue
        steps = max(int(math.ceil(math.degrees(view) / EDGE_SUPPORT_STEP_DEG)), 1)
        samples = start + (np.arange(steps) + 0.5) * view / steps
        rays = np.stack([np.sin(samples), -np.cos(samples)], 1)  # plan directions (x, z)
        with np.errstate(divide="ignore", invalid="ignore"):
            wall = d0 / (rays @ u)  # the wall's distance along each sample's ray
        seen = wall <= ray_distance(poly, rays) * (1 + 1e-6)  # no nearer wall in front
        if not seen.any():
            continue
        samples, rays, wall, view = samples[seen], rays[seen], wall[seen], view * seen.mean()
        cover = []
        for floor in (True, False):
            idx = np.flatnonzero((edges["normal"] @ u > math.cos(math.radians(
                EDGE_SUPPORT_DIR_DEG))) & (edges["floor"] == floor))
            inside = (samples[:, None] - line_start[idx][None, :]) % (2 * math.pi) <= \
                line_len[idx][None, :]
            with np.errstate(divide="ignore", invalid="ignore"):
                line = dist[idx][None, :] / (rays @ edges["normal"][idx].T)
                near = np.abs(np.log(line / wall[:, None])) < tol
            cover.append((inside & near).any(1))
        out[i] = cover[0].mean(), cover[1].mean(), (cover[0] | cover[1]).mean(), view
    return out


def layout_depth(layout, h, w):
    """Range to the shell along every ray, in the layout's own units (H, W)."""
    fy, cy = -layout["floor_y"], layout["ceiling_y"]
    lon, lat = equirect_lonlat(h, w)
    reach = _reach(layout["polygon"], w)  # horizontal distance per column
    cl = np.cos(lat)
    sl = np.sin(lat)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_wall = reach[None, :] / cl
        t_flat = np.where(sl < 0, fy / -sl, np.where(sl > 0, cy / sl, np.inf))
    out = np.minimum(t_wall, t_flat)
    return np.where(np.isfinite(out), out, 0).astype(np.float32)


def check_layout(layout):
    """A bundle's ``meta["layout"]`` (DESIGN.md §8) checked before use: the same dict,
    or InputError saying what is wrong (a layout from a file is data, not trusted)."""
    def bad(why):
        return InputError(f"bundle's layout is not a popup layout: {why} (run popup "
                          f"layout again)")

    def number(v):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer,
                                                                  np.floating)):
            raise TypeError
        return float(v)

    if not isinstance(layout, dict):
        raise bad("not a JSON object")
    try:
        poly = np.array([[number(x), number(z)] for x, z in layout["polygon"]], np.float64)
        fy, cy = number(layout["floor_y"]), number(layout["ceiling_y"])
        scale = number(layout.get("unit_scale", 1.0))
        walls = layout["walls"]
        planes = np.array([[number(a) for a in w["normal"]] + [number(w["d"])]
                           for w in walls], np.float64)
    except KeyError as exc:
        raise bad(f"it has no {exc}") from None
    except (TypeError, ValueError, OverflowError):  # (an integer too large for a float)
        raise bad("its polygon, floor_y, ceiling_y, unit_scale or walls are not the "
                  "numbers DESIGN.md §8 gives them") from None
    if len(poly) < 3 or len(poly) > 10_000 or not np.isfinite(poly).all():
        raise bad("'polygon' must hold at least 3 finite [x, z] corners")
    if not (math.isfinite(fy) and math.isfinite(cy) and fy < 0 < cy):
        raise bad("'floor_y' must be below the camera and 'ceiling_y' above it")
    if not (math.isfinite(scale) and scale > 0):
        raise bad("'unit_scale' must be a positive number")
    if planes.ndim != 2 or planes.shape[1] != 4 or len(planes) != len(poly) or \
            not np.isfinite(planes).all() or \
            np.abs(np.linalg.norm(planes[:, :3], axis=1) - 1).max() > 1e-3 or \
            np.abs(planes[:, 1]).max() > 1e-3:
        raise bad("'walls' must hold one vertical wall per corner, each a unit normal "
                  "[nx, 0, nz] and a distance d")
    return layout


def shell_planes(layout):
    """The shell's planes in ``planes``' convention ((M, 4) float64, unit n facing the
    camera, n·X + d = 0; layout units): the floor, the ceiling, then each wall."""
    rows = [[0.0, 1.0, 0.0, -float(layout["floor_y"])],
            [0.0, -1.0, 0.0, float(layout["ceiling_y"])]]
    rows += [list(map(float, wall["normal"])) + [float(wall["d"])] for wall in layout["walls"]]
    return np.array(rows, np.float64)


def unit_scale(layout):
    """The layout's output units per depth unit (``"unit_scale"``; 1 when absent)."""
    return float(layout.get("unit_scale") or 1.0)


def check_shell_tolerance(tol, name="the shell tolerance"):
    """``tol`` if it lies strictly between 0 and 1, else an InputError naming the
    option (``name``)."""
    if not 0 < tol < 1:
        raise InputError(f"{name} must lie between 0 and 1, got {tol}")
    return tol


def onto_shell(bundle, tol):
    """The bundle's popped-up depth with every pixel within ``tol`` (relative) of the
    room shell moved onto it: ``(depth, labels, planes)`` for :func:`build_mesh`,
    the shell's surfaces (floor, ceiling, walls: :func:`shell_planes`, in the depth's
    units) appended to the planes as K+1, K+2, ... Pixels nearer than the shell by more
    (furniture) or farther (a view through a doorway or window) keep their own depth
    and plane. Needs ``layout_depth`` and ``meta["layout"]`` (``popup layout``)."""
    check_shell_tolerance(tol)
    lay = bundle.meta.get("layout")
    if lay is None or "layout_depth" not in bundle:
        raise InputError("bundle has no layout (needed to snap onto the shell): run "
                         "popup layout first")
    check_layout(lay)
    shell = bundle["layout_depth"].astype(np.float32)
    pd = bundle["plane_depth"] if "plane_depth" in bundle else bundle.require("depth")[0]
    h, w = pd.shape
    labels = bundle.get("labels")
    labels = np.zeros((h, w), np.int32) if labels is None else labels.astype(np.int32)
    planes = bundle.get("planes")
    if planes is None:  # (labels without planes name nothing)
        planes, labels = np.zeros((0, 4), np.float32), np.zeros((h, w), np.int32)
    sp = shell_planes(lay)
    sp[:, 3] /= unit_scale(lay)  # into the depth's units
    with np.errstate(divide="ignore", invalid="ignore"):
        near = (shell > 0) & (pd > 0) & (np.abs(pd / shell - 1) < tol)
    # each snapped pixel's surface: the shell plane its shell point lies on
    b = equirect_rays(h, w)[near]
    pts = b * shell[near][:, None]
    which = np.argmin(np.abs(pts @ sp[:, :3].T + sp[:, 3]), axis=1)
    out_d, out_l = pd.copy(), labels.copy()
    out_d[near] = shell[near]
    out_l[near] = len(planes) + 1 + which
    return out_d, out_l, np.vstack([planes, sp]).astype(np.float32)


COLUMNS = ("auto", "boundary", "depth", "both")
#: What ``columns="auto"`` uses for a bundle with the network's room boundary (chosen by
#: measurement, docs/LAYOUT.md: "The network's room boundary").
AUTO_COLUMNS = "both"


def layout_bundle(bundle, *, camera_height=None, mode="auto", outline="lines", columns="auto",
                  edges=True):
    """``popup layout`` on a fitted bundle, in place: ``meta["layout"]`` (DESIGN.md
    §8) and ``layout_depth`` (range in the bundle's depth units).

    Lengths in the layout are metres when ``camera_height`` is given or the
    bundle was already scaled by ``popup fit --camera-height`` (``meta["scale"]``),
    else units of the camera height (``"metric": false``).

    Parameters
    ----------
    bundle : popup_cli.bundle.Bundle
        Needs ``depth`` ((H, W) float32, metres), ``labels`` ((H, W) int32) and
        ``planes`` ((K, 4) float32) in the aligned frame; uses the plane areas of
        ``meta["planes"]`` and ``meta["align"]`` when present. Gets
        ``layout_depth`` ((H, W) float32, range to the shell along each ray, in
        the depth's units, 0 where none).
    camera_height : float or None, optional
        Metres from the camera down to the floor plane: the layout is scaled to
        it.
    mode : {"auto", "manhattan", "atlanta"}, optional
        As in :func:`room_layout`.
    outline : {"lines", "trace"}, optional
        As in :func:`room_layout`.
    columns : {"auto", "boundary", "depth", "both"}, optional
        The evidence for the walls: ``"boundary"``, the network's room shell per
        column (``meta["layout_boundary"]``, from a model with a ``layout`` output);
        ``"depth"``, the fitted planes and the network's depth (popup's layout
        before that output); ``"both"``, the two per-column distances fused
        (:func:`room_layout`'s ``fuse``); ``"auto"`` (default): :data:`AUTO_COLUMNS`
        when the bundle has a boundary, else ``"depth"``.
    edges : bool, optional
        Whether the per-column outline's walls move onto the image's floor and
        ceiling edges and its short jogs under one straight ceiling edge go
        (``rgb`` of :func:`room_layout`; default True, when the bundle has ``rgb``):
        the photo's line segments of ``meta["segments"]`` when predict or import kept
        them (``segments`` of :func:`room_layout`), else LSD's on ``rgb``.

    Returns
    -------
    dict
        The DESIGN.md §8 object (``frame``, ``rotation`` and :func:`room_layout`'s
        keys), also stored in ``meta["layout"]``.

    Raises
    ------
    InputError
        When the bundle lacks a map, ``mode`` is unknown or ``camera_height`` is
        not > 0.
    ProcessingError
        When no floor is found (or, with ``camera_height``, no floor plane), or
        :func:`room_layout` cannot close the room.

    Examples
    --------
    >>> from popup_cli.analytic import analytic_room
    >>> lay = layout_bundle(analytic_room(64, seed=0))
    >>> lay["metric"], lay["camera_height"], len(lay["walls"])
    (False, 1.0, 8)
    """
    from popup_cli.align import bundle_segments
    from popup_cli.predict import layout_boundary

    depth, labels, planes = bundle.require("depth", "labels", "planes", stage="layout")
    use_edges = bool(edges and "rgb" in bundle.arrays)
    if columns not in COLUMNS:
        raise InputError(f"columns must be one of {', '.join(COLUMNS)}, got {columns!r}")
    boundary = layout_boundary(bundle.meta)
    if columns in ("boundary", "both") and not boundary:
        raise InputError("the bundle has no per-column room boundary (its model has no "
                         "'layout' output): use --columns depth")
    used = AUTO_COLUMNS if columns == "auto" and boundary else \
        "depth" if columns == "auto" else columns
    if used == "depth":
        boundary = None
    stats = bundle.meta.get("planes") or []
    areas = np.array([s.get("area", 0.0) for s in stats], float) \
        if len(stats) == len(planes) else None
    align = bundle.meta.get("align") or {}
    weights = areas if areas is not None else \
        np.bincount(labels.ravel(), minlength=len(planes) + 1)[1:].astype(float)
    floor, _, walls, _, _ = _planes_by_kind(np.asarray(planes, float), weights)
    if mode == "auto" and not align.get("manhattan"):
        dirs = _plane_directions(np.asarray(planes, float), walls, weights)
        if dirs is not None and len(dirs) == 2:  # (a chamfer's direction: walls stay free)
            return _layout_in_walls_frame(bundle, dirs, camera_height=camera_height,
                                          outline=outline, columns=columns, edges=edges)
    elif mode in ("auto", "manhattan") and align.get("manhattan") and \
            align.get("frame_turns", 0) < 2:  # (a turned copy's walls are on its axes)
        tilt = _frame_tilt(np.asarray(planes, float), walls, weights)
        if tilt:  # the walls' own axes, a fraction of a degree off the alignment's
            return _layout_in_walls_frame(
                bundle, [tilt, tilt + 90.0], mode=mode, camera_height=camera_height,
                outline=outline, columns=columns, edges=edges,
                wall_directions=None if align.get("wall_directions_deg") is None else
                [d if d in (0.0, 90.0) else d - tilt for d in align["wall_directions_deg"]])
    if camera_height is not None:
        if not camera_height > 0:
            raise InputError(f"camera height must be > 0 metres, got {camera_height}")
        if floor is None:
            raise ProcessingError("no floor plane found: cannot scale to the camera height")
        scale, metric = camera_height / float(planes[floor, 3]), True
    elif bundle.meta.get("scale"):
        scale, metric = 1.0, True  # fit --camera-height already made it metric
    else:
        fy = float(planes[floor, 3]) if floor is not None else None
        if fy is None:
            lon, lat = equirect_lonlat(*depth.shape)
            fy = _height_from_pixels(depth, lat, -1)
        if not fy:
            raise ProcessingError("no floor in sight: cannot make a layout")
        scale, metric = 1.0 / fy, False
    lay = room_layout(depth, labels, planes, areas=areas, mode=mode,
                      manhattan_frame=bool(align.get("manhattan")), scale=scale, metric=metric,
                      outline=outline, boundary=boundary, fuse=used == "both",
                      wall_directions=align.get("wall_directions_deg"),
                      rgb=bundle["rgb"] if use_edges else None,
                      segments=bundle_segments(bundle.meta) if use_edges else None)
    rot = align.get("rotation") or np.eye(3).tolist()
    lay = {"frame": bundle.meta.get("frame"), "rotation": rot, **lay}
    bundle["layout_depth"] = layout_depth(lay, *depth.shape) / np.float32(lay["unit_scale"])
    bundle.meta["layout"] = lay
    bundle.add_stage("layout", {"mode": mode, "camera_height": camera_height,
                                "outline": outline, "columns": used,
                                "edges": use_edges,
                                "segments": use_edges and
                                bundle.meta.get("segments") is not None,
                                "evidence": lay.get("evidence", "planes")})
    return lay


def _layout_in_walls_frame(bundle, dirs, mode="auto", wall_directions=(0.0, 90.0), **kw):
    """:func:`layout_bundle` of a bundle that was not aligned to a Manhattan frame
    (popup align refused it: too few lines in a dark or bare room) but whose fitted
    walls run along those two perpendicular directions only (``dirs``, from
    :func:`_plane_directions`), or was aligned a fraction of a degree off its walls
    (:func:`_frame_tilt`): on a copy turned about the vertical so that they are x and
    z, as an aligned one (``wall_directions``: the image's wall directions in the turned
    frame), the result turned back. The bundle's own frame is kept (``rotation`` as
    before)."""
    import copy

    from popup_cli.align import rotate_bundle
    from popup_cli.bundle import Bundle

    theta = math.radians(dirs[0])
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # φ → φ − θ in the plan
    turned = Bundle(dict(bundle.arrays), copy.deepcopy(bundle.meta))
    rotate_bundle(turned, rot)  # (a turn about the vertical: the boundary's columns shift)
    h, w = bundle.shape
    turned.meta["align"] = {"rotation": rot.tolist(), "manhattan": True,
                            "wall_directions_deg": None if wall_directions is None else
                            [float(d) for d in wall_directions],
                            "frame_turns": (bundle.meta.get("align") or {}).get("frame_turns",
                                                                                0) + 1}
    lay = layout_bundle(turned, mode=mode, **kw)

    def back(x, z):
        return [_num(c * x - s * z), _num(s * x + c * z)]

    lay["polygon"] = [back(*p) for p in lay["polygon"]]
    for wall in lay["walls"]:
        nx, nz = back(wall["normal"][0], wall["normal"][2])
        wall["normal"] = [nx, 0.0, nz]
        wall["from"], wall["to"] = back(*wall["from"]), back(*wall["to"])
    lay["frame"] = bundle.meta.get("frame")
    lay["rotation"] = (bundle.meta.get("align") or {}).get("rotation") or np.eye(3).tolist()
    bundle["layout_depth"] = layout_depth(lay, h, w) / np.float32(lay["unit_scale"])
    bundle.meta["layout"] = lay
    params = dict(turned.meta["stages"][-1]["params"], walls_frame_deg=round(dirs[0], 3))
    bundle.add_stage("layout", params)
    return lay


# -- the floor plan ------------------------------------------------------------------

def _nice_step(span):
    raw = span / 4
    for step in (0.1, 0.2, 0.25, 0.5, 1, 2, 2.5, 5, 10, 20, 50):
        if step >= raw:
            return step
    return 100.0


PLAN_SIZE = 800  # the plan's square drawing area, pixels (SVG user units); a 120 legend below


def _plan_geometry(layout, size=PLAN_SIZE, margin=90):
    """Primitives of the plan in pixels: north (−z) up, x to the right."""
    poly = np.asarray(layout["polygon"], float)
    lo, hi = poly.min(0), poly.max(0)
    span = float(max(hi - lo))
    k = (size - 2 * margin) / max(span, 1e-9)
    centre = (lo + hi) / 2

    def px(p):  # plan (x, z) -> image (u, v); −z (the image centre's direction) is up
        return (size / 2 + (p[0] - centre[0]) * k, size / 2 + (p[1] - centre[1]) * k)

    return poly, px, k, span


def plan_svg(layout, title=""):
    """The floor plan as an SVG document (text).

    Seen from above, north (−z, the image centre's direction) up, x to the right:
    the polygon, each wall's length, the camera, a north arrow, a scale bar and a
    legend (area, ceiling height, camera height).

    Parameters
    ----------
    layout : dict
        A layout (:func:`room_layout` or :func:`layout_bundle`): ``polygon``,
        ``walls``, ``metric``, ``area``, ``floor_y``, ``ceiling_y``,
        ``camera_height`` and ``manhattan`` are drawn.
    title : str, optional
        A caption under the plan (XML-escaped).

    Returns
    -------
    str
        The SVG document, 800 × 920 user units, lengths in metres (``m``) or in
        camera heights (``h``).

    Examples
    --------
    >>> from popup_cli.analytic import analytic_room
    >>> plan_svg(layout_bundle(analytic_room(64, seed=0)))[:4]
    '<svg'
    """
    poly, px, k, span = _plan_geometry(layout)
    ushort = "m" if layout["metric"] else "h"
    size = PLAN_SIZE
    pts = " ".join(f"{u:.1f},{v:.1f}" for u, v in (px(p) for p in poly))
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size + 120}" '
           f'viewBox="0 0 {size} {size + 120}" font-family="Helvetica, Arial, sans-serif">',
           '<rect width="100%" height="100%" fill="white"/>',
           f'<polygon points="{pts}" fill="#f3efe6" stroke="#222" stroke-width="6" '
           f'stroke-linejoin="miter"/>']
    for (u0, v0), (u1, v1) in _dashed_walls(layout, px):
        out.append(f'<line x1="{u0:.1f}" y1="{v0:.1f}" x2="{u1:.1f}" y2="{v1:.1f}" '
                   f'stroke="white" stroke-width="8"/>'
                   f'<line x1="{u0:.1f}" y1="{v0:.1f}" x2="{u1:.1f}" y2="{v1:.1f}" '
                   f'stroke="#222" stroke-width="6" stroke-dasharray="{DASH:g} {DASH:g}"/>')
    cu, cv = px(np.zeros(2))
    # Helvetica at 18 units: about 0.56 em per character of these labels, 18 high
    for u, v, ang, text in _wall_labels(
            layout, ushort, px, lambda s: (0.56 * 18 * len(s), 18.0), rotate=True,
            keep_out=[(cu - 10, cv - 24, cu + 70, cv + 10)]):
        out.append(f'<text x="{u:.1f}" y="{v:.1f}" font-size="18" text-anchor="middle" '
                   f'dominant-baseline="middle" transform="rotate({ang:.1f} {u:.1f} {v:.1f})"'
                   f'>{text}</text>')
    out.append(f'<circle cx="{cu:.1f}" cy="{cv:.1f}" r="7" fill="#c0392b"/>')
    out.append(f'<text x="{cu + 12:.1f}" y="{cv - 10:.1f}" font-size="14" fill="#c0392b">'
               f'camera</text>')
    # north arrow: the image centre's direction (−z)
    out.append('<path d="M 60 30 L 70 60 L 60 54 L 50 60 Z" fill="#222"/>'
               '<text x="60" y="80" font-size="14" text-anchor="middle">N</text>')
    step = _nice_step(span)
    bar = step * k
    y0 = size + 20
    out.append(f'<rect x="40" y="{y0}" width="{bar:.1f}" height="8" fill="#222"/>')
    out.append(f'<text x="40" y="{y0 + 28}" font-size="14">0</text>'
               f'<text x="{40 + bar:.1f}" y="{y0 + 28}" font-size="14" text-anchor="middle">'
               f'{step:g} {ushort}</text>')
    legend, notes = plan_legend(layout)
    out.append(f'<text x="{size - 30}" y="{y0 + 8}" font-size="16" text-anchor="end">'
               f'{_xml(title)}</text>')
    # the long lines below the scale bar's labels (they ran over its "N m" label)
    out.append(f'<text x="{size - 30}" y="{y0 + 58}" font-size="16" text-anchor="end">'
               f'{legend}</text>')
    out.append(f'<text x="{size - 30}" y="{y0 + 82}" font-size="13" text-anchor="end" '
               f'fill="#666">{notes}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


DASH = 12.0  # plan units: the dashes and gaps of a wall the photo's edges do not confirm


def _unconfirmed(wall):
    """Whether a layout's wall is the network's depth alone: its ``photo_edges`` (when
    it has them, as numbers) both under EDGE_SUPPORT_MIN."""
    seen = wall.get("photo_edges") if isinstance(wall, dict) else None
    if not isinstance(seen, dict):
        return False
    from popup_cli.bundle import is_number

    shares = [seen.get(k) for k in ("floor", "ceiling")]
    return all(is_number(s) and s < EDGE_SUPPORT_MIN for s in shares)


def unconfirmed_walls(layout):
    """Per wall of a layout whether neither its foot nor its ceiling edge is on the
    photo's lines: its ``photo_edges`` both under EDGE_SUPPORT_MIN (False for a wall
    without them, or with anything else there: a layout from a file is data).

    >>> unconfirmed_walls({"walls": [{"photo_edges": {"floor": 0.0, "ceiling": 0.1}},
    ...                              {"photo_edges": {"floor": 0.5, "ceiling": 0.0}}, {}]})
    [True, False, False]
    """
    return [_unconfirmed(w) for w in layout["walls"]]


def _dashed_walls(layout, px):
    """The plan's dashed walls: per unconfirmed wall (:func:`unconfirmed_walls`) its
    ends in plan pixels, pulled in by 6 so that the corners stay solid."""
    poly = np.asarray(layout["polygon"], np.float64)
    out = []
    for i, doubt in enumerate(unconfirmed_walls(layout)[:len(poly)]):
        if not doubt:
            continue
        a, b = np.asarray(px(poly[i]), float), np.asarray(px(poly[(i + 1) % len(poly)]), float)
        length = float(np.linalg.norm(b - a))
        if length > 4 * DASH:
            t = (b - a) / length * 6.0
            out.append(((a + t).tolist(), (b - t).tolist()))
    return out


def plan_legend(layout):
    """The plan's legend, for both renderers: the line of the area and the heights, and
    the line of the walls' count, their angles, the unit and, where some are, what the
    dashed walls mean."""
    u = "m" if layout["metric"] else "h"
    legend = (f'area {layout["area"]:.2f} {u}², ceiling '
              f'{layout["ceiling_y"] - layout["floor_y"]:.2f} {u} high, camera '
              f'{layout["camera_height"]:.2f} {u} above the floor'
              f'{"" if layout["metric"] else " (lengths in camera heights)"}')
    notes = (f'{len(layout["walls"])} walls, '
             f'{"right angles" if layout["manhattan"] else "general angles"}; unit: '
             f'{"m" if layout["metric"] else "camera heights"}')
    if any(unconfirmed_walls(layout)):
        notes += "; dashed: no floor or ceiling edge in the photo"
    return legend, notes


def _wall_labels(layout, unit, px, text_size, rotate, size=PLAN_SIZE, keep_out=()):
    """Where each wall's length label goes, for both plan renderers: per wall (in the
    layout's order) the label's centre (u, v) in pixels, its angle in degrees (0
    unless ``rotate``: along the wall, upright) and its text.

    ``text_size(text)`` gives the label's (width, height) in pixels. Labels are placed
    longest wall first, each at the first free place of: just inside its wall, just
    outside, slid along the wall by up to its own width either way, then farther off;
    free means within the canvas, clear of the other labels, of every wall line and of
    the ``keep_out`` boxes ((u0, v0, u1, v1): the camera's mark). A label with no free
    place keeps the first (short walls in a corner crowded on every side)."""
    poly = np.asarray(layout["polygon"], float)
    corners = np.array([px(p) for p in poly])
    seg = []  # points along the wall lines, 2 px apart
    for a, b in zip(corners, np.roll(corners, -1, 0)):
        m = max(2, int(np.linalg.norm(b - a) / 2))
        seg.append(a + (b - a) * np.linspace(0, 1, m)[:, None])
    seg = np.concatenate(seg)
    boxes = [np.asarray(b, float) for b in keep_out]
    out = [None] * len(layout["walls"])
    lengths = [w["length"] for w in layout["walls"]]
    for i in np.argsort(lengths)[::-1]:
        wall = layout["walls"][i]
        a, b = np.array(wall["from"]), np.array(wall["to"])
        mid, t = (a + b) / 2, (b - a) / max(np.linalg.norm(b - a), 1e-12)
        n = np.array([-t[1], t[0]])
        inward = n if n @ (-mid) > 0 else -n
        text = f'{wall["length"]:.2f} {unit}'
        w, h = text_size(text)
        ang = math.degrees(math.atan2(t[1], t[0])) if rotate else 0.0
        if ang > 90 or ang < -90:
            ang -= math.copysign(180.0, ang)
        c, s = abs(math.cos(math.radians(ang))), abs(math.sin(math.radians(ang)))
        ex, ey = c * w / 2 + s * h / 2, s * w / 2 + c * h / 2  # the label's half box
        across = abs(inward[0]) * ex + abs(inward[1]) * ey + 8
        centre = np.array(px(mid))
        tries = [(side * (across + ring * (h + 6)), slide * w)
                 for ring in range(3) for slide in (0.0, 0.6, -0.6, 1.2, -1.2)
                 for side in (1, -1)]
        first = None
        for off, slide in tries:
            p = centre + inward * off + t * slide
            box = np.array([p[0] - ex, p[1] - ey, p[0] + ex, p[1] + ey])
            first = p if first is None else first
            if box[0] < 2 or box[1] < 2 or box[2] > size - 2 or box[3] > size - 2:
                continue
            pad = box + np.array([-3, -3, 3, 3])
            if any(pad[0] < o[2] and o[0] < pad[2] and pad[1] < o[3] and o[1] < pad[3]
                   for o in boxes):
                continue
            if ((seg[:, 0] > pad[0]) & (seg[:, 0] < pad[2]) & (seg[:, 1] > pad[1]) &
                    (seg[:, 1] < pad[3])).any():
                continue
            break
        else:
            p = first
        boxes.append(np.array([p[0] - ex, p[1] - ey, p[0] + ex, p[1] + ey]))
        out[i] = (float(p[0]), float(p[1]), ang, text)
    return out


def _xml(text):
    return str(text).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def plan_png(layout, title=""):
    """The floor plan as PNG bytes (the same drawing as :func:`plan_svg`).

    Parameters
    ----------
    layout : dict
        A layout, as for :func:`plan_svg`.
    title : str, optional
        A caption under the plan.

    Returns
    -------
    bytes
        A colour PNG of 920 rows × 800 columns.
    """
    import cv2

    poly, px, k, span = _plan_geometry(layout)
    size = PLAN_SIZE
    ushort = "m" if layout["metric"] else "h"
    img = np.full((size + 120, size, 3), 255, np.uint8)
    pts = np.array([px(p) for p in poly], np.float64)
    cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)], (230, 239, 243), cv2.LINE_AA,
                 shift=4)
    cv2.polylines(img, [np.round(pts * 16).astype(np.int32)], True, (34, 34, 34), 6,
                  cv2.LINE_AA, shift=4)
    for a, b in _dashed_walls(layout, px):
        a, b = np.asarray(a), np.asarray(b)
        cv2.line(img, tuple(np.round(a * 16).astype(int)), tuple(np.round(b * 16).astype(int)),
                 (255, 255, 255), 8, cv2.LINE_AA, shift=4)
        length = float(np.linalg.norm(b - a))
        for t0 in np.arange(0.0, length, 2 * DASH):
            p0, p1 = a + (b - a) * t0 / length, a + (b - a) * min(t0 + DASH, length) / length
            cv2.line(img, tuple(np.round(p0 * 16).astype(int)),
                     tuple(np.round(p1 * 16).astype(int)), (34, 34, 34), 6, cv2.LINE_AA,
                     shift=4)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cu, cv = px(np.zeros(2))

    def text_size(text):
        (tw, th), base = cv2.getTextSize(text, font, 0.5, 1)
        return tw, th + base

    for u, v, _, text in _wall_labels(layout, ushort, px, text_size, rotate=False,
                                      keep_out=[(cu - 10, cv - 24, cu + 70, cv + 10)]):
        (tw, th), base = cv2.getTextSize(text, font, 0.5, 1)
        cv2.putText(img, text, (int(round(u - tw / 2)), int(round(v + (th - base) / 2))),
                    font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    red = (43, 57, 192)
    cv2.circle(img, (int(cu), int(cv)), 7, red, -1, cv2.LINE_AA)
    cv2.putText(img, "camera", (int(cu) + 12, int(cv) - 10), font, 0.4, red, 1, cv2.LINE_AA)
    cv2.fillPoly(img, [np.array([[60, 30], [70, 60], [60, 54], [50, 60]], np.int32)],
                 (34, 34, 34), cv2.LINE_AA)
    cv2.putText(img, "N", (54, 80), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    step = _nice_step(span)
    bar = int(round(step * k))
    y0 = size + 20
    cv2.rectangle(img, (40, y0), (40 + bar, y0 + 8), (34, 34, 34), -1)
    # as the SVG's: "0" under the bar's start, its length centred under its end
    cv2.putText(img, "0", (36, y0 + 28), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    label = f"{step:g} {ushort}"
    (tw, _), _ = cv2.getTextSize(label, font, 0.45, 1)
    cv2.putText(img, label, (40 + bar - tw // 2, y0 + 28), font, 0.45, (0, 0, 0), 1,
                cv2.LINE_AA)
    legend, notes = plan_legend(layout)
    for text, y, scale, colour in ((title, y0 + 10, 0.5, (0, 0, 0)),
                                   (legend, y0 + 58, 0.45, (0, 0, 0)),
                                   (notes, y0 + 82, 0.4, (102, 102, 102))):
        _put_text_right(img, text, size - 30, y, font, scale, colour)
    ok, buf = cv2.imencode(".png", img)
    return buf.tobytes()


def _put_text_right(img, text, right, y, font, scale, colour):
    """``cv2.putText`` of ``text`` ending at column ``right``, its "²" drawn as a raised
    small 2 (OpenCV's Hershey fonts have no such glyph)."""
    import cv2

    parts = []  # (text, scale, rise)
    for i, chunk in enumerate(text.split("²")):
        if i:
            parts.append(("2", scale * 0.7, int(round(8 * scale / 0.5))))
        if chunk:
            parts.append((chunk, scale, 0))
    widths = [cv2.getTextSize(t, font, s, 1)[0][0] for t, s, _ in parts]
    x = right - sum(widths)
    for (t, s, rise), tw in zip(parts, widths):
        cv2.putText(img, t, (x, y - rise), font, s, colour, 1, cv2.LINE_AA)
        x += tw


# -- the shell mesh --------------------------------------------------------------------

def shell_mesh(layout, rgb=None):
    """The closed room: the floor and the ceiling (the polygon triangulated by ear
    clipping, :func:`popup_cli.polygon.triangulate`) and one quad per wall, sharing
    their corner vertices (watertight), faces towards the inside, coloured from
    the panorama by each vertex's direction. (No fan from the camera's foot and
    head points: a vertex in the camera's own plane is interpolated badly by some
    renderers, and a fan covers only star-shaped rooms.)

    Parameters
    ----------
    layout : dict
        A layout (:func:`room_layout` or :func:`layout_bundle`): its ``polygon``
        (N corners [x, z]), ``floor_y`` and ``ceiling_y`` are used.
    rgb : (H, W, 3) uint8 or None, optional
        The panorama in the layout's frame, sampled along each vertex's direction;
        None: grey.

    Returns
    -------
    popup_cli.mesh.Mesh
        In the layout's units and frame: ``vertices`` (2N, 3) float32 (the
        corners at floor, then at ceiling height), ``faces`` (4N − 4, 3) int32
        facing the camera, ``colors`` (2N, 3) uint8, ``labels`` all 0, ``info``
        with ``kind`` ``"shell"``. For a photo texture on these large faces see
        :func:`popup_cli.atlas.textured_shell`.

    Examples
    --------
    >>> import trimesh
    >>> from popup_cli.analytic import analytic_room
    >>> m = shell_mesh(layout_bundle(analytic_room(64, seed=0)))
    >>> trimesh.Trimesh(m.vertices, m.faces, process=False).is_watertight
    True
    """
    from popup_cli.mesh import Mesh

    poly = np.asarray(layout["polygon"], np.float64)
    n = len(poly)
    fy, cy = layout["floor_y"], layout["ceiling_y"]
    lower = np.c_[poly[:, 0], np.full(n, fy), poly[:, 1]]
    upper = np.c_[poly[:, 0], np.full(n, cy), poly[:, 1]]
    verts = np.vstack([lower, upper])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        # walls: (lower i, lower j, upper j), (lower i, upper j, upper i)
        faces += [[i, j, n + j], [i, n + j, n + i]]
    tris = triangulate(poly)
    faces = np.vstack([np.array(faces, np.int64), tris, n + tris])
    faces = _face_inwards(verts, faces)
    if rgb is not None:
        from popup_cli.sphere import ray2lonlat, sample_equirect
        lon, lat = ray2lonlat(verts / np.linalg.norm(verts, axis=1, keepdims=True))
        colors = np.clip(sample_equirect(rgb, lon, lat) + 0.5, 0, 255).astype(np.uint8)
    else:
        colors = np.full((len(verts), 3), 200, np.uint8)
    labels = np.zeros(len(verts), np.int32)
    return Mesh(verts.astype(np.float32), faces.astype(np.int32), colors, labels,
                {"kind": "shell", "n_vertices": int(len(verts)), "n_faces": int(len(faces)),
                 "level": None})


def _face_inwards(verts, faces):
    """Orient every triangle so its normal points to the camera (the origin)."""
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    nrm = np.cross(b - a, c - a)
    centre = (a + b + c) / 3
    flip = np.einsum("ij,ij->i", nrm, -centre) < 0
    faces = faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return faces


def polygon_iou(p1, p2, res=2048):
    """2D IoU of two polygons (x, z), rasterised on a res×res grid over both."""
    import cv2

    p1, p2 = np.asarray(p1, float), np.asarray(p2, float)
    lo = np.minimum(p1.min(0), p2.min(0))
    hi = np.maximum(p1.max(0), p2.max(0))
    k = (res - 4) / float(max(hi - lo))
    masks = []
    for p in (p1, p2):
        m = np.zeros((res, res), np.uint8)
        cv2.fillPoly(m, [np.round(((p - lo) * k + 2) * 16).astype(np.int32)], 1, shift=4)
        masks.append(m.astype(bool))
    inter = (masks[0] & masks[1]).sum()
    return float(inter / max((masks[0] | masks[1]).sum(), 1))
