"""The two renderers of a trace's steps: MuJoCo offscreen (``MujocoRenderer``) and PyBullet's
TinyRenderer (``BulletRenderer``, CPU, no GL; the trail is drawn on the image).

``MujocoRenderer`` needs an OpenGL context: unless ``MUJOCO_GL`` is set or a display exists,
making one picks ``osmesa`` or ``egl`` first (``choose_gl``) — nothing is set at import, so
importing this package changes no environment variable.
"""

from __future__ import annotations

import ctypes.util
import importlib
import os
from pathlib import Path

import mujoco
import numpy as np
from PIL import Image, ImageDraw

from hardware import widowx
from mjx_reach.errors import ConfigError
from mjx_reach.extras import require
from mjx_reach.model import MODEL_PATH, URDF_PATH
from mjx_reach.render.camera import Camera

BACKENDS = ("mujoco", "pybullet", "mjx")
TRAIL_RGBA = (1.0, 0.45, 0.0, 1.0)
GOAL_RGBA = (0.0, 1.0, 0.0, 1.0)  # the MJCF's goal_marker colour (opaque for TinyRenderer)
GOAL_RADIUS = 0.008
DEFAULT_CAMERA = Camera()


def choose_gl() -> str | None:
    """Pick MuJoCo's offscreen GL for a headless machine unless the user chose one (``MUJOCO_GL``)
    or a display exists: OSMesa where its library is installed and no NVIDIA GPU is, else EGL
    (GPU drivers and Mesa both provide it). Returns the choice in force. mujoco reads
    ``MUJOCO_GL`` when imported, so its GL-context module is loaded again after a new choice."""
    if "MUJOCO_GL" in os.environ or os.environ.get("DISPLAY"):
        return os.environ.get("MUJOCO_GL")
    osmesa = ctypes.util.find_library("OSMesa") and not Path("/dev/nvidia0").exists()
    os.environ["MUJOCO_GL"] = "osmesa" if osmesa else "egl"
    importlib.reload(importlib.import_module("mujoco.rendering.classic.gl_context"))
    return os.environ["MUJOCO_GL"]


def scene_model(fovy: float = 45.0) -> mujoco.MjModel:
    """The generated MJCF with a sky gradient and a brighter headlight, for pictures only."""
    spec = mujoco.MjSpec.from_file(str(MODEL_PATH))
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.75, 0.85, 0.95],
        rgb2=[0.2, 0.25, 0.3],
        width=64,
        height=64,
    )
    model = spec.compile()
    model.vis.global_.fovy = fovy
    model.vis.headlight.ambient[:] = 0.35
    model.vis.headlight.diffuse[:] = 0.5
    return model


class MujocoRenderer:
    """Offscreen MuJoCo frames of the generated MJCF, goal marker moved to the goal.

    Shadows are off: with OSMesa they cost twenty times the rest of a frame.
    """

    def __init__(self, width: int = 320, height: int = 240, camera: Camera = DEFAULT_CAMERA):
        gl = choose_gl()
        self.model = scene_model(camera.fovy)
        self.data = mujoco.MjData(self.model)
        self.width, self.height, self.camera = width, height, camera
        try:
            self._renderer = mujoco.Renderer(self.model, height, width)
        except Exception as exc:  # each GL backend fails its own way (FatalError, OpenGL errors)
            raise ConfigError(
                f"no OpenGL context for MuJoCo (MUJOCO_GL={gl!r}: {type(exc).__name__}): install "
                "OSMesa (`make osmesa`) or set MUJOCO_GL=egl (GPU or Mesa) before running"
            ) from exc
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._cam = mujoco.MjvCamera()
        self._cam.lookat[:] = camera.lookat
        self._cam.distance = camera.distance
        self._cam.azimuth = camera.azimuth
        self._cam.elevation = camera.elevation

    def frame(self, joints, goal, trail) -> np.ndarray:
        """RGB image (H, W, 3) of one step with the trail (points (n, 3)) drawn as lines."""
        set_pose(self.model, self.data, joints, goal)
        self._renderer.update_scene(self.data, camera=self._cam)
        add_trail(self._renderer.scene, trail)
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()


def set_pose(model: mujoco.MjModel, data: mujoco.MjData, joints, goal) -> None:
    """Set the arm (six joint values; both fingers follow the gripper) and the goal marker."""
    data.qpos[:5] = joints[:5]
    data.qpos[5:7] = min(float(joints[5]), float(model.jnt_range[5, 1]))
    data.mocap_pos[0] = goal
    mujoco.mj_kinematics(model, data)


def add_trail(scene: mujoco.MjvScene, trail, width: float = 3.0, spacing: float = 0.002) -> None:
    """Append lines (``width`` pixels) through the trail's points to a scene, as many as fit.

    Points closer than ``spacing`` to the last kept one are skipped: OSMesa pays for every geom
    (capsules cost a millisecond each, hence lines).
    """
    points = [np.asarray(trail[0], dtype=np.float64)] if len(trail) else []
    for point in np.asarray(trail, dtype=np.float64)[1:]:
        if np.linalg.norm(point - points[-1]) >= spacing:
            points.append(point)
    for a, b in zip(points[:-1], points[1:], strict=True):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            geom,
            mujoco.mjtGeom.mjGEOM_LINE,
            np.zeros(3),
            np.zeros(3),
            np.eye(3).ravel(),
            np.asarray(TRAIL_RGBA, dtype=np.float32),
        )
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        scene.ngeom += 1


class BulletRenderer:
    """PyBullet TinyRenderer frames of the generated URDF, with a floor and a goal sphere."""

    def __init__(self, width: int = 320, height: int = 240, camera: Camera = DEFAULT_CAMERA):
        require("pybullet", "rendering with --backend pybullet")
        import pybullet

        self._pb = pybullet
        self._client = c = pybullet.connect(pybullet.DIRECT)
        self.width, self.height, self.camera = width, height, camera
        self._robot = pybullet.loadURDF(str(URDF_PATH), useFixedBase=True, physicsClientId=c)
        infos = [
            pybullet.getJointInfo(self._robot, i, physicsClientId=c)
            for i in range(pybullet.getNumJoints(self._robot, physicsClientId=c))
        ]
        index = {info[1].decode(): info[0] for info in infos}
        self._dofs = [index[name] for name in widowx.ARM_JOINTS + widowx.GRIPPER_JOINTS]
        floor = pybullet.createVisualShape(
            pybullet.GEOM_BOX,
            halfExtents=[0.6, 0.6, 0.005],
            rgbaColor=[0.9, 0.9, 0.9, 1],
            physicsClientId=c,
        )
        pybullet.createMultiBody(
            baseVisualShapeIndex=floor, basePosition=[0, 0, -0.005], physicsClientId=c
        )
        sphere = pybullet.createVisualShape(
            pybullet.GEOM_SPHERE, radius=GOAL_RADIUS, rgbaColor=list(GOAL_RGBA), physicsClientId=c
        )
        self._goal = pybullet.createMultiBody(baseVisualShapeIndex=sphere, physicsClientId=c)
        eye, _, up = camera.frame()
        self._view = pybullet.computeViewMatrix(eye, camera.lookat, up, physicsClientId=c)
        self._proj = pybullet.computeProjectionMatrixFOV(
            camera.fovy, width / height, 0.01, 5.0, physicsClientId=c
        )

    def frame(self, joints, goal, trail) -> np.ndarray:
        """RGB image (H, W, 3) of one step, the trail drawn as a polyline on top."""
        pb, c = self._pb, self._client
        values = [*joints[:5], joints[5], joints[5]]
        for dof, value in zip(self._dofs, values, strict=True):
            pb.resetJointState(self._robot, dof, float(value), physicsClientId=c)
        pb.resetBasePositionAndOrientation(self._goal, list(goal), [0, 0, 0, 1], physicsClientId=c)
        _, _, rgba, _, _ = pb.getCameraImage(
            self.width,
            self.height,
            self._view,
            self._proj,
            renderer=pb.ER_TINY_RENDERER,
            physicsClientId=c,
        )
        image = np.reshape(np.asarray(rgba, dtype=np.uint8), (self.height, self.width, 4))
        if len(trail) < 2:
            return image[..., :3].copy()
        im = Image.fromarray(image[..., :3])
        pixels = self.camera.project(trail, self.width, self.height)
        colour = tuple(int(255 * v) for v in TRAIL_RGBA[:3])
        ImageDraw.Draw(im).line([tuple(p) for p in pixels], fill=colour, width=2)
        return np.asarray(im)

    def close(self) -> None:
        self._pb.disconnect(physicsClientId=self._client)


def make_renderer(
    backend: str, width: int = 320, height: int = 240, camera: Camera = DEFAULT_CAMERA
):
    """The renderer that draws a backend's traces (PyBullet's own for pybullet)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    cls = BulletRenderer if backend == "pybullet" else MujocoRenderer
    return cls(width, height, camera)
