"""Animated USD playback of an evaluated clip: the simulated humanoid, coloured per frame by
its number of active experts (as FARM's cartwheel figure), beside the reference as a
translucent ghost. Z-up, metres, 30 time samples per second; opens in usdview or Omniverse."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from farm_warp import skeleton as sk
from farm_warp.evaluation.plots import EXPERT_COLOURS
from farm_warp.evaluation.rollout import ClipResult
from farm_warp.utils.io import atomic_path

FPS = 30
GHOST_COLOUR = (0.75, 0.78, 0.82)
GHOST_OPACITY = 0.3


def _rgb(hex_colour: str) -> tuple[float, float, float]:
    h = hex_colour.lstrip("#")
    r, g, b = (int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4))
    return r, g, b


def _segment_orient(direction: np.ndarray):
    """Quaternion (Gf.Quatf) turning +z onto ``direction``."""
    from pxr import Gf

    d = direction / max(np.linalg.norm(direction), 1e-9)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    s = np.linalg.norm(axis)
    if s < 1e-9:
        return Gf.Quatf(1.0, 0.0, 0.0, 0.0) if d[2] > 0 else Gf.Quatf(0.0, 1.0, 0.0, 0.0)
    angle = np.arctan2(s, np.dot(z, d))
    axis = axis / s * np.sin(angle / 2)
    return Gf.Quatf(float(np.cos(angle / 2)), float(axis[0]), float(axis[1]), float(axis[2]))


def _add_body_shapes(stage, body_path: str, body: str) -> list:
    from pxr import Gf, UsdGeom

    gprims = []
    if body in sk.CAPSULE_CHILD:
        a, b = sk.capsule_fromto(body)
        xf = UsdGeom.Xform.Define(stage, f"{body_path}/capsule")
        xf.AddTranslateOp().Set(Gf.Vec3d(*((a + b) / 2).tolist()))
        xf.AddOrientOp().Set(_segment_orient(b - a))
        cap = UsdGeom.Capsule.Define(stage, f"{body_path}/capsule/geom")
        cap.GetAxisAttr().Set(UsdGeom.Tokens.z)
        cap.GetHeightAttr().Set(float(np.linalg.norm(b - a)))
        cap.GetRadiusAttr().Set(float(sk.CAPSULE_RADIUS[body]))
        gprims.append(cap)
    if body in sk.BOXES:
        centre, half = sk.BOXES[body]
        cube = UsdGeom.Cube.Define(stage, f"{body_path}/box")
        cube.GetSizeAttr().Set(2.0)
        cube.AddTranslateOp().Set(Gf.Vec3d(*centre))
        cube.AddScaleOp().Set(Gf.Vec3f(*half))
        gprims.append(cube)
    return gprims


def _add_humanoid(stage, root: str, pos: np.ndarray, quat: np.ndarray, colours, opacity: float | None) -> None:
    """pos (T, 24, 3), quat (T, 24, 4 xyzw); colours: one RGB per frame, or a single RGB."""
    from pxr import Gf, UsdGeom, Vt

    UsdGeom.Xform.Define(stage, root)
    per_frame = isinstance(colours, list)
    for b, body in enumerate(sk.BODY_NAMES):
        path = f"{root}/{body}"
        xf = UsdGeom.Xform.Define(stage, path)
        translate, orient = xf.AddTranslateOp(), xf.AddOrientOp()
        for t in range(pos.shape[0]):
            x, y, z, w = (float(v) for v in quat[t, b])
            translate.Set(Gf.Vec3d(*pos[t, b].astype(float).tolist()), t)
            orient.Set(Gf.Quatf(w, x, y, z), t)
        for gprim in _add_body_shapes(stage, path, body):
            colour_attr = gprim.CreateDisplayColorAttr()
            if per_frame:
                for t, c in enumerate(colours):
                    colour_attr.Set(Vt.Vec3fArray([Gf.Vec3f(*c)]), t)
            else:
                colour_attr.Set(Vt.Vec3fArray([Gf.Vec3f(*colours)]))
            if opacity is not None:
                gprim.CreateDisplayOpacityAttr().Set(Vt.FloatArray([opacity]))


def export_clip(result: ClipResult, path: Path) -> Path:
    """Write ``path`` (.usda) from a recorded ClipResult (see evaluate_clips(record=...))."""
    from pxr import Gf, Usd, UsdGeom, Vt

    tr = result.trace
    if not tr or "sim_pos" not in tr:
        raise ValueError(f"clip {result.name} was not recorded; pass its name in record=")
    frames = tr["sim_pos"].shape[0]
    path = Path(path)
    with atomic_path(path, suffix=".usda") as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(FPS)
        stage.SetFramesPerSecond(FPS)
        stage.SetStartTimeCode(0)
        stage.SetEndTimeCode(frames - 1)
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        world.GetPrim().SetCustomDataByKey("farm_warp:clip", result.name)
        world.GetPrim().SetCustomDataByKey("farm_warp:success", bool(result.success))
        experts = np.concatenate([[0], np.asarray(tr.get("route", np.zeros(frames - 1)), dtype=int)])[:frames]
        colours = [_rgb(EXPERT_COLOURS[min(int(k), len(EXPERT_COLOURS) - 1)]) for k in experts]
        _add_humanoid(stage, "/World/Simulated", tr["sim_pos"], tr["sim_quat"], colours, None)
        _add_humanoid(stage, "/World/Reference", tr["ref_pos"], tr["ref_quat"], GHOST_COLOUR, GHOST_OPACITY)
        ground = UsdGeom.Mesh.Define(stage, "/World/Ground")
        s = 20.0
        ground.GetPointsAttr().Set(
            Vt.Vec3fArray([Gf.Vec3f(-s, -s, 0), Gf.Vec3f(s, -s, 0), Gf.Vec3f(s, s, 0), Gf.Vec3f(-s, s, 0)])
        )
        ground.GetFaceVertexCountsAttr().Set(Vt.IntArray([4]))
        ground.GetFaceVertexIndicesAttr().Set(Vt.IntArray([0, 1, 2, 3]))
        ground.CreateDisplayColorAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0.3, 0.35, 0.4)]))
        stage.GetRootLayer().documentation = (
            f"farm_warp evaluation of {result.name}: simulated humanoid coloured by active experts "
            f"(0: blue, 1: orange, 2: red), reference as a ghost."
        )
        stage.GetRootLayer().Save()
    return path
