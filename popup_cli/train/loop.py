"""The training run: Adam (lr 2e-4 halved every 3 epochs by default), seeded
shuffles and augmentation, a held-out split scored with popup eval's metrics
every epoch, atomic checkpoints every few minutes and at each epoch's end, and
``resume`` from the last checkpoint — mid-epoch included, with the same batches
it would have seen."""

from __future__ import annotations

import io
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from popup_cli.errors import InputError

__all__ = ["TrainConfig", "train", "load_checkpoint", "evaluate_split"]


@dataclass
class TrainConfig:
    """Everything a run depends on (stored in every checkpoint)."""

    data: str
    out: str
    size: tuple = (128, 256)
    width: float = 0.25
    channels: str = "latlon"
    epochs: int = 12
    batch: int = 8
    lr: float = 2e-4
    lr_step: int = 3
    val_count: int = 200
    seed: int = 0
    loss: dict = field(default_factory=dict)
    checkpoint_minutes: float = 5.0
    max_steps: int = 0  # stop after this many steps in total (0: no limit)
    init: str = ""  # a checkpoint whose weights start the run (fine-tuning); "" = random
    layout: bool = False  # the network's per-column room-shell output (DESIGN §4)
    layout_rooms: str = ""  # layout targets only from these popup synth --rooms kinds


def _torch():
    from popup_cli.train import require_torch
    return require_torch()


def _atomic_save(obj, path):
    torch = _torch()
    from popup_cli.fileio import atomic_write
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write(path, buf.getvalue())


def slim_checkpoint(path, out):
    """Write ``path``'s checkpoint without its optimizer and scheduler state (a
    third of the size: what a finished stage of a recipe needs to be resumed as
    done or to start another from). Refused for a run stopped mid-epoch."""
    state = load_checkpoint(path)
    if state["batch"]:
        raise InputError(f"{path}: stopped mid-epoch (batch {state['batch']}): keep its "
                         f"optimizer state to resume it")
    _atomic_save(_weights_only(state), out)


def _weights_only(state):
    """A checkpoint dict without its optimizer and scheduler state."""
    return {k: v for k, v in state.items() if k not in ("optimizer", "scheduler")}


def interpolate_checkpoints(a, b, alpha, out):
    """Write the weights (1 − alpha)·A + alpha·B with B's config and history: a
    fine-tuned network B pulled back towards the network A it started from
    (WiSE-FT, Wortsman et al. 2022: the interpolation keeps much of the fine-tune's
    gain in its own domain and more of A's robustness elsewhere). Both must be the
    same network (every weight of one shape); integer buffers come from B."""
    if not 0.0 <= alpha <= 1.0:
        raise InputError(f"alpha must be in [0, 1], got {alpha}")
    sa, sb = load_checkpoint(a), load_checkpoint(b)
    ma, mb = sa["model"], sb["model"]
    if set(ma) != set(mb) or any(ma[k].shape != mb[k].shape for k in mb):
        raise InputError(f"{a} and {b} are not the same network")
    mixed = {k: ((1.0 - alpha) * ma[k].double() + alpha * mb[k].double()).to(mb[k].dtype)
             if mb[k].is_floating_point() else mb[k].clone() for k in mb}
    state = _weights_only(sb)
    state["model"] = mixed
    state["interpolated"] = {"a": str(a), "b": str(b), "alpha": float(alpha)}
    _atomic_save(state, out)


def load_checkpoint(path):
    """A checkpoint dict (``model``, ``config``, ...) from ``path``."""
    torch = _torch()
    try:
        # weights_only: tensors, containers and plain values only -- a pickle that
        # names any other callable is refused before anything from it runs.
        import warnings
        with warnings.catch_warnings():  # torch's own remarks on the pickle protocol
            warnings.simplefilter("ignore")
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a bad file
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if "weights_only" in str(exc) or "Unsupported global" in str(exc):
            reason = "it holds objects other than tensors and plain values, refused unread"
        raise InputError(f"{path}: not a readable popup checkpoint ({reason[:200]})") from None
    if not isinstance(state, dict) or state.get("format") != "popup-checkpoint-v1":
        raise InputError(f"{path}: not a popup checkpoint (no 'format': 'popup-checkpoint-v1')")
    missing = [k for k in ("model", "config") if k not in state]
    if missing:
        raise InputError(f"{path}: popup checkpoint lacks {', '.join(missing)}")
    return state


def _targets(batch, device, normals_frame="camera"):
    torch = _torch()
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a)).to(device)  # noqa: E731
    normals = batch["normals"]
    if normals_frame == "local":  # each pixel's own frame (DESIGN §4)
        from popup_cli.sphere import equirect_lonlat, normals_to_local
        normals = normals_to_local(normals, equirect_lonlat(*normals.shape[1:3])[0])
    out = {"depth": t(batch["depth"][:, None]),
           "normals": t(np.asarray(normals, np.float32).transpose(0, 3, 1, 2)),
           "boundary": t(batch["boundary"][:, None])}
    if "layout" in batch:
        out["layout"] = t(np.asarray(batch["layout"], np.float32))
    return out


def evaluate_split(net, data, channels, device, batch=8, normals_frame="camera"):
    """Depth (median-scaled) and normal figures of ``net`` on held-out arrays
    (normals compared in the camera frame whatever frame the network uses)."""
    torch = _torch()
    from popup_cli import metrics as M
    from popup_cli.train.data import input_tensor

    net.eval()
    sums, angles, lay_err = M.DepthSums(), [], []
    gts = list(data["depth"])
    t_depth = M.max_depth_rule(gts)
    with torch.no_grad():
        for i in range(0, len(gts), batch):
            x = torch.from_numpy(input_tensor(data["rgb"][i:i + batch], channels)).to(device)
            out = net(x)
            pd = out["depth"][:, 0].cpu().numpy()
            if "layout" in out and "layout" in data:
                lay_err.append(np.abs(out["layout"].cpu().numpy()
                                      - data["layout"][i:i + batch]))
            pn = torch.nn.functional.normalize(out["normals"], dim=1).cpu().numpy()
            if normals_frame == "local":
                from popup_cli.sphere import equirect_lonlat, normals_from_local
                lon = equirect_lonlat(*pn.shape[2:])[0]
                pn = normals_from_local(pn.transpose(0, 2, 3, 1), lon).transpose(0, 3, 1, 2)
            for j in range(len(pd)):
                g = data["depth"][i + j]
                mask = (g > 0) & (g <= t_depth)
                p = pd[j] * M.median_scale(pd[j], g, mask)
                sums += M.depth_sums(p, g, mask)
                angles.append(M.normal_angles(pn[j].transpose(1, 2, 0),
                                              data["normals"][i + j], mask))
    net.train()
    res = {"depth": M.finish_depth(sums), "normals": M.finish_normals(np.concatenate(angles))}
    if lay_err:  # the boundaries' latitude errors, degrees, where the target is known
        e = np.degrees(np.concatenate(lay_err))
        res["layout"] = {f"{name}_mean_deg": float(np.nanmean(e[:, k]))
                         for k, name in enumerate(("floor", "ceiling"))}
    return res


def train(cfg, *, resume=False, log=print):
    """Run (or resume) training; returns the path of the final checkpoint."""
    torch = _torch()
    from popup_cli.train.data import augment, input_tensor, load_folder, split_names
    from popup_cli.train.loss import LossConfig, total_loss
    from popup_cli.train.net import CHANNEL_MODES, STRIDE, PlaneAwareNet

    out = Path(cfg.out)
    ckpt_path = out / "last.pt"
    state = None
    if resume:
        if not ckpt_path.exists():
            raise InputError(f"nothing to resume: {ckpt_path} does not exist")
        state = load_checkpoint(ckpt_path)
        saved = state["config"]
        saved["out"], saved["data"] = cfg.out, cfg.data
        cfg = TrainConfig(**{**saved, "epochs": max(cfg.epochs, saved["epochs"]),
                             "max_steps": cfg.max_steps})
    if not Path(cfg.data).is_dir():
        raise InputError(f"no such folder of training bundles: {cfg.data} "
                         f"(make one with popup synth)")
    if not any(Path(cfg.data).glob("*.npz")):
        raise InputError(f"no bundles (*.npz) in {cfg.data} (make some with popup synth)")
    h, w = cfg.size
    if h % STRIDE or w != 2 * h:
        raise InputError(f"training size must be HxW with W = 2H and H divisible by {STRIDE}, "
                         f"got {h}x{w}")
    if cfg.channels not in CHANNEL_MODES:
        raise InputError(f"channels must be one of {', '.join(CHANNEL_MODES)}")
    torch.manual_seed(cfg.seed)
    # OMP_NUM_THREADS, when set, wins (several runs side by side on one machine).
    threads = int(os.environ.get("OMP_NUM_THREADS") or 0) or os.cpu_count() or 1
    torch.set_num_threads(threads)
    device = "cuda" if torch.cuda.is_available() else "cpu"
    names = [p.name for p in sorted(Path(cfg.data).glob("*.npz"))]
    train_names, val_names = split_names(names, cfg.val_count)
    log(f"loading {len(train_names)} training and {len(val_names)} held-out bundles "
        f"at {h}x{w} ({device}, {threads} threads)")
    train_data = load_folder(cfg.data, (h, w), train_names, cfg.layout_rooms)
    val_data = load_folder(cfg.data, (h, w), val_names, cfg.layout_rooms) if val_names else None
    out.mkdir(parents=True, exist_ok=True)  # (only once the data are read: a bad bundle
    # leaves no empty run folder behind)
    net = PlaneAwareNet(width=cfg.width, channels=CHANNEL_MODES[cfg.channels],
                        layout=cfg.layout).to(device)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=cfg.lr_step, gamma=0.5)
    loss_cfg = LossConfig(**cfg.loss)
    epoch, start_batch, step, history, wall = 0, 0, 0, [], 0.0
    if state is None and cfg.init:  # fine-tuning: the weights only, a fresh schedule
        start = load_checkpoint(cfg.init)
        theirs = start["config"]
        if theirs.get("width") != cfg.width or theirs.get("channels") != cfg.channels:
            raise InputError(f"--init {cfg.init}: its network (width {theirs.get('width')}, "
                             f"channels {theirs.get('channels')}) is not this run's (width "
                             f"{cfg.width}, channels {cfg.channels})")
        # a network gaining the layout head starts it from scratch: only its weights
        # may be missing from the checkpoint
        missing, unexpected = net.load_state_dict(start["model"], strict=False)
        if unexpected or any(not k.startswith("layout_") for k in missing):
            raise InputError(f"--init {cfg.init}: its weights do not fit this network "
                             f"(missing {', '.join(missing[:3]) or 'none'}, unexpected "
                             f"{', '.join(unexpected[:3]) or 'none'})")
        log(f"weights from {cfg.init} (step {start.get('step')} of its run)"
            + (", the layout head new" if missing else ""))
    if state is not None:
        net.load_state_dict(state["model"])
        if "optimizer" in state:
            opt.load_state_dict(state["optimizer"])
            sched.load_state_dict(state["scheduler"])
        else:  # a slimmed checkpoint of a finished run (slim_checkpoint): weights only
            if state["batch"]:
                raise InputError(f"{ckpt_path}: holds weights only (slimmed), which can "
                                 f"resume a finished run, not one stopped mid-epoch")
            import warnings
            with warnings.catch_warnings():  # stepped before any optimizer step, on purpose
                warnings.simplefilter("ignore")
                for _ in range(state["epoch"]):  # the schedule where it was; Adam's moments anew
                    sched.step()
            log("weights only (a slimmed checkpoint): Adam's moments start afresh")
        epoch, start_batch, step = state["epoch"], state["batch"], state["step"]
        history, wall = state["history"], state["wall_s"]
        log(f"resumed at epoch {epoch + 1}, batch {start_batch}, step {step}")
    n_batches = len(train_names) // cfg.batch
    if n_batches == 0:
        raise InputError(f"need at least {cfg.batch} training bundles, found {len(train_names)}")

    def save(epoch_, batch_, path=ckpt_path):
        _atomic_save({"model": net.state_dict(), "optimizer": opt.state_dict(),
                      "scheduler": sched.state_dict(), "epoch": epoch_, "batch": batch_,
                      "step": step, "history": history, "wall_s": wall,
                      "config": asdict(cfg), "format": "popup-checkpoint-v1"}, path)

    from rich.progress import (BarColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)
    from rich.console import Console
    progress = Progress(TextColumn("epoch {task.fields[epoch]}"), BarColumn(),
                        TextColumn("{task.completed}/{task.total} loss {task.fields[loss]:.4f}"),
                        TimeElapsedColumn(), TimeRemainingColumn(),
                        console=Console(file=sys.stderr), transient=False)
    last_save = time.monotonic()
    stop = False
    with progress:
        while epoch < cfg.epochs and not stop:
            order = np.random.default_rng([cfg.seed, epoch]).permutation(len(train_names))
            task = progress.add_task("train", total=n_batches, epoch=epoch + 1, loss=0.0,
                                     completed=start_batch)
            running = []
            t_epoch = time.monotonic()
            for b in range(start_batch, n_batches):
                t0 = time.monotonic()
                idx = np.sort(order[b * cfg.batch:(b + 1) * cfg.batch])
                batch = augment({k: v[idx] for k, v in train_data.items()},
                                np.random.default_rng([cfg.seed, epoch, b]))
                x = torch.from_numpy(input_tensor(batch["rgb"], cfg.channels)).to(device)
                loss, logs = total_loss(net(x), _targets(batch, device, loss_cfg.normals_frame),
                                        loss_cfg)
                opt.zero_grad()
                loss.backward()
                opt.step()
                step += 1
                running.append(logs["total"])
                wall += time.monotonic() - t0
                progress.update(task, advance=1, loss=float(np.mean(running[-50:])))
                if not sys.stderr.isatty() and (b + 1) % 50 == 0:  # a log file, not a bar
                    rate = (b + 1 - start_batch) / max(time.monotonic() - t_epoch, 1e-9)
                    eta = (n_batches - b - 1 + (cfg.epochs - epoch - 1) * n_batches) / rate
                    log(f"epoch {epoch + 1} batch {b + 1}/{n_batches} loss "
                        f"{np.mean(running[-50:]):.4f}, {rate:.2f} batches/s, ETA "
                        f"{eta / 60:.0f} min")
                if time.monotonic() - last_save > 60 * cfg.checkpoint_minutes:
                    save(epoch, b + 1)
                    last_save = time.monotonic()
                if cfg.max_steps and step >= cfg.max_steps:
                    stop = True
                    save(epoch, b + 1)
                    break
            if stop:
                break
            start_batch = 0
            sched.step()
            epoch += 1
            record = {"epoch": epoch, "step": step, "train_loss": float(np.mean(running)),
                      "lr": opt.param_groups[0]["lr"], "wall_s": wall}
            if val_data is not None:
                record["held_out"] = evaluate_split(net, val_data, cfg.channels, device,
                                                    normals_frame=loss_cfg.normals_frame)
            history.append(record)
            save(epoch, 0)
            save(epoch, 0, out / f"epoch_{epoch:03d}.pt")
            (out / "history.json").write_text(json.dumps(history, indent=1) + "\n")
            msg = f"epoch {epoch}: loss {record['train_loss']:.4f}"
            if "held_out" in record:
                msg += (f", held-out AbsRel {record['held_out']['depth']['abs_rel']:.4f}, "
                        f"normals {record['held_out']['normals']['mean_deg']:.2f}°")
                lay = record["held_out"].get("layout")
                if lay:
                    msg += (f", layout floor {lay['floor_mean_deg']:.2f}° ceiling "
                            f"{lay['ceiling_mean_deg']:.2f}°")
            log(msg)
    return ckpt_path
