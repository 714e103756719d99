"""The humanoid's collision geoms as triangle meshes, per body, read from the MJCF the simulator
loads (so the viewer draws the model that is simulated, not a stand-in)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from farm_warp import skeleton as sk


@dataclass(frozen=True)
class GeomMesh:
    body: int  # index into skeleton.BODY_NAMES
    vertices: np.ndarray  # (V, 3) float32, in the geom's frame
    faces: np.ndarray  # (F, 3) int32
    position: np.ndarray  # (3,) the geom in its body's frame
    wxyz: np.ndarray  # (4,)


def capsule(radius: float, half_length: float, segments: int = 16, rings: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """A capsule along z: a cylinder of ``2 * half_length`` capped by hemispheres."""
    rows = []
    for cap, sign in ((range(rings, -1, -1), -1.0), (range(rings + 1), 1.0)):  # bottom cap up, then top cap up
        for r in cap:
            phi = 0.5 * np.pi * r / rings
            z = sign * (half_length + radius * np.sin(phi))
            rows.append((radius * np.cos(phi), z))
    theta = 2 * np.pi * np.arange(segments) / segments
    vertices = np.array([(rr * np.cos(t), rr * np.sin(t), z) for rr, z in rows for t in theta], dtype=np.float32)
    faces = []
    for i in range(len(rows) - 1):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, b, d), (a, d, c)]
    return vertices, np.asarray(faces, dtype=np.int32)


def box(half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A box of half extents ``half``."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float32) * half
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [(a, b, c) for a, b, c, _ in quads] + [(a, c, d) for a, _, c, d in quads]
    return corners.astype(np.float32), np.asarray(faces, dtype=np.int32)


def humanoid_geoms(xml: Path | None = None) -> list[GeomMesh]:
    """Every capsule, box and sphere of the humanoid's bodies (the ground plane left out)."""
    import mujoco

    from farm_warp.articulation.humanoid import ASSET

    model = mujoco.MjModel.from_xml_path(str(xml or ASSET))
    index = {name: i for i, name in enumerate(sk.BODY_NAMES)}
    out = []
    for g in range(model.ngeom):
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g]))
        if body not in index:
            continue
        kind, size = int(model.geom_type[g]), model.geom_size[g]
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            v, f = capsule(float(size[0]), float(size[1]))
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            v, f = box(size[:3])
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            v, f = capsule(float(size[0]), 0.0)
        else:
            raise ValueError(f"{xml or ASSET}: geom {g} of body {body} has a type the viewer cannot draw ({kind})")
        out.append(GeomMesh(index[body], v, f, model.geom_pos[g].astype(np.float32), model.geom_quat[g].copy()))
    return out
