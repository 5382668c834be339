"""A contact sheet of a scene bundle: how a user judges a result in a second.

Panels (each an equirectangular 2:1 image, or a render of the same size):

    rgb (1)        | depth (colour map, scale bar in metres) | normals
    boundary map   | plane segments over the rgb             | popped-up depth
    mesh, inside   | mesh from above (cut at camera height)  | mesh by plane, from above
                     (2)

    (1) with the network's room boundary (``meta["layout_boundary"]``) and the room
        layout (``meta["layout"]``) drawn on it: where the walls meet the floor and the
        ceiling, and the corners the camera sees
    (2) with the room layout's walls drawn over it

Renders use Open3D's ray casting (no GPU, no display). Panels whose map the
bundle lacks say so. ``photo=False`` leaves the photograph out (grey instead of
the RGB in every panel and mesh) for sheets that must not carry the picture.
"""

from __future__ import annotations

import numpy as np

__all__ = ["preview_sheet", "preview_png"]

PANEL_W = 512
#: The renders' mesh is this many icosphere levels below popup mesh's default: building
#: the ray-casting scene of a level-7 mesh (256x512) was half of the preview's time.
RENDER_LEVEL_DROP = 1
TITLE_H = 26
BG = (30, 30, 30)


def _cv2():
    import cv2
    return cv2


def _text(img, text, org, scale=0.5, color=(255, 255, 255)):
    cv2 = _cv2()
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)


def _fit(img, h, w, nearest=False):
    cv2 = _cv2()
    if img.shape[:2] == (h, w):
        return np.ascontiguousarray(img)
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_AREA if img.shape[1] > w \
        else cv2.INTER_LINEAR
    return cv2.resize(img, (w, h), interpolation=interp)


def _colorize(x, lo, hi, cmap="turbo", invalid=None):
    cv2 = _cv2()
    t = np.clip((np.nan_to_num(x, nan=lo) - lo) / max(hi - lo, 1e-12), 0, 1)
    code = {"turbo": cv2.COLORMAP_TURBO, "magma": cv2.COLORMAP_MAGMA}[cmap]
    img = cv2.applyColorMap((t * 255).astype(np.uint8), code)[..., ::-1].copy()
    if invalid is not None:
        img[invalid] = 0
    return img


def _nice_max(v):
    """A round number ≥ v for the end of a scale bar (1, 2, 2.5, 5 × 10^k)."""
    if not v > 0:
        return 1.0
    k = 10 ** np.floor(np.log10(v))
    for m in (1, 2, 2.5, 5, 10):
        if m * k >= v * 0.999:
            return float(m * k)
    return float(10 * k)


def _scale_bar(img, hi, cmap="turbo", unit="m"):
    """Draw a colour bar 0..hi with labelled ticks along the panel's bottom."""
    h, w = img.shape[:2]
    x0, x1, y0 = 40, w - 40, h - 34
    if x1 - x0 < 40 or y0 < 8:
        return  # a panel too small for a bar (--width under ~130)
    ramp = np.linspace(0, hi, x1 - x0)[None, :].repeat(10, 0)
    box = (slice(y0 - 4, h - 2), slice(x0 - 30, x1 + 30))
    img[box] = (img[box] * 0.3).astype(np.uint8)
    img[y0:y0 + 10, x0:x1] = _colorize(ramp, 0, hi, cmap)
    ticks = np.linspace(0, hi, 5)
    for t in ticks:
        x = int(round(x0 + (x1 - x0 - 1) * t / hi))
        img[y0 + 10:y0 + 14, max(x - 1, 0):x + 1] = 255
        label = f"{t:g}" + (f" {unit}" if t == ticks[-1] else "")
        fs = max(0.3, min(0.4, 0.4 * w / PANEL_W))
        tw = int(17 * fs * len(label))
        _text(img, label, (min(max(x - tw // 2, 2), w - tw - 2), h - 6), fs)


def _label(img, text):
    """The panel with its caption, the text sized to the panel's width."""
    img = img.copy()
    scale = max(0.3, min(0.5, 0.5 * img.shape[1] / PANEL_W))
    _text(img, text, (5, int(8 + 20 * scale)), scale)
    return img


def _placeholder(h, w, text):
    img = np.full((h, w, 3), BG, np.uint8)
    _text(img, text, (w // 2 - 4 * len(text), h // 2), 0.5, (200, 200, 200))
    return img


def _segments(base, labels):
    from popup_cli.mesh import plane_palette
    cv2 = _cv2()
    k = int(labels.max()) if labels.size else 0
    col = plane_palette(k)[labels]
    img = (0.45 * base + 0.55 * col).astype(np.uint8)
    edge = np.zeros(labels.shape, bool)
    edge[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    edge[1:, :] |= labels[1:, :] != labels[:-1, :]
    edge = cv2.dilate(edge.astype(np.uint8), np.ones((2, 2), np.uint8)) > 0
    img[edge] = 0
    return img


def _shell_lines(img, shell):
    """A copy of ``img`` with the network's per-column floor (red) and ceiling (green)
    boundaries drawn on it."""
    from popup_cli.predict import resample_columns
    from popup_cli.sphere import lonlat2pixel
    h, w = img.shape[:2]
    out = img.copy()
    lat = np.asarray([shell["floor_lat"]] + ([shell["ceiling_lat"]] if shell["ceiling_lat"]
                                             else []), float)
    lat = resample_columns(lat, w)
    for row, colour in zip(lat, ((230, 40, 40), (40, 220, 40))):
        _draw_rows(out, lonlat2pixel(0.0, row, h, w)[0], colour)
    return out


def _draw_rows(img, rows, colour, max_jump=None):
    """Draw on ``img`` (in place) the line through one row per column (``rows``, (W,)
    float, NaN or inf where none), not across the ±180° seam, nor where consecutive
    columns' rows differ by more than ``max_jump`` pixels (an occluding corner)."""
    cv2 = _cv2()
    x = np.arange(len(rows))
    ok = np.isfinite(rows)
    pts = np.stack([x[ok], rows[ok]], 1).round().astype(np.int32)
    cut = np.diff(pts[:, 0]) != 1
    if max_jump is not None:
        cut |= np.abs(np.diff(pts[:, 1])) > max_jump
    for part in np.split(pts, np.flatnonzero(cut) + 1):
        if len(part) > 1:
            cv2.polylines(img, [part.reshape(-1, 1, 2)], False, colour, 1, cv2.LINE_8)


LAYOUT_COLOUR = (255, 200, 40)  # the room layout drawn over the photo and the view from above
LAYOUT_DASH = 6  # columns: the dashes of a wall the photo's lines do not confirm


def _layout_lines(img, layout):
    """A copy of ``img`` (an equirectangular panel) with the room layout drawn on it in
    LAYOUT_COLOUR, as the camera sees the shell: where each wall meets the floor and the
    ceiling (dashed for a wall the photo's edges do not confirm,
    :func:`~popup_cli.layout.unconfirmed_walls`, as on the plan), and the vertical edge at
    each corner
    the camera sees (a corner hidden behind a nearer wall is not drawn). Checked with
    :func:`check_layout` first."""
    from popup_cli.layout import _column_lon, _reach, check_layout, unconfirmed_walls
    from popup_cli.polygon import ray_distance
    from popup_cli.sphere import lonlat2pixel
    check_layout(layout)
    cv2 = _cv2()
    h, w = img.shape[:2]
    out = img.copy()
    poly = np.asarray(layout["polygon"], float)  # the ratios below need no unit scale
    fy, cy = -float(layout["floor_y"]), float(layout["ceiling_y"])
    reach = _reach(poly, w)
    doubt = np.array(unconfirmed_walls(layout)[:len(poly)] + [False] * (len(poly) -
                                                                      len(layout["walls"])))
    if doubt.any():  # each column's wall: the one its ray's point on the shell lies on
        lon = _column_lon(w)
        hit = reach[:, None] * np.stack([np.sin(lon), -np.cos(lon)], 1)
        a, b = poly, np.roll(poly, -1, axis=0)
        t = np.clip(np.einsum("cwk,wk->cw", hit[:, None] - a[None], b - a) /
                    np.maximum(((b - a) ** 2).sum(1), 1e-12), 0, 1)
        off = np.linalg.norm(hit[:, None] - (a[None] + t[..., None] * (b - a)[None]), axis=2)
        col_doubt = doubt[np.argmin(off, axis=1)]
    else:
        col_doubt = np.zeros(w, bool)
    gap = col_doubt & (np.arange(w) // LAYOUT_DASH % 2 == 1)
    for height in (-fy, cy):
        rows = lonlat2pixel(0.0, np.arctan2(height, reach), h, w)[0]
        _draw_rows(out, np.where(gap, np.nan, rows), LAYOUT_COLOUR, max_jump=2)
    dist = np.hypot(poly[:, 0], poly[:, 1])
    u = poly / np.maximum(dist, 1e-12)[:, None]
    seen = ray_distance(poly, u, margin=-1e-6) >= dist * (1 - 1e-6)
    for (cx, cz), r in zip(poly[seen], dist[seen]):
        j = int(round(float(lonlat2pixel(np.arctan2(cx, -cz), 0.0, h, w)[1])))
        top, bottom = (int(round(float(lonlat2pixel(0.0, np.arctan2(y, r), h, w)[0])))
                       for y in (cy, -fy))
        cv2.line(out, (j, top), (j, bottom), LAYOUT_COLOUR, 1, cv2.LINE_8)
    return out


def _renders(mesh, w, h, threads=0, layout=None):
    """Three (h, w, 3) renders of the popped-up mesh: inside, plan view, dollhouse;
    ``layout`` (a bundle's ``meta["layout"]``): its walls drawn over the plan view, at
    the cut (eye level), where the mesh's walls are cut."""
    from popup_cli.mesh import Mesh, plane_palette
    from popup_cli.render import raycast_scene, render_mesh

    if len(mesh.faces) == 0:
        return [_placeholder(h, w, "empty mesh")] * 3
    used = np.zeros(len(mesh.vertices), bool)  # a mask: np.unique would sort 10^6 indices
    used[mesh.faces.ravel()] = True
    v = mesh.vertices[used]
    radius = float(np.percentile(np.hypot(v[:, 0], v[:, 2]), 95)) or 1.0
    floor = float(np.percentile(v[:, 1], 2))
    # inside: step back from the camera towards the wall behind it (+z), so that
    # the geometry (and its occlusion holes) shows, not just the panorama again
    behind = v[(v[:, 2] > 0) & (np.abs(v[:, 0]) < 0.3 * v[:, 2]) & (np.abs(v[:, 1]) < 0.5)]
    back = 0.5 * float(np.median(behind[:, 2])) if len(behind) else 0.0
    scene = raycast_scene(mesh, threads=threads)
    inside = render_mesh(mesh, (0, 0, back), (0, -0.3, back - 1), width=w, height=h,
                         fov_deg=100, background=BG, scene=scene, threads=threads)
    # the views from above see the room cut open at eye level (y = 0): the same
    # scene, each ray starting at the section (one scene for all three views)
    top_eye, top_at = (0, 2.2 * radius, 1e-3), (0, floor, 0)
    top_cam = {"width": w, "height": h, "fov_deg": 90}  # the render's, and the overlay's
    top = render_mesh(mesh, top_eye, top_at, **top_cam, background=BG, scene=scene,
                      threads=threads, below=0.0)
    top_label = "from above, cut at eye level"
    if layout:
        from popup_cli.layout import check_layout, unit_scale
        from popup_cli.render import project_points
        check_layout(layout)
        cv2 = _cv2()
        poly = np.asarray(layout["polygon"], float) / unit_scale(layout)
        px = project_points(np.c_[poly[:, 0], np.zeros(len(poly)), poly[:, 1]], top_eye,
                            top_at, **top_cam)
        if np.isfinite(px).all():
            top = top.copy()
            cv2.polylines(top, [np.round(px - 0.5).astype(np.int32).reshape(-1, 1, 2)], True,
                          LAYOUT_COLOUR, 1, cv2.LINE_AA)
            top_label += "; room layout"
    k = int(mesh.labels.max()) if len(mesh.labels) else 0
    by_plane = Mesh(mesh.vertices, mesh.faces, plane_palette(k)[mesh.labels], mesh.labels)
    eye = np.array([0.9, 1.3, 1.5]) * radius
    doll = render_mesh(by_plane, eye, (0, floor * 0.6, 0), width=w, height=h, fov_deg=70,
                       background=BG, scene=scene, threads=threads, below=0.0)
    return [_label(inside, "mesh, inside (looking -z)"),
            _label(top, top_label),
            _label(doll, "planes, dollhouse view")]


def _title(width, bundle):
    meta = bundle.meta
    parts = [str(meta.get("source") or "bundle")]
    if "model" in meta:
        parts.append(f"model {meta['model'].get('name', '?')}")
    h, w = bundle.shape
    parts.append(f"{h}x{w}")
    if "planes" in bundle:
        parts.append(f"{len(bundle['planes'])} planes")
    scale = meta.get("scale")
    parts.append(f"metric: camera {scale['camera_height_m']} m above floor" if scale
                 else "scale: as predicted")
    img = np.full((TITLE_H, width, 3), (15, 15, 15), np.uint8)
    _text(img, "  |  ".join(parts), (8, 18), max(0.35, min(0.5, 0.5 * width / (3 * PANEL_W))))
    return img


def preview_sheet(bundle, *, width=PANEL_W, photo=True, mesh=None, threads=0):
    """(H, W, 3) uint8 contact sheet of a :class:`popup_cli.bundle.Bundle`.

    width : width of each of the 3 × 3 panels in pixels (height width / 2).
    photo : False replaces the photograph by grey everywhere it would appear.
    mesh : the :class:`popup_cli.mesh.Mesh` to render (coloured by rgb); None (the
        default): the bundle's, built here one icosphere level below ``popup mesh``'s
        default (:data:`RENDER_LEVEL_DROP`): a quarter of the faces, the same picture at
        the panels' size (a mean difference of about one grey level), half the cost.
    threads : ray-casting threads for the renders (0 = all cores).
    """
    w, h = int(width), int(width) // 2
    bh, bw = bundle.shape
    rgb = bundle.get("rgb")
    if rgb is not None and not photo:
        rgb = None
    base = _fit(rgb, h, w) if rgb is not None else np.full((h, w, 3), 96, np.uint8)
    depth = bundle.get("depth")
    pd = bundle.get("plane_depth")
    # one depth range for both depth panels, so they compare at a glance
    ref = pd if pd is not None else depth
    known = np.isfinite(ref) & (ref > 0) if ref is not None else None
    hi = _nice_max(float(np.percentile(ref[known], 99))) if known is not None and known.any() \
        else 1.0

    def depth_panel(d, name):
        if d is None:
            return _placeholder(h, w, f"no {name}")
        bad = ~(np.isfinite(d) & (d > 0))
        img = _fit(_colorize(d, 0, hi, invalid=bad), h, w)
        img = _label(img, name)
        _scale_bar(img, hi)
        return img

    first = base
    from popup_cli.predict import layout_boundary
    shell = layout_boundary(bundle.meta)
    if shell:  # the network's room shell per column: where the walls meet floor, ceiling
        first = _shell_lines(base, shell)
    layout = bundle.meta.get("layout")
    if layout:  # the room layout as the camera sees it, over the network's
        first = _layout_lines(first, layout)
    panels = [_label(first, ("rgb" if rgb is not None else "rgb (left out)")
                     + ((", boundary (network)" if layout else ", room boundary (network)")
                        if shell else "")
                     + (", layout" if layout else "")),
              depth_panel(depth, "depth")]
    n = bundle.get("normals")
    panels.append(_label(_fit(((n * 0.5 + 0.5) * 255).clip(0, 255).astype(np.uint8), h, w),
                         "normals (xyz -> rgb)") if n is not None
                  else _placeholder(h, w, "no normals"))
    b = bundle.get("boundary")
    if b is not None:
        top = float(np.percentile(b, 99.5)) or 1.0
        panels.append(_label(_fit(_colorize(b, 0, top, "magma"), h, w), "boundary map"))
    else:
        panels.append(_placeholder(h, w, "no boundary map"))
    lab = bundle.get("labels")
    if lab is not None:
        k = len(np.unique(lab[lab > 0]))
        panels.append(_label(_segments(base, _fit(lab.astype(np.int32), h, w, nearest=True)),
                             f"plane segments ({k})"))
    else:
        panels.append(_placeholder(h, w, "no segments (run popup segment)"))
    panels.append(depth_panel(pd, "popped-up depth") if pd is not None
                  else _placeholder(h, w, "no popped-up depth (run popup fit)"))
    if mesh is None and (pd is not None or depth is not None):
        from popup_cli.icosphere import level_for_width
        from popup_cli.mesh import mesh_bundle
        mesh = mesh_bundle(bundle, record=False,
                           level=max(1, level_for_width(bw) - RENDER_LEVEL_DROP))
    if mesh is not None:
        if not photo:
            from popup_cli.mesh import Mesh
            mesh = Mesh(mesh.vertices, mesh.faces, np.full_like(mesh.colors, 160), mesh.labels)
        panels += _renders(mesh, w, h, threads, layout=bundle.meta.get("layout"))
    else:
        panels += [_placeholder(h, w, "no depth to mesh")] * 3
    grid = np.vstack([np.hstack(panels[i:i + 3]) for i in (0, 3, 6)])
    return np.vstack([_title(grid.shape[1], bundle), grid])


def preview_png(bundle, **kw):
    """The contact sheet as PNG bytes (zlib level 1: 20-25 ms less per sheet than
    OpenCV's default 3 for about 6 % more bytes, a tenth of `popup run`'s time per
    panorama's worth of PNG)."""
    cv2 = _cv2()
    ok, buf = cv2.imencode(".png", preview_sheet(bundle, **kw)[..., ::-1],
                           [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:  # pragma: no cover - cv2 encodes any uint8 image
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()
