"""Second stage of the detector: a crop classifier that verifies and refines candidates.

The first stage (``detector.model.CenterNet`` on the full frame) proposes drones at a low
score; the verifier looks at each proposal again in a window of ``CONTEXT`` times the box's
longer side around its centre, resampled to ``SIZE`` x ``SIZE`` px, so that every drone,
6 px or 200 px across, is judged at one scale. It answers two things: whether the window
holds a drone centred in it (a logit) and where its box is, relative to the window (centre
shift and log size over the window's side), which replaces the proposal's box.

Why two stages: a dense detector trained on 2 CPU cores sees a few tens of thousands of
256 px crops an hour and learns the drones and backgrounds it was shown; a classifier of
48 px windows learns from hundreds of thousands of windows an hour, drawn from domain-
randomised composites (``synth_data.randomise``) and rendered frames, with the first
stage's own false detections on them (birds, blobs, balloons, glare, texture) as hard
negatives. The windows also undo the first stage's scale prior: a drone is a drone at any
size in the window.

Training (``train_verifier``) makes its windows once from ``(seed, chunk)`` (cached in the
output folder) and checkpoints model, optimiser and schedule each epoch: a run resumes
where it stopped, as ``detector.train`` does.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn
from tqdm import tqdm

from detector.geometry import box_iou
from detector.weights import load_model, save_model

SIZE = 48  # px, the window's side after resampling
CONTEXT = 1.6  # window side over the proposal's longer side
MIN_SIDE = 10.0  # px, the smallest window taken from the frame
PROPOSALS = 12  # the first stage's peaks a frame the verifier looks at, at most
PROPOSAL_THRESHOLD = 0.03  # the first stage's score of a proposal
FORMAT = "uvdar-escape-verifier/1"
BUNDLED_VERIFIER = Path(__file__).parent / "data" / "verifier.pt"


@dataclass(frozen=True)
class VerifierConfig:
    """Widths and strides of the verifier network (stored with its weights)."""

    widths: tuple[int, ...] = (16, 32, 64, 128)
    strides: tuple[int, ...] = (2, 1, 2, 2)  # 48 px in, 6 x 6 cells out
    hidden: int = 128

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> VerifierConfig:
        return VerifierConfig(widths=tuple(d["widths"]), strides=tuple(d["strides"]), hidden=int(d["hidden"]))


class _Stage(nn.Module):
    """A full 3x3 convolution (the stride, the new width), then a depthwise-separable
    residual block: about 11 M multiply-adds a window for the default widths."""

    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.conv = nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout),
                                  nn.ReLU(inplace=True))
        self.dw = nn.Sequential(nn.Conv2d(cout, cout, 3, 1, 1, groups=cout, bias=False), nn.BatchNorm2d(cout))
        self.pw = nn.Sequential(nn.Conv2d(cout, cout, 1, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: Tensor) -> Tensor:
        x = self.conv(x)
        return F.relu(x + self.pw(F.relu(self.dw(x))))


class Verifier(nn.Module):
    """Input ``(B,3,SIZE,SIZE)`` RGB in [0,1]; output ``(B,5)``: drone logit, centre shift x
    and y over the window's side, log width and log height over the window's side."""

    def __init__(self, config: VerifierConfig | None = None) -> None:
        super().__init__()
        c = config or VerifierConfig()
        self.config = c
        self.register_buffer("mean", torch.tensor([0.45, 0.45, 0.45]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.25, 0.25, 0.25]).view(1, 3, 1, 1))
        stages, cin = [], 3
        for w, stride in zip(c.widths, c.strides):
            stages.append(_Stage(cin, w, stride))
            cin = w
        self.features = nn.Sequential(*stages)
        self.head = nn.Sequential(nn.Linear(2 * cin, c.hidden), nn.ReLU(inplace=True), nn.Linear(c.hidden, 5))

    def forward(self, x: Tensor) -> Tensor:
        y = self.features((x - self.mean) / self.std)
        y = torch.cat([y.mean(dim=(2, 3)), y.amax(dim=(2, 3))], dim=1)  # where and whether
        return self.head(y)


def windows_of(boxes: NDArray[np.floating]) -> NDArray[np.float64]:
    """The square windows ``(n,4)`` (x0, y0, x1, y1, px) the verifier reads for proposals
    ``(n,4)``: ``CONTEXT`` times the longer side (at least ``MIN_SIDE``) around the centre, on
    whole pixels."""
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    side = np.maximum(CONTEXT * np.maximum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]), MIN_SIDE)
    side = np.round(side)
    x0 = np.round((b[:, 0] + b[:, 2]) / 2 - side / 2)
    y0 = np.round((b[:, 1] + b[:, 3]) / 2 - side / 2)
    return np.stack([x0, y0, x0 + side, y0 + side], axis=1)


def crop_windows(image: NDArray[np.uint8], windows: NDArray[np.floating]) -> NDArray[np.uint8]:
    """The ``(n,SIZE,SIZE,3)`` resampled windows (from ``windows_of``) of an ``(h,w,3)`` frame:
    area-averaged when shrinking, bilinear when enlarging; the frame's edge pixels continue
    beyond it."""
    h, w = image.shape[:2]
    out = np.empty((len(windows), SIZE, SIZE, 3), np.uint8)
    for k, (x0, y0, x1, y1) in enumerate(np.asarray(windows, np.int64)):
        cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if cx1 <= cx0 or cy1 <= cy0:  # wholly outside: the nearest edge pixel
            cx0, cy0 = min(max(x0, 0), w - 1), min(max(y0, 0), h - 1)
            cx1, cy1 = cx0 + 1, cy0 + 1
        patch = image[cy0:cy1, cx0:cx1]
        if (cx0, cy0, cx1, cy1) != (x0, y0, x1, y1):
            top, left = max(cy0 - y0, 0), max(cx0 - x0, 0)
            bottom, right = max(y1 - y0 - top - (cy1 - cy0), 0), max(x1 - x0 - left - (cx1 - cx0), 0)
            patch = cv2.copyMakeBorder(patch, int(top), int(bottom), int(left), int(right),
                                       cv2.BORDER_REPLICATE)
        side = x1 - x0
        out[k] = cv2.resize(patch, (SIZE, SIZE),
                            interpolation=cv2.INTER_AREA if side > SIZE else cv2.INTER_LINEAR)
    return out


def encode(windows: NDArray[np.floating], boxes: NDArray[np.floating]) -> NDArray[np.float32]:
    """Regression targets ``(n,4)`` of ``boxes`` in their ``windows``: centre shift over the
    side, log size over the side."""
    side = windows[:, 2] - windows[:, 0]
    cx, cy = (windows[:, 0] + windows[:, 2]) / 2, (windows[:, 1] + windows[:, 3]) / 2
    return np.stack([((boxes[:, 0] + boxes[:, 2]) / 2 - cx) / side,
                     ((boxes[:, 1] + boxes[:, 3]) / 2 - cy) / side,
                     np.log((boxes[:, 2] - boxes[:, 0]) / side),
                     np.log((boxes[:, 3] - boxes[:, 1]) / side)], axis=1).astype(np.float32)


def decode_boxes(windows: NDArray[np.floating], reg: NDArray[np.floating]) -> NDArray[np.float64]:
    """Boxes ``(n,4)`` from the verifier's regression rows ``(n,4)`` in their windows."""
    side = windows[:, 2] - windows[:, 0]
    cx = (windows[:, 0] + windows[:, 2]) / 2 + reg[:, 0] * side
    cy = (windows[:, 1] + windows[:, 3]) / 2 + reg[:, 1] * side
    w, h = np.exp(np.clip(reg[:, 2], -5, 1)) * side, np.exp(np.clip(reg[:, 3], -5, 1)) * side
    return np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)


def as_input(windows: NDArray[np.uint8]) -> Tensor:
    """``(n,SIZE,SIZE,3)`` uint8 windows as the verifier's input (float NCHW in [0, 1])."""
    return torch.from_numpy(np.ascontiguousarray(windows)).permute(0, 3, 1, 2).float().div_(255)


def save_verifier(model: Verifier, path: str | Path, meta: dict | None = None) -> Path:
    """Write ``model`` (float32 state dict, config, ``meta``) to ``path``; returns it."""
    return save_model(model, path, meta, FORMAT)


def load_verifier(path: str | Path | None = None) -> tuple[Verifier, dict]:
    """The verifier in eval mode and its metadata, from ``path`` (default: the bundled one);
    ValueError naming the file for a missing, corrupt or mismatched file."""
    path = Path(path) if path is not None else BUNDLED_VERIFIER
    return load_model(path, FORMAT, lambda c: Verifier(VerifierConfig.from_dict(c)), "verifier",
                      "verifier")


def nms(boxes: NDArray[np.floating], scores: NDArray[np.floating], iou: float = 0.5) -> NDArray[np.int64]:
    """Indices of the boxes kept by greedy non-maximum suppression, best score first."""
    order = np.argsort(-scores, kind="stable")
    keep = []
    while len(order):
        i, rest = order[0], order[1:]
        keep.append(i)
        order = rest[box_iou(boxes[i], boxes[rest]) < iou]
    return np.asarray(keep, np.int64)


# A window is a positive when a drone's centre lies within CENTRED of its side from the
# window's centre (each axis) and the drone's longer side is SCALE times the window's side: a
# drone centred at the window's scale. It is a negative when no drone of at least a fifth of
# the window's side has its centre in it; any other window (a drone off-centre or at another
# scale) is ambiguous and not used.
CENTRED, SCALE = 0.2, (0.35, 0.9)


def window_labels(windows: NDArray[np.floating],
                  gt: NDArray[np.floating]) -> tuple[NDArray[np.int8], NDArray[np.int64]]:
    """Per window: 1 a drone centred at its scale, 0 none, -1 ambiguous; and the drone's row
    (the positives' best centred one)."""
    n = len(windows)
    if not len(gt):
        return np.zeros(n, np.int8), np.zeros(n, np.int64)
    side = (windows[:, 2] - windows[:, 0])[:, None]
    centres = (windows[:, None, :2] + windows[:, None, 2:]) / 2
    shift = ((gt[None, :, :2] + gt[None, :, 2:]) / 2 - centres) / side[..., None]
    ratio = np.maximum(gt[:, 2] - gt[:, 0], gt[:, 3] - gt[:, 1])[None, :] / side
    centred = (np.abs(shift).max(axis=2) <= CENTRED) & (ratio >= SCALE[0]) & (ratio <= SCALE[1])
    inside = (np.abs(shift).max(axis=2) <= 0.5) & (ratio >= 0.2)
    label = np.where(centred.any(axis=1), 1, np.where(inside.any(axis=1), -1, 0)).astype(np.int8)
    row = np.where(centred, -np.abs(shift).max(axis=2), -np.inf).argmax(axis=1)
    return label, row


def windows_for_training(
    sampler, proposer, rng: np.random.Generator, frames: int, batch: int = 16
) -> tuple[NDArray[np.uint8], NDArray[np.float32], NDArray[np.float32]]:
    """Windows of ``frames`` images of ``sampler`` (``sample(rng)``: RGB image and its ``(n,4)``
    boxes) with their labels (``window_labels``: 1 drone, 0 none; ambiguous windows left out)
    and regression targets: the windows of the proposals of ``proposer`` (``(images) -> list
    of (boxes, scores)``, the first stage at a low score), of three boxes per drone jittered
    as the first stage errs (centre by up to a quarter of the size, each side's length by a
    factor up to 1.4) and of one random box."""
    xs, ys, ts = [], [], []
    for start in range(0, frames, batch):
        imgs, gts = zip(*(sampler.sample(rng) for _ in range(min(batch, frames - start))))
        for img, gt, (props, _) in zip(imgs, gts, proposer(np.stack(imgs))):
            gt = np.asarray(gt, np.float64).reshape(-1, 4)
            gt = gt[(gt[:, 2] - gt[:, 0] >= 2) & (gt[:, 3] - gt[:, 1] >= 2)]
            h, w = img.shape[:2]
            boxes = [np.asarray(props, np.float64).reshape(-1, 4)]
            for b in gt:
                size = b[2:] - b[:2]
                c = (b[:2] + b[2:]) / 2 + rng.uniform(-0.25, 0.25, (3, 2)) * size
                s = size * np.exp(rng.uniform(-0.35, 0.35, (3, 2)))
                boxes.append(np.concatenate([c - s / 2, c + s / 2], axis=1))
            side = np.exp(rng.uniform(np.log(6), np.log(min(h, w) / 2), 2))
            c = rng.uniform(0, 1, 2) * (w, h)
            boxes.append(np.array([[c[0] - side[0] / 2, c[1] - side[1] / 2, c[0] + side[0] / 2,
                                    c[1] + side[1] / 2]]))
            win = windows_of(np.concatenate(boxes))
            label, row = window_labels(win, gt)
            use = label >= 0
            win, label, row = win[use], label[use].astype(np.float32), row[use]
            target = np.zeros((len(win), 4), np.float32)
            if len(gt) and label.any():
                target[label > 0] = encode(win[label > 0], gt[row[label > 0]])
            xs.append(crop_windows(img, win))
            ys.append(label)
            ts.append(target)
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ts)


@dataclass(frozen=True)
class VerifierTrainConfig:
    """What one verifier training run does."""

    frames: int = 6000  # images windows are taken from (each chunk of CHUNK from its own seed)
    epochs: int = 12
    batch: int = 256
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 2
    proposal_threshold: float = 0.02  # first-stage score of a proposal taken for training
    validation: float = 0.05  # share of the windows held out for the log's validation AP


CHUNK = 500  # images per cached chunk of windows


def _augment(x: Tensor, t: Tensor, gen: torch.Generator) -> tuple[Tensor, Tensor]:
    """Horizontal flips (the centre shift's sign follows) and a brightness/contrast jitter."""
    flip = torch.rand(len(x), generator=gen) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(3), x)
    t = t.clone()
    t[flip, 0] = -t[flip, 0]
    gain = 1 + 0.25 * (torch.rand(len(x), 1, 1, 1, generator=gen) - 0.5)
    bias = 0.1 * (torch.rand(len(x), 1, 1, 1, generator=gen) - 0.5)
    return (x * gain + bias).clamp_(0, 1), t


def verifier_loss(out: Tensor, label: Tensor, target: Tensor) -> tuple[Tensor, dict[str, float]]:
    """Binary cross-entropy on the drone logit + smooth L1 of the box on the positives."""
    cls = F.binary_cross_entropy_with_logits(out[:, 0], label)
    pos = label > 0
    box = F.smooth_l1_loss(out[pos, 1:], target[pos], beta=0.05) if pos.any() else out.sum() * 0
    return cls + 2.0 * box, {"cls": float(cls.detach()), "box": float(box.detach())}


def train_verifier(sampler, proposer, out: str | Path, config: VerifierTrainConfig | None = None,
                   model_config: VerifierConfig | None = None, progress: bool = True,
                   resume: bool = True, stop_after_epoch: int | None = None) -> Path:
    """Train a verifier on windows of ``sampler``'s images around ``proposer``'s proposals (see
    ``windows_for_training``); the windows are cached in ``out`` by chunk, the model,
    optimiser and schedule checkpointed each epoch (``checkpoint.pt``), a log of loss and
    validation AP per epoch in ``train_log.csv``; the weights go to ``out/verifier.pt``
    (returned). With ``stop_after_epoch``, stop after that epoch (resume later) and return
    the checkpoint's path."""
    cfg = config or VerifierTrainConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    parts = []
    chunks = math.ceil(cfg.frames / CHUNK)
    for k in tqdm(range(chunks), desc="windows", unit="chunk", disable=not progress):
        path = out / f"windows-{cfg.seed}-{k}.npz"
        if not path.is_file():
            rng = np.random.default_rng([cfg.seed, k])
            n = min(CHUNK, cfg.frames - k * CHUNK)
            x, y, t = windows_for_training(sampler, proposer, rng, n)
            tmp = path.with_suffix(".partial.npz")
            np.savez(tmp, x=x, y=y, t=t)
            tmp.replace(path)
        with np.load(path) as z:
            parts.append((z["x"], z["y"], z["t"]))
    x = np.concatenate([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    t = np.concatenate([p[2] for p in parts])
    split = np.random.default_rng(12345).random(len(y)) < cfg.validation
    xv, yv, tv = x[split], y[split], t[split]
    x, y, t = x[~split], y[~split], t[~split]
    model = Verifier(model_config)
    steps_per_epoch = math.ceil(len(y) / cfg.batch)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=cfg.epochs * steps_per_epoch,
                                                pct_start=0.1)
    ckpt, log = out / "checkpoint.pt", out / "train_log.csv"
    epoch, seconds = 0, 0.0
    if resume and ckpt.is_file():
        state = torch.load(ckpt, weights_only=False)  # our own file: optimiser and schedule state
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        epoch, seconds = state["epoch"], state["seconds"]
    elif log.exists():
        log.unlink()
    xt, yt, tt = torch.from_numpy(x), torch.from_numpy(y), torch.from_numpy(t)
    while epoch < cfg.epochs:
        t0 = time.perf_counter()
        model.train()
        gen = torch.Generator().manual_seed(cfg.seed * 1000 + epoch)  # the epoch's order from its number
        order = torch.randperm(len(yt), generator=gen)
        sums = {"loss": 0.0, "cls": 0.0, "box": 0.0}
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="step",
                   disable=not progress, leave=False)
        for s in bar:
            idx = order[s * cfg.batch:(s + 1) * cfg.batch]
            xb = xt[idx].permute(0, 3, 1, 2).float().div_(255)
            xb, tb = _augment(xb, tt[idx], gen)
            total, p = verifier_loss(model(xb), yt[idx], tb)
            opt.zero_grad(set_to_none=True)
            total.backward()
            opt.step()
            sched.step()
            sums["loss"] += float(total.detach())
            sums["cls"] += p["cls"]
            sums["box"] += p["box"]
        epoch += 1
        seconds += time.perf_counter() - t0
        row = {"epoch": epoch, **{k: v / steps_per_epoch for k, v in sums.items()},
               **_validation(model, xv, yv, tv), "seconds": seconds, "windows": len(y)}
        tmp = ckpt.with_suffix(".partial")
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(),
                    "scheduler": sched.state_dict(), "epoch": epoch, "seconds": seconds}, tmp)
        tmp.replace(ckpt)
        pd.DataFrame([row]).to_csv(log, mode="a", header=not log.exists(), index=False)
        if progress:
            tqdm.write(f"epoch {epoch}: loss {row['loss']:.4f}, validation AP {row['val_ap']:.4f}, "
                       f"box L1 {row['val_box_l1']:.4f}")
        if stop_after_epoch is not None and epoch >= stop_after_epoch and epoch < cfg.epochs:
            return ckpt
    meta = {"train_config": asdict(cfg), "train_seconds": seconds, "windows": int(len(y)),
            "positives": int(y.sum()), "source": str(getattr(sampler, "source", sampler))}
    return save_verifier(model.eval(), out / "verifier.pt", meta)


def scores_of(model: Verifier, windows: NDArray[np.uint8], batch: int = 512) -> NDArray[np.float32]:
    """The verifier's raw outputs ``(n,5)`` for uint8 windows."""
    outs = []
    model.eval()
    with torch.inference_mode():
        for i in range(0, len(windows), batch):
            outs.append(model(as_input(windows[i:i + batch])).numpy())
    return np.concatenate(outs) if outs else np.zeros((0, 5), np.float32)


def _validation(model: Verifier, x: NDArray[np.uint8], y: NDArray[np.float32],
                t: NDArray[np.float32]) -> dict[str, float]:
    """Average precision of the drone logit and mean L1 of the box on held-out windows."""
    if not len(y):
        return {"val_ap": float("nan"), "val_box_l1": float("nan")}
    out = scores_of(model, x)
    order = np.argsort(-out[:, 0], kind="stable")
    hits = y[order] > 0
    tp = np.cumsum(hits)
    precision = tp / np.arange(1, len(tp) + 1)
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    ap = float(np.sum(envelope[hits]) / max(hits.sum(), 1))
    pos = y > 0
    box = float(np.abs(out[pos, 1:] - t[pos]).mean()) if pos.any() else float("nan")
    return {"val_ap": ap, "val_box_l1": box}
