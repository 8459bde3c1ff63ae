"""Training the detector on rendered frames and on domain-randomised composites.

Two sources of training crops, mixed by ``TrainConfig.randomised``: random square crops of
a rendered dataset's full frames (``synth_data.predator``; a drone in most of them, with
scale jitter, horizontal flips and colour jitter), and crops composited at training time
from a bank of randomised drone sprites over randomised backgrounds, distractors and camera
effects (``synth_data.randomise``, Tobin et al. 2017). Targets are CenterNet's: a
Gaussian peak per drone centre on the stride-4 heatmap (radius from the box size,
as in Zhou et al. 2019), log box size and sub-cell offset at the peak. Loss:
penalty-reduced focal loss on the heatmap, L1 on size and offset. AdamW with a
cosine schedule; checkpoints hold the model, optimiser, schedule and sampler state, so
a stopped run resumes where it was, and the training log (``train_log.csv``) holds the loss
of every iteration and, at each checkpoint, AP50 on a fixed validation set of composites
drawn from seeds the training never draws.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F
from torch import Tensor
from tqdm import tqdm

from detector.evaluate import average_precision
from detector.model import STRIDE, CenterNet, ModelConfig, boxes_at, decode
from detector.weights import load_weights, save_weights


@dataclass(frozen=True)
class TrainConfig:
    """What one training run does."""

    iterations: int = 5000
    batch: int = 24
    crop: int = 256
    lr: float = 3e-3
    weight_decay: float = 1e-4
    p_object_crop: float = 0.85  # share of crops centred near a drone (when the frame has one)
    scale: tuple[float, float] = (0.75, 1.35)
    seed: int = 0
    threads: int = 2
    checkpoint_every: int = 200
    giou: float = 0.0  # weight of the GIoU box loss (0: CenterNet's L1 terms only)
    randomised: float = 0.0  # share of the crops composited from sprites (1: no rendered dataset)
    validation: int = 128  # composited crops AP50 is measured on at each checkpoint (0: none)
    workers: int = 0  # processes making the crops of the next iterations (0: the training's own)

    def __post_init__(self) -> None:
        if not 0 <= self.randomised <= 1:
            raise ValueError(f"randomised must lie in [0, 1], got {self.randomised}")
        if self.iterations < 1 or self.batch < 1 or self.crop % 32:
            raise ValueError("iterations and batch must be positive and crop a multiple of 32")


class CropSampler:
    """Random training crops of a dataset folder (``images/``, ``labels.csv``) held in memory
    as JPEG bytes."""

    def __init__(self, root: str | Path, crop: int, p_object: float, scale: tuple[float, float]) -> None:
        root = Path(root)
        labels_path = root / "labels.csv"
        if not labels_path.is_file():
            raise ValueError(f"{root}: not a detector dataset (no labels.csv)")
        labels = pd.read_csv(labels_path)
        self.frames = sorted(labels["frame"].unique())
        self.jpeg = {
            f: np.frombuffer((root / n).read_bytes(), np.uint8)
            for f, n in zip(labels["frame"], labels["image"])
        }
        boxes = labels.dropna(subset=["x1"])
        self.boxes = {f: np.zeros((0, 4), np.float32) for f in self.frames}
        for f, g in boxes.groupby("frame"):
            self.boxes[f] = g[["x1", "y1", "x2", "y2"]].to_numpy(np.float32)
        self.crop, self.p_object, self.scale = crop, p_object, scale

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """One ``(crop, crop, 3)`` uint8 RGB crop and its ``(n,4)`` boxes in crop pixels."""
        f = self.frames[rng.integers(len(self.frames))]
        img = cv2.cvtColor(cv2.imdecode(self.jpeg[f], cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        boxes = self.boxes[f]
        h, w = img.shape[:2]
        s = rng.uniform(*self.scale)  # output px per input px
        win = self.crop / s
        if len(boxes) and rng.random() < self.p_object:
            b = boxes[rng.integers(len(boxes))]
            cx, cy = (b[0] + b[2]) / 2, (b[1] + b[3]) / 2
            x0 = cx - rng.uniform(0.1, 0.9) * win
            y0 = cy - rng.uniform(0.1, 0.9) * win
        else:
            x0, y0 = rng.uniform(-0.1 * win, w - 0.9 * win), rng.uniform(-0.1 * win, h - 0.9 * win)
        flip = rng.random() < 0.5
        # One affine warp: scale, crop, flip (border: replicate, as the frame edge continues).
        a = np.array([[s, 0, -x0 * s], [0, s, -y0 * s]], np.float64)
        if flip:
            a[0] = [-s, 0, self.crop + x0 * s]
        out = cv2.warpAffine(
            img, a, (self.crop, self.crop), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        bx = boxes.copy()
        if len(bx):
            xs = bx[:, [0, 2]] * a[0, 0] + a[0, 2]
            bx[:, 0], bx[:, 2] = xs.min(axis=1), xs.max(axis=1)
            bx[:, [1, 3]] = bx[:, [1, 3]] * s + a[1, 2]
            cxs, cys = (bx[:, 0] + bx[:, 2]) / 2, (bx[:, 1] + bx[:, 3]) / 2
            inside = (cxs >= 0) & (cxs < self.crop) & (cys >= 0) & (cys < self.crop)
            bx = np.clip(bx[inside], 0, self.crop)
        # Colour jitter: contrast, brightness, per-channel gain.
        gain = rng.uniform(0.8, 1.2) * rng.uniform(0.92, 1.08, 3)
        out = np.clip(out * gain + rng.uniform(-20, 20), 0, 255).astype(np.uint8)
        return out, bx


class MixedSampler:
    """Each crop from one of ``samplers``, drawn with probabilities ``weights``."""

    def __init__(self, samplers: list, weights: list[float]) -> None:
        total = float(sum(weights))
        if not samplers or len(samplers) != len(weights) or total <= 0:
            raise ValueError("MixedSampler needs samplers with positive total weight")
        self.samplers, self.p = samplers, np.asarray(weights, float) / total
        self.crop = samplers[0].crop

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        return self.samplers[int(rng.choice(len(self.samplers), p=self.p))].sample(rng)


VALIDATION_SEED = 7_000_003  # the validation composites' seed; training draws from TrainConfig.seed


def validation_set(sampler, count: int) -> tuple[Tensor, list[np.ndarray]]:
    """``count`` fixed crops of ``sampler`` and their boxes (the same for every checkpoint)."""
    rng = np.random.default_rng(VALIDATION_SEED)
    imgs, boxes = zip(*(sampler.sample(rng) for _ in range(count)))
    return _as_input(np.stack(imgs)), list(boxes)


def _as_input(imgs: np.ndarray) -> Tensor:
    """``(B,H,W,3)`` uint8 RGB crops as the network's input: float in [0, 1], NCHW shape, NHWC
    in memory, as the model."""
    x = torch.from_numpy(imgs).permute(0, 3, 1, 2).float().div_(255)
    return x.contiguous(memory_format=torch.channels_last)


def validate(model: CenterNet, val: tuple[Tensor, list[np.ndarray]], batch: int = 32) -> float:
    """AP50 of ``model`` on a validation set from ``validation_set``."""
    x, boxes = val
    preds = []
    was_training = model.training
    model.eval()
    with torch.inference_mode():
        for i in range(0, len(x), batch):
            for d in decode(model(x[i:i + batch]), k=20, threshold=0.01):
                d = d.numpy()
                preds.append((d[:, :4], d[:, 4]))
    model.train(was_training)
    return average_precision(boxes, preds, 0.5)


def gaussian_radius(h: float, w: float, min_overlap: float = 0.7) -> float:
    """CenterNet's heatmap radius (cells) for a box of ``h`` x ``w`` cells: the largest
    corner shift that keeps IoU >= ``min_overlap`` (the three cases of CornerNet)."""
    a1, b1, c1 = 1, h + w, w * h * (1 - min_overlap) / (1 + min_overlap)
    r1 = (b1 + math.sqrt(b1**2 - 4 * a1 * c1)) / 2
    a2, b2, c2 = 4, 2 * (h + w), (1 - min_overlap) * w * h
    r2 = (b2 + math.sqrt(b2**2 - 4 * a2 * c2)) / 2
    a3, b3, c3 = 4 * min_overlap, -2 * min_overlap * (h + w), (min_overlap - 1) * w * h
    r3 = (b3 + math.sqrt(b3**2 - 4 * a3 * c3)) / 2
    return min(r1, r2, r3)


def targets(boxes: list[np.ndarray], size: int) -> dict[str, Tensor]:
    """CenterNet targets for a batch of ``(n,4)`` box arrays on ``size`` x ``size`` crops."""
    cells = size // STRIDE
    b = len(boxes)
    heat = np.zeros((b, cells, cells), np.float32)
    reg = np.zeros((b, 4, cells, cells), np.float32)  # log w, log h, offset x, offset y
    mask = np.zeros((b, cells, cells), np.float32)
    yy, xx = np.mgrid[0:cells, 0:cells]
    for i, bx in enumerate(boxes):
        for x1, y1, x2, y2 in bx:
            w, h = x2 - x1, y2 - y1
            if w < 1 or h < 1:
                continue
            cx, cy = (x1 + x2) / 2 / STRIDE, (y1 + y2) / 2 / STRIDE
            ix, iy = min(int(cx), cells - 1), min(int(cy), cells - 1)
            r = max(0, int(gaussian_radius(h / STRIDE, w / STRIDE)))
            sigma = (2 * r + 1) / 6
            g = np.exp(-((xx - ix) ** 2 + (yy - iy) ** 2) / (2 * sigma**2))
            heat[i] = np.maximum(heat[i], g)
            reg[i, :, iy, ix] = (np.log(w), np.log(h), cx - ix, cy - iy)
            mask[i, iy, ix] = 1.0
    return {"heat": torch.from_numpy(heat), "reg": torch.from_numpy(reg), "mask": torch.from_numpy(mask)}


def _giou(a: Tensor, b: Tensor) -> Tensor:
    """Generalised IoU of ``(n,4)`` box pairs (x1, y1, x2, y2)."""
    lt, rb = torch.maximum(a[:, :2], b[:, :2]), torch.minimum(a[:, 2:], b[:, 2:])
    inter = (rb - lt).clamp(min=0).prod(dim=1)
    area_a, area_b = (a[:, 2:] - a[:, :2]).prod(dim=1), (b[:, 2:] - b[:, :2]).prod(dim=1)
    union = area_a + area_b - inter
    hull = (torch.maximum(a[:, 2:], b[:, 2:]) - torch.minimum(a[:, :2], b[:, :2])).prod(dim=1)
    return inter / union - (hull - union) / hull


def loss(out: Tensor, tgt: dict[str, Tensor], giou_weight: float = 0.0) -> tuple[Tensor, dict[str, float]]:
    """Penalty-reduced focal loss (alpha 2, beta 4) + L1 on log size + L1 on offset, and
    with ``giou_weight`` > 0 a GIoU loss of the box at each drone's centre cell (it weighs
    the size errors of thin boxes as IoU does)."""
    logit = out[:, 0]
    gt = tgt["heat"]
    pos = gt.eq(1).float()
    p = torch.sigmoid(logit).clamp(1e-4, 1 - 1e-4)
    log_p, log_1p = F.logsigmoid(logit), F.logsigmoid(-logit)
    pos_loss = -(log_p * (1 - p) ** 2 * pos).sum()
    neg_loss = -(log_1p * p**2 * (1 - gt) ** 4 * (1 - pos)).sum()
    n = pos.sum().clamp(min=1)
    focal = (pos_loss + neg_loss) / n
    m = tgt["mask"][:, None]
    l1 = (F.l1_loss(out[:, 1:5], tgt["reg"], reduction="none") * m).sum(dim=(0, 2, 3)) / n
    size, offset = l1[:2].sum(), l1[2:].sum()
    total = focal + 0.5 * size + offset
    parts = {"focal": float(focal.detach()), "size": float(size.detach()), "offset": float(offset.detach())}
    if giou_weight > 0:
        b, y, x = torch.nonzero(tgt["mask"], as_tuple=True)
        if len(b):
            cells = torch.stack([x, y], dim=1).float()
            pred = boxes_at(out[b, 1:5, y, x], cells)
            true = boxes_at(tgt["reg"][b, :, y, x], cells)
            g = (1 - _giou(pred, true)).mean()
            total = total + giou_weight * g
            parts["giou"] = float(g.detach())
    return total, parts


_SAMPLER = None  # the sampler of a prefetching worker process (inherited through fork)


def _crops(sampler, seed: int, iteration: int, n: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """The ``n`` crops of an iteration: drawn from ``(seed, iteration)`` alone, so that a resumed
    or prefetched run draws what an uninterrupted one does."""
    rng = np.random.default_rng([seed, iteration])
    imgs, boxes = zip(*(sampler.sample(rng) for _ in range(n)))
    return np.stack(imgs), list(boxes)


def _worker_crops(seed: int, iteration: int, n: int) -> tuple[np.ndarray, list[np.ndarray]]:
    return _crops(_SAMPLER, seed, iteration, n)


def _set_sampler(sampler) -> None:
    global _SAMPLER
    _SAMPLER = sampler


class _Batches:
    """The iterations' crops, made ``workers`` iterations ahead in worker processes (0: here)."""

    def __init__(self, sampler, seed: int, n: int, workers: int) -> None:
        self.sampler, self.seed, self.n, self.pool, self.ahead = sampler, seed, n, None, {}
        if workers > 0:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            self.pool = ProcessPoolExecutor(workers, mp.get_context("fork"), initializer=_set_sampler,
                                            initargs=(sampler,))
            self.depth = 2 * workers

    def get(self, iteration: int, last: int) -> tuple[Tensor, dict[str, Tensor]]:
        if self.pool is None:
            imgs, boxes = _crops(self.sampler, self.seed, iteration, self.n)
        else:
            for k in range(iteration, min(iteration + self.depth, last)):
                if k not in self.ahead:
                    self.ahead[k] = self.pool.submit(_worker_crops, self.seed, k, self.n)
            imgs, boxes = self.ahead.pop(iteration).result()
        return _as_input(imgs), targets(boxes, self.sampler.crop)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)


LOG_COLUMNS = ["iteration", "loss", "focal", "size", "offset", "giou", "val_ap50"]


def train(
    data: str | Path | None,
    out: str | Path,
    config: TrainConfig | None = None,
    model_config: ModelConfig | None = None,
    progress: bool = True,
    resume: bool = True,
    stop_at: int | None = None,
    init: str | Path | None = None,
    composites=None,
) -> Path:
    """Train on ``data`` (a dataset folder) and on ``composites`` (a sampler of composited
    crops of ``config.crop`` px, e.g. ``synth_data.randomise.CompositeSampler``: ``sample(rng)``
    gives an RGB crop and its boxes), ``config.randomised`` of the crops (``data`` None: all);
    checkpoints and the final weights go to ``out`` (``checkpoint.pt``, ``detector.pt``,
    ``train_log.csv``); returns the weights' path. With ``stop_at``, stop after that
    iteration with a checkpoint (resume later); returns the checkpoint's path then.
    ``init``: start from these weights (a second schedule on a trained model) instead of
    from scratch; its training time adds to this run's."""
    cfg = config or TrainConfig()
    if data is None and (composites is None or cfg.randomised < 1):
        raise ValueError("training without a dataset needs composites and randomised = 1")
    if cfg.randomised > 0 and composites is None:
        raise ValueError(f"randomised = {cfg.randomised} needs a sampler of composites")
    if composites is not None and composites.crop != cfg.crop:
        raise ValueError(f"composites are {composites.crop} px crops, the training's {cfg.crop} px")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rendered = CropSampler(data, cfg.crop, cfg.p_object_crop, cfg.scale) if data is not None else None
    if rendered is None:
        sampler = composites
    elif composites is None or cfg.randomised == 0:
        sampler = rendered
    else:
        sampler = MixedSampler([rendered, composites], [1 - cfg.randomised, cfg.randomised])
    val = validation_set(composites or rendered, cfg.validation) if cfg.validation else None
    model = CenterNet(model_config)
    earlier_s = 0.0
    if init is not None:
        model, init_meta = load_weights(init)
        model.train()
        earlier_s = float(init_meta.get("train_seconds", 0.0))
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=cfg.lr, total_steps=cfg.iterations, pct_start=0.05
    )
    start = 0
    ckpt = out / "checkpoint.pt"
    if resume and ckpt.is_file():
        state = torch.load(ckpt, weights_only=False)  # our own file: optimiser and schedule state
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        start = state["iteration"]  # the sampler's state: each iteration's crops come from (seed, iteration)
        earlier_s = float(state.get("seconds", earlier_s))
    model = model.to(memory_format=torch.channels_last)  # ~1.5x faster convolutions on CPU
    model.train()
    bar = tqdm(
        range(start, cfg.iterations),
        desc="train",
        unit="it",
        disable=not progress,
        initial=start,
        total=cfg.iterations,
    )
    t0 = time.perf_counter()
    batches = _Batches(sampler, cfg.seed, cfg.batch, cfg.workers)
    try:
        history = []
        for it in bar:
            x, tgt = batches.get(it, cfg.iterations)
            total, parts = loss(model(x), tgt, cfg.giou)
            opt.zero_grad(set_to_none=True)
            total.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            sched.step()
            history.append({"iteration": it + 1, "loss": float(total.detach()), **parts})
            bar.set_postfix(loss=f"{history[-1]['loss']:.3f}")
            stopping = stop_at is not None and it + 1 >= stop_at
            if (it + 1) % cfg.checkpoint_every == 0 or it + 1 == cfg.iterations or stopping:
                tmp = ckpt.with_suffix(".partial")
                torch.save(
                    {
                        "model": model.state_dict(),
                        "optimizer": opt.state_dict(),
                        "scheduler": sched.state_dict(),
                        "iteration": it + 1,
                        "seconds": earlier_s + time.perf_counter() - t0,
                    },
                    tmp,
                )
                tmp.replace(ckpt)
                if val is not None:
                    history[-1]["val_ap50"] = validate(model, val)
                    bar.write(f"iteration {it + 1}: validation AP50 {history[-1]['val_ap50']:.3f}")
                log = out / "train_log.csv"
                rows = pd.DataFrame(history).reindex(columns=LOG_COLUMNS)
                rows.to_csv(log, mode="a", header=not log.exists(), index=False)
                history = []
            if stopping:
                return ckpt
        model = model.to(memory_format=torch.contiguous_format).eval()
        meta = {
            "train_config": {k: v for k, v in cfg.__dict__.items()},
            "data": str(data) if data is not None else None,
            "composites": str(getattr(composites, "source", composites)) if composites is not None else None,
            "train_seconds": earlier_s + time.perf_counter() - t0,  # resumed parts and ``init`` included
            "init": str(init) if init is not None else None,
        }
        return save_weights(model, out / "detector.pt", meta)
    finally:
        batches.close()
