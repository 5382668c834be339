"""The paper's plane-aware loss (§3, eqs. 1–6) and the OmniDepth baseline.

    L_total = Σ_s α_s L_z + β_s L_n + γ_s L_C + ζ_s L_D,  s ∈ {½, full}
    α = (0.3, 0.6), β = (0.1, 0.4), γ = (0, 0.3), ζ = (0.3, 0.6), η = 0.1

with B the BerHu loss (T = 20 % of the batch's largest error), P(x) = x·e^(−‖c*‖)
the plane-aware weight (c* the GT principal curvature norm = ``boundary``), and
every mean over the pixels with known depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.nn import functional as F

ALPHA, BETA, GAMMA, ZETA, ETA = (0.3, 0.6), (0.1, 0.4), (0.0, 0.3), (0.3, 0.6), 0.1


@dataclass
class LossConfig:
    """Switches for the paper's ablations and the baseline.

    kind : ``"plane_aware"`` (the paper's) or ``"baseline"`` (OmniDepth: L2 on
        depth + L2 on its gradient, two scales).
    berhu : False uses L2 in place of BerHu (ablation).
    curvature_weight : False drops P(x) (ablation "no curvature penalty").
    plane_loss : False drops L_D (ablation "no plane loss").
    boundary_loss : False drops L_C.
    """

    kind: str = "plane_aware"
    berhu: bool = True
    curvature_weight: bool = True
    plane_loss: bool = True
    boundary_loss: bool = True
    smooth_weight: tuple = (0.1, 0.1)
    # the per-column room-shell output (a network with a layout head): L1 on the
    # boundaries' latitudes in radians, where the target is known
    layout_weight: float = 1.0
    # "local": the network's normals are in each pixel's own frame (DESIGN §4), so
    # the targets and the rays of L_D are turned into that frame too
    normals_frame: str = "camera"


def berhu(x, mask):
    """Reverse Huber of x: |x| up to T, (x² + T²)/(2T) above; T = 0.2·max|x| over mask."""
    a = x.abs()
    t = (0.2 * a[mask].max()).detach().clamp_min(1e-6) if mask.any() else a.new_tensor(1.0)
    return torch.where(a <= t, a, (a * a + t * t) / (2 * t))


def plane_weight(x, c_star):
    """P(x) = x·exp(−‖c*‖)."""
    return x * torch.exp(-c_star)


def masked_mean(x, mask):
    return (x * mask).sum() / mask.sum().clamp_min(1)


def downsample(gt, valid):
    """½-scale targets: masked 2×2 means (normals renormalised)."""
    m = valid.float()
    pool = lambda t: F.avg_pool2d(t * m, 2) / F.avg_pool2d(m, 2).clamp_min(1e-6)  # noqa: E731
    out = {k: pool(gt[k]) for k in ("depth", "normals", "boundary")}
    out["normals"] = F.normalize(out["normals"], dim=1)
    return out, F.avg_pool2d(m, 2) > 0.99


def scale_terms(pred, gt, valid, rays, cfg):
    """(L_z, L_n, L_C, L_D) at one scale. pred/gt: depth (N,1,H,W), normals
    (N,3,H,W), boundary (N,1,H,W); valid (N,1,H,W) bool; rays (1,3,H,W)."""
    c_star = gt["boundary"]
    weight = (lambda x: plane_weight(x, c_star)) if cfg.curvature_weight else (lambda x: x)
    err = (lambda x: berhu(x, valid)) if cfg.berhu else (lambda x: x * x)
    n = F.normalize(pred["normals"], dim=1)
    l_z = masked_mean(weight(err(pred["depth"] - gt["depth"])), valid)
    l_n = masked_mean(weight(-(n * gt["normals"]).sum(1, keepdim=True)), valid)
    c = pred["boundary"]
    l_c = masked_mean(weight(err(c - c_star) + ETA * c.abs()), valid)
    d_pred = (n * pred["depth"] * rays).sum(1, keepdim=True)
    d_gt = (gt["normals"] * gt["depth"] * rays).sum(1, keepdim=True)
    l_d = masked_mean(weight(err(d_pred - d_gt)), valid)
    return l_z, l_n, l_c, l_d


def rays_like(depth, frame="camera"):
    """Unit rays (1, 3, H, W) for an (N, 1, H, W) map (DESIGN §1), in the camera
    frame or each pixel's local frame (there (0, sin lat, −cos lat))."""
    from popup_cli.sphere import equirect_lonlat, equirect_rays, normals_to_local
    h, w = depth.shape[-2:]
    rays = equirect_rays(h, w)
    if frame == "local":
        rays = normals_to_local(rays, equirect_lonlat(h, w)[0])
    return torch.from_numpy(rays.transpose(2, 0, 1).astype("float32").copy())[None].to(depth)


def total_loss(out, gt, cfg=LossConfig()):
    """The training loss and its terms (floats, for logging).

    out : the network's dict; gt : dict depth (N,1,H,W), normals (N,3,H,W),
    boundary (N,1,H,W) at full scale; depth 0 = unknown; optionally layout (N,2,W),
    latitudes in radians, NaN = unknown (used when the network has a layout head).
    """
    valid = gt["depth"] > 0
    gt_half, valid_half = downsample(gt, valid)
    scales = [({"depth": out["depth_half"], "normals": out["normals_half"],
                "boundary": out["boundary_half"]}, gt_half, valid_half),
              ({"depth": out["depth"], "normals": out["normals"], "boundary": out["boundary"]},
               gt, valid)]
    total = out["depth"].new_zeros(())
    logs = {}
    for s, (p, g, v) in enumerate(scales):
        if cfg.kind == "baseline":
            l2 = masked_mean((p["depth"] - g["depth"]) ** 2, v)
            dz_x = p["depth"] - torch.roll(p["depth"], 1, dims=-1)
            dz_y = p["depth"][..., 1:, :] - p["depth"][..., :-1, :]
            smooth = (dz_x ** 2).mean() + (dz_y ** 2).mean()
            total = total + ALPHA[s] * l2 + cfg.smooth_weight[s] * smooth
            logs[f"l2_{s}"], logs[f"smooth_{s}"] = l2.item(), smooth.item()
            continue
        l_z, l_n, l_c, l_d = scale_terms(p, g, v, rays_like(p["depth"], cfg.normals_frame),
                                         cfg)
        total = total + ALPHA[s] * l_z + BETA[s] * l_n
        if cfg.boundary_loss:
            total = total + GAMMA[s] * l_c
        if cfg.plane_loss:
            total = total + ZETA[s] * l_d
        logs.update({f"z_{s}": l_z.item(), f"n_{s}": l_n.item(), f"c_{s}": l_c.item(),
                     f"d_{s}": l_d.item()})
    if "layout" in out and "layout" in gt:
        known = torch.isfinite(gt["layout"])
        l_lay = masked_mean((out["layout"] - torch.nan_to_num(gt["layout"])).abs(), known)
        total = total + cfg.layout_weight * l_lay
        logs["layout"] = l_lay.item()
    logs["total"] = total.item()
    return total, logs
