"""A small glTF evaluator for the tests: the world positions of every mesh of a .glb, at rest or
at a keyframe of its first animation (morph weights, then the node transforms), read with
`afm.glb.Document` and numpy alone, as a consumer would compute them."""

from __future__ import annotations

import numpy as np

from afm.glb import Document


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


class Scene:
    def __init__(self, path) -> None:
        self.doc = Document.read(path)
        self.nodes = self.doc.json["nodes"]
        self.parent = {c: i for i, n in enumerate(self.nodes) for c in n.get("children", [])}
        animations = self.doc.json.get("animations", [])
        self.animation = animations[0] if animations else None

    @property
    def frames(self) -> int:
        if self.animation is None:
            return 0
        return len(self.doc.accessor(self.animation["samplers"][0]["input"]))

    def _animated(self, frame: int | None) -> dict[tuple[int, str], np.ndarray]:
        if frame is None or self.animation is None:
            return {}
        out = {}
        samplers = self.animation["samplers"]
        for channel in self.animation["channels"]:
            sampler = samplers[channel["sampler"]]
            output = self.doc.accessor(sampler["output"])
            count = len(self.doc.accessor(sampler["input"]))
            target = channel["target"]
            rows = output.reshape(count, -1)
            out[(target["node"], target["path"])] = rows[frame]
        return out

    def _local(self, index: int, animated) -> np.ndarray:
        node = self.nodes[index]
        m = np.eye(4)
        if "matrix" in node:
            return np.array(node["matrix"], float).reshape(4, 4).T
        t = animated.get((index, "translation"), node.get("translation", [0, 0, 0]))
        r = animated.get((index, "rotation"), node.get("rotation", [0, 0, 0, 1]))
        s = animated.get((index, "scale"), node.get("scale", [1, 1, 1]))
        m[:3, :3] = quaternion_matrix(np.asarray(r, float)) * np.asarray(s, float)
        m[:3, 3] = t
        return m

    def world(self, index: int, animated) -> np.ndarray:
        m = self._local(index, animated)
        while index in self.parent:
            index = self.parent[index]
            m = self._local(index, animated) @ m
        return m

    def target_names(self, mesh: int) -> list[str]:
        return self.doc.json["meshes"][mesh].get("extras", {}).get("targetNames", [])

    def morph(self, mesh: int, weights: np.ndarray | None) -> np.ndarray:
        """(V, 3) local positions of ``mesh`` at ``weights`` (its rest weights when None)."""
        primitive = self.doc.json["meshes"][mesh]["primitives"][0]
        positions = self.doc.accessor(primitive["attributes"]["POSITION"]).astype(np.float64)
        targets = primitive.get("targets", [])
        if weights is None:
            weights = self.doc.json["meshes"][mesh].get("weights", [0.0] * len(targets))
        for w, target in zip(weights, targets, strict=True):
            if w:
                positions = positions + w * self.doc.accessor(target["POSITION"])
        return positions

    def target(self, mesh: int, k: int) -> np.ndarray:
        """(V, 3) displacement of target ``k`` of ``mesh`` (local units)."""
        primitive = self.doc.json["meshes"][mesh]["primitives"][0]
        return self.doc.accessor(primitive["targets"][k]["POSITION"]).astype(np.float64)

    def positions(self, frame: int | None = None) -> dict[str, np.ndarray]:
        """Mesh node name -> (V, 3) world positions, at rest or at keyframe ``frame``."""
        animated = self._animated(frame)
        out = {}
        for index, node in enumerate(self.nodes):
            if "mesh" not in node:
                continue
            weights = animated.get((index, "weights"))
            local = self.morph(node["mesh"], weights)
            m = self.world(index, animated)
            out[node["name"]] = local @ m[:3, :3].T + m[:3, 3]
        return out
