"""Inference: the shipped ONNX model rates the sample points' completion levels (onnxruntime).

The model is a regression CNN: one patch (see ``patches``) in, one completion level (0..1) out.
Its ONNX metadata states the contract it was trained with; ``CompletionRater`` refuses a model
whose contract it does not speak, naming the file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ards.completion.patches import PatchSpec, extract_patches, to_input
from ards.drill_path import RADIUS_MM

MODEL_FORMAT = "ards.completion"
MODEL_VERSION = 1  # bump when the input contract (patch geometry, preprocessing) changes
INPUT_NAME = "patches"
OUTPUT_NAME = "level"


class CompletionModelError(ValueError):
    """The completion model is missing, unreadable or made for another input contract."""


def default_model_path() -> Path:
    """The model shipped with ARDS (next to this source file; the install is editable)."""
    return Path(__file__).resolve().parent / "model" / "completion.onnx"


@dataclass(frozen=True)
class ModelInfo:
    path: Path
    version: int
    spec: PatchSpec
    metadata: dict[str, str]


def model_metadata(spec: PatchSpec, extra: dict[str, str] | None = None) -> dict[str, str]:
    """The metadata a completion model carries (written by the training code)."""
    meta = {
        "ards.format": MODEL_FORMAT,
        "ards.version": str(MODEL_VERSION),
        "ards.patch_size": str(spec.size),
        "ards.patch_side_mm": repr(spec.side_mm),
        "ards.input": "float32 NCHW, BGR / 255, path along x, outward radial along +y",
        "ards.output": "completion level 0..1 per patch (regression)",
    }
    meta.update(extra or {})
    return meta


def _parse_metadata(path: Path, meta: dict[str, str]) -> tuple[int, PatchSpec]:
    if meta.get("ards.format") != MODEL_FORMAT:
        raise CompletionModelError(
            f"{path}: not an ARDS completion model (metadata ards.format = "
            f"{meta.get('ards.format')!r}, expected {MODEL_FORMAT!r})"
        )
    try:
        version = int(meta.get("ards.version", "?"))
    except ValueError:
        version = -1
    if version != MODEL_VERSION:
        raise CompletionModelError(
            f"{path}: model version {meta.get('ards.version')!r}, this ARDS needs version "
            f"{MODEL_VERSION} (retrain with `ards completion train`)"
        )
    try:
        if "ards.patch_side_mm" in meta:
            side_mm = float(meta["ards.patch_side_mm"])
        else:  # version 1 as first written: a share of the egg's r = 4 mm it was trained on
            side_mm = float(meta["ards.patch_side_over_radius"]) * RADIUS_MM
        spec = PatchSpec(int(meta["ards.patch_size"]), side_mm)
    except (KeyError, ValueError) as exc:
        raise CompletionModelError(f"{path}: bad patch metadata: {exc}") from None
    return version, spec


class CompletionRater:
    """Rates the completion level of each sample point from one overview frame.

    ``threads`` bounds onnxruntime's intra-op pool (the host has 2 cores shared with the
    stereo pipeline, so one or two).
    """

    def __init__(self, model_path: str | Path | None = None, threads: int = 2) -> None:
        import onnxruntime as ort

        path = Path(model_path) if model_path is not None else default_model_path()
        if not path.is_file():
            raise CompletionModelError(f"completion model {path} does not exist")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = max(1, int(threads))
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.log_severity_level = 3
        # No busy-waiting between runs: the 2 cores are shared with the stereo pipeline.
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        try:
            sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises several kinds for a bad file
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise CompletionModelError(f"{path}: not a loadable ONNX model ({reason})") from None
        meta = dict(sess.get_modelmeta().custom_metadata_map)
        version, spec = _parse_metadata(path, meta)
        inputs, outputs = sess.get_inputs(), sess.get_outputs()
        if len(inputs) != 1 or inputs[0].name != INPUT_NAME:
            raise CompletionModelError(
                f"{path}: expected one input {INPUT_NAME!r}, found {[i.name for i in inputs]}"
            )
        shape = list(inputs[0].shape)
        if len(shape) != 4 or shape[1:] != [3, spec.size, spec.size]:
            raise CompletionModelError(
                f"{path}: input shape {shape}, expected [N, 3, {spec.size}, {spec.size}] "
                "(as its metadata states)"
            )
        if inputs[0].type != "tensor(float)":
            raise CompletionModelError(f"{path}: input type {inputs[0].type}, expected float")
        if not outputs or outputs[0].name != OUTPUT_NAME:
            raise CompletionModelError(f"{path}: expected an output named {OUTPUT_NAME!r}")
        self._sess = sess
        self.info = ModelInfo(path, version, spec, meta)

    @property
    def spec(self) -> PatchSpec:
        return self.info.spec

    def rate_patches(self, patches: np.ndarray) -> np.ndarray:
        """Levels (N,) for uint8 patches (N, S, S, 3), one onnxruntime call."""
        x = to_input(patches)
        (y,) = self._sess.run([OUTPUT_NAME], {INPUT_NAME: x})
        return np.clip(np.asarray(y, dtype=np.float64).reshape(len(x)), 0.0, 1.0)

    def rate(
        self, image: np.ndarray, points_px: np.ndarray, radius_mm: float = RADIUS_MM
    ) -> np.ndarray:
        """Completion levels (N,) 0..1 of the sample points (N, 2) px in a BGR frame, on a
        path of ``radius_mm`` (the calibration's)."""
        return self.rate_patches(extract_patches(image, points_px, self.spec, radius_mm))
