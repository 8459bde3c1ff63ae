"""Running the detector on frames: boxes, scores and bounding-sphere positions.

``Detector`` runs the network with PyTorch or, from an exported ``.onnx`` file, with
onnxruntime (same outputs); either way the decoding and the localisation
(``detector.geometry``) are the same code. With a verifier (``detector.verify``, the bundled
one by default) the network's peaks are proposals: each is looked at again in a window of
its own scale, which scores it and gives its box; ``verifier=False`` reports the network's
own peaks and boxes (one stage).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from numpy.typing import NDArray

from detector import verify
from detector.geometry import sphere_covariance, sphere_position
from detector.model import CenterNet, decode
from detector.weights import load_weights
from uvdar.camera import CameraModel

PREDATOR_RADIUS = 0.5  # m: the built-in predator's bounding sphere (sim: predator.limits.radius)


@dataclass(frozen=True)
class Detections:
    """Detections of one frame, highest score first."""

    boxes: NDArray[np.float64]  # (n,4) x1 y1 x2 y2, COCO continuous pixel coordinates
    scores: NDArray[np.float64]  # (n,)
    positions: NDArray[np.float64]  # (n,3) bounding-sphere centres, camera frame (m); NaN without camera
    covariances: NDArray[np.float64]  # (n,3,3)

    def __len__(self) -> int:
        return len(self.scores)


def export_onnx(model: CenterNet, path: str | Path, opset: int = 17) -> Path:
    """Export ``model`` to ONNX (input ``image`` ``(B,3,H,W)`` in [0,1], output ``out``)."""
    path = Path(path)
    x = torch.rand(1, 3, 480, 752)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(
            model.eval(),
            (x,),
            str(path),
            dynamo=False,
            opset_version=opset,
            input_names=["image"],
            output_names=["out"],
            dynamic_axes={
                "image": {0: "batch", 2: "height", 3: "width"},
                "out": {0: "batch", 2: "rows", 3: "cols"},
            },
        )
    return path


def _blend(a: NDArray[np.float64], b: NDArray[np.float64], w: float) -> NDArray[np.float64]:
    """Boxes between ``a`` (weight ``1 - w``) and ``b`` (``w``): centres linearly, sizes
    geometrically."""
    ca, cb = (a[:, :2] + a[:, 2:]) / 2, (b[:, :2] + b[:, 2:]) / 2
    sa, sb = np.maximum(a[:, 2:] - a[:, :2], 1e-3), np.maximum(b[:, 2:] - b[:, :2], 1e-3)
    c, s = ca * (1 - w) + cb * w, sa ** (1 - w) * sb ** w
    return np.concatenate([c - s / 2, c + s / 2], axis=1)


class Detector:
    """The predator detector: ``weights`` (a ``.pt`` file, default the bundled one, or an
    exported ``.onnx``), a camera model for the localisation, the bounding-sphere radius;
    ``verifier``: a verifier file, None for the bundled one (if there is one), False for none.
    The first stage's peaks above ``proposal_threshold`` (at most ``proposals`` per frame) are
    the verifier's proposals; a detection's score is the geometric mean of the two stages'
    scores, the first's weighted by ``first_weight`` (0: the verifier's alone), and its box lies
    between the proposal's and the verifier's (``box_blend``: 1 the verifier's, 0 the
    proposal's; centres linearly, sizes geometrically)."""

    def __init__(
        self,
        weights: str | Path | None = None,
        camera: CameraModel | None = None,
        radius: float = PREDATOR_RADIUS,
        threshold: float | None = None,
        max_detections: int = 10,
        sigma_px: float = 1.0,
        threads: int | None = None,
        verifier: str | Path | bool | None = None,
        proposals: int = verify.PROPOSALS,
        proposal_threshold: float = verify.PROPOSAL_THRESHOLD,
        first_weight: float = 0.5,
        box_blend: float = 0.5,
    ) -> None:
        if radius <= 0:
            raise ValueError(f"radius must be positive, got {radius}")
        self.camera, self.radius = camera, radius
        self.max_detections, self.sigma_px = max_detections, sigma_px
        if threads is not None:
            torch.set_num_threads(threads)
        self.verifier, self.verifier_meta = None, {}
        if verifier is True:
            verifier = None
        if verifier is not False and (verifier is not None or verify.BUNDLED_VERIFIER.is_file()):
            self.verifier, self.verifier_meta = verify.load_verifier(verifier)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # TorchScript's deprecation notices
                self.verifier = torch.jit.freeze(torch.jit.script(self.verifier))
        self.backend = "torch"
        self._session = None
        if weights is not None and Path(weights).suffix == ".onnx":
            # With a verifier after it, onnxruntime's threads must not spin-wait for work once
            # the network has run: they would take the cores from the verifier.
            self._session = self._onnx_session(Path(weights), threads, spin=self.verifier is None)
            self.backend = "onnxruntime"
            self.meta: dict = {}
        else:
            self.model, self.meta = load_weights(weights)
            self.model = self.model.to(memory_format=torch.channels_last)
        self._traced: dict[tuple[int, ...], torch.jit.ScriptModule] = {}
        self.proposals, self.proposal_threshold = proposals, proposal_threshold
        if not 0 <= first_weight <= 1:
            raise ValueError(f"first_weight must lie in [0, 1], got {first_weight}")
        if not 0 <= box_blend <= 1:
            raise ValueError(f"box_blend must lie in [0, 1], got {box_blend}")
        self.first_weight, self.box_blend = first_weight, box_blend
        # The operating threshold: the caller's, else the one chosen for these stages (kept in
        # the verifier's or the weights' metadata, see ``detector.evaluate.choose_threshold``),
        # else 0.3.
        chosen = (self.verifier_meta if self.verifier is not None else self.meta).get("operating_threshold")
        self.threshold = float(threshold if threshold is not None else chosen if chosen is not None else 0.3)

    @staticmethod
    def _onnx_session(path: Path, threads: int | None, spin: bool = True):
        import onnxruntime as ort

        if not path.is_file():
            raise ValueError(f"{path}: no such ONNX file")
        opts = ort.SessionOptions()
        if threads is not None:
            opts.intra_op_num_threads = threads
        if not spin:
            opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        try:
            return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types for bad files
            raise ValueError(
                f"{path}: not a readable ONNX model ({str(exc).splitlines()[0][:120]})"
            ) from None

    def raw(self, images: NDArray[np.uint8]) -> torch.Tensor:
        """Network output ``(B,5,H/4,W/4)`` for ``(B,H,W,3)`` (or one ``(H,W,3)``) RGB frames."""
        imgs = np.asarray(images)
        if imgs.ndim == 3:
            imgs = imgs[None]
        if imgs.ndim != 4 or imgs.shape[-1] != 3:
            raise ValueError(f"frames must be (H,W,3) RGB, got shape {imgs.shape}")
        # HWC uint8 -> NCHW float in [0, 1] in one pass (OpenCV), several times faster than
        # permuting and scaling a tensor.
        blob = cv2.dnn.blobFromImages(list(imgs), scalefactor=1.0 / 255.0, swapRB=False, crop=False)
        if self._session is not None:
            return torch.from_numpy(self._session.run(None, {"image": blob})[0])
        # Channels-last (NHWC) tensors: oneDNN runs the depthwise convolutions about twice as
        # fast in that layout on CPU.
        x = torch.from_numpy(blob).contiguous(memory_format=torch.channels_last)
        with torch.inference_mode():
            # A traced, frozen graph (batch norm folded into the convolutions) per input shape:
            # together with the layout, 2-3 times the eager module's frames/s on 2 cores.
            key = tuple(x.shape)
            if key not in self._traced:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # tracing warns about the shape arithmetic
                    self._traced[key] = torch.jit.freeze(torch.jit.trace(self.model, x))
            return self._traced[key](x).contiguous()

    def detect(self, images: NDArray[np.uint8], threshold: float | None = None) -> list[Detections]:
        """Detections of each frame (see ``Detections``) scoring above ``threshold`` (default:
        the detector's)."""
        imgs = np.asarray(images)
        single = imgs.ndim == 3
        if self.camera is not None:
            h, w = imgs.shape[-3:-1]
            if (w, h) != (self.camera.width, self.camera.height):
                raise ValueError(
                    f"frames are {w}x{h} but the camera model is {self.camera.width}x{self.camera.height}"
                )
        out = []
        threshold = self.threshold if threshold is None else threshold
        batch = imgs if imgs.ndim == 4 else imgs[None]
        if self.verifier is None:
            found = decode(self.raw(imgs), k=self.max_detections, threshold=threshold)
        else:
            found = decode(self.raw(imgs), k=self.proposals, threshold=self.proposal_threshold)
        for img, d in zip(batch, found):
            d = d.numpy().astype(np.float64)
            boxes, scores = d[:, :4], d[:, 4]
            if self.verifier is not None:
                boxes, scores = self._verified(img, boxes, scores, threshold)
            if self.camera is not None and len(boxes):
                pos = sphere_position(boxes, self.radius, self.camera)
                cov = sphere_covariance(boxes, self.radius, self.camera, self.sigma_px)
            else:
                pos = np.full((len(boxes), 3), np.nan)
                cov = np.full((len(boxes), 3, 3), np.nan)
            out.append(Detections(boxes, scores, pos, cov))
        return out[:1] if single else out

    def _verified(self, image: NDArray[np.uint8], proposals: NDArray[np.float64], first: NDArray[np.float64],
                  threshold: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The verifier's boxes and scores of one frame's proposals (``first``: the first
        stage's scores): above ``threshold``, overlapping ones (IoU >= 0.5) merged into the
        best, at most ``max_detections``."""
        if not len(proposals):
            return np.zeros((0, 4)), np.zeros(0)
        windows = verify.windows_of(proposals)
        with torch.inference_mode():
            raw = self.verifier(verify.as_input(verify.crop_windows(image, windows))).numpy()
        raw = raw.astype(np.float64)
        scores = 1.0 / (1.0 + np.exp(-raw[:, 0]))
        if self.first_weight:
            scores = scores ** (1 - self.first_weight) * first ** self.first_weight
        boxes = verify.decode_boxes(windows, raw[:, 1:])
        if self.box_blend < 1:  # the verifier's box and the proposal's, blended (log size, centre)
            boxes = _blend(proposals, boxes, self.box_blend)
        keep = scores > threshold
        boxes, scores = boxes[keep], scores[keep]
        keep = verify.nms(boxes, scores)[: self.max_detections]
        return boxes[keep], scores[keep]
