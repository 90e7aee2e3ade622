"""Writes the small ONNX fixtures the completion tests use for mismatched models (needs onnx).

    .venv/bin/python tests/data/completion/make_fixtures.py

Each model maps patches to a level by a global average (a valid graph); what differs is the
contract: the input shape or the metadata.
"""

from __future__ import annotations

from pathlib import Path

import onnx
from onnx import TensorProto, helper

HERE = Path(__file__).resolve().parent


def tiny_model(size: int, meta: dict[str, str]) -> onnx.ModelProto:
    x = helper.make_tensor_value_info("patches", TensorProto.FLOAT, ["n", 3, size, size])
    y = helper.make_tensor_value_info("level", TensorProto.FLOAT, ["n", 1])
    nodes = [
        helper.make_node("GlobalAveragePool", ["patches"], ["pooled"]),
        helper.make_node("ReduceMean", ["pooled"], ["m"], axes=[1, 2, 3], keepdims=0),
        helper.make_node("Unsqueeze", ["m", "axes"], ["level"]),
    ]
    axes = helper.make_tensor("axes", TensorProto.INT64, [1], [1])
    graph = helper.make_graph(nodes, "fixture", [x], [y], initializer=[axes])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    for k, v in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(model)
    return model


def meta(version: str = "1", size: int = 32) -> dict[str, str]:
    return {
        "ards.format": "ards.completion",
        "ards.version": version,
        "ards.patch_size": str(size),
        "ards.patch_side_over_radius": "0.4",
    }


if __name__ == "__main__":
    fixtures = {
        "wrong_version.onnx": tiny_model(32, meta(version="99")),
        "wrong_shape.onnx": tiny_model(24, meta(size=32)),  # metadata says 32, graph takes 24
        "no_metadata.onnx": tiny_model(32, {}),
        "mean_level.onnx": tiny_model(32, meta()),  # a valid contract: level = mean brightness
    }
    for name, model in fixtures.items():
        onnx.save(model, str(HERE / name))
        print("wrote", HERE / name)
