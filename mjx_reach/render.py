"""Videos of policies: rendered rollouts, grids of MJX episodes, replays of robot logs.

An episode is first reduced to a ``Trace`` (joints and end effector at every step, and the goal):
from deterministic rollouts of an exported policy on the Gymnasium env (``mujoco`` or ``pybullet``
backend, no JAX code runs) or on the batched JAX env (``mjx``), or from a robot runner ``--log``
CSV. A renderer then draws each step with the goal marker at the goal and the end-effector trail,
and ``overlay`` stamps the step, the distance and the SPEC §4 success radii reached:

* ``MujocoRenderer``: ``mujoco.Renderer`` offscreen; ``MUJOCO_GL`` must be chosen before mujoco
  is first imported (``osmesa`` on CPU, ``egl`` on GPU). Without a display this module picks one
  when imported first; the trail is added to the scene as lines.
* ``BulletRenderer``: PyBullet's TinyRenderer (CPU, no GL); the trail is drawn on the image.

``view`` plays rollouts in the interactive MuJoCo viewer (needs a display; not tested in CI)::

    mjx-reach view runs/demo/seed_0/policy.npz --episodes 5
"""

from __future__ import annotations

import os
from pathlib import Path

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl" if Path("/dev/nvidia0").exists() else "osmesa"

import csv  # noqa: E402
import functools  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image, ImageDraw, ImageFont  # noqa: E402

from hardware import widowx  # noqa: E402
from hardware.observation import flatten  # noqa: E402
from hardware.policy import Policy, load_policy  # noqa: E402
from mjx_reach import task  # noqa: E402
from mjx_reach.model import MODEL_PATH, URDF_PATH  # noqa: E402

BACKENDS = ("mujoco", "pybullet", "mjx")
TRAIL_RGBA = (1.0, 0.45, 0.0, 1.0)
GOAL_RGBA = (0.0, 1.0, 0.0, 1.0)  # the MJCF's goal_marker colour (opaque for TinyRenderer)
GOAL_RADIUS = 0.008


@dataclass(frozen=True)
class Trace:
    """One episode to draw: joints (T+1, 6), end effector (T+1, 3), goal (3,)."""

    joints: np.ndarray
    ee: np.ndarray
    goal: np.ndarray
    steps: int  # the episode length the step counter shows
    label: str = ""

    @property
    def distance(self) -> np.ndarray:
        return np.linalg.norm(self.ee - self.goal, axis=-1)


@dataclass(frozen=True)
class Camera:
    """A look-at pinhole camera in MuJoCo's free-camera terms (degrees, metres)."""

    lookat: tuple[float, float, float] = (0.0, 0.0, 0.25)
    distance: float = 0.62
    azimuth: float = 135.0
    elevation: float = -22.0
    fovy: float = 45.0

    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eye position, forward and up unit vectors."""
        az, el = np.radians(self.azimuth), np.radians(self.elevation)
        forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
        return np.asarray(self.lookat) - self.distance * forward, forward, up

    def project(self, points, width: int, height: int) -> np.ndarray:
        """Pixel (column, row) of world points (..., 3)."""
        eye, forward, up = self.frame()
        return project(points, eye, forward, up, self.fovy, width, height)


def project(points, eye, forward, up, fovy: float, width: int, height: int) -> np.ndarray:
    """Pinhole projection of world points (..., 3) to pixel (column, row); fovy is vertical."""
    v = np.asarray(points, dtype=np.float64) - eye
    right = np.cross(forward, up)
    z = v @ forward
    t = np.tan(np.radians(fovy) / 2.0) * z
    col = (1.0 + (v @ right) / (t * width / height)) * width / 2.0
    row = (1.0 - (v @ up) / t) * height / 2.0
    return np.stack([col, row], axis=-1)


def env_options(policy: Policy) -> dict:
    """The ReachConfig options a policy was trained with (its file's env settings)."""
    names = task.ReachConfig.option_names()
    options = {k: v for k, v in policy.env.items() if k in names}
    options["fixed_goal"] = tuple(options.get("fixed_goal", widowx.FIXED_GOAL))
    return options


def draw_goals(policy: Policy, episodes: int, seed: int) -> np.ndarray:
    """Goals (episodes, 3): the fixed goal, or uniform draws in the goal region."""
    options = env_options(policy)
    if options.get("goal") == "fixed":
        return np.tile(np.asarray(options["fixed_goal"]), (episodes, 1))
    return np.random.default_rng(seed).uniform(task.GOAL_LOW, task.GOAL_HIGH, (episodes, 3))


def _paper(obs) -> np.ndarray:
    """The ``[ee, joints]`` part every observation layout starts with."""
    return np.asarray(obs["observation"] if isinstance(obs, dict) else obs)[..., :9]


def rollouts(policy: Policy, goals, backend: str = "mujoco", max_steps: int | None = None):
    """Deterministic episodes of ``policy`` towards each goal on the MuJoCo C / PyBullet env."""
    from mjx_reach.gym_env import make_env

    env = make_env(policy.env["name"], backend, **env_options(policy))
    steps = max_steps or env.config.episode_length
    traces = []
    try:
        for goal in np.asarray(goals, dtype=np.float32):
            obs, _ = env.reset(options={"goal": goal})
            papers = [_paper(obs)]
            for _ in range(steps):
                obs, _, terminated, truncated, _ = env.step(policy.act(flatten(obs)))
                papers.append(_paper(obs))
                if terminated or truncated:
                    break
            p = np.asarray(papers, dtype=np.float64)
            traces.append(
                Trace(
                    p[:, 3:9], p[:, :3], goal.astype(np.float64), env.config.episode_length, backend
                )
            )
    finally:
        env.close()
    return traces


def jax_rollouts(policy: Policy, episodes: int, seed: int = 0, max_steps: int | None = None):
    """``episodes`` parallel episodes of the batched JAX env (goals drawn by the env).

    Episodes that end early (0.5 mm) hold their last pose, so all traces have one length.
    """
    import jax

    import mjx_reach

    env = mjx_reach.make(policy.env["name"], **env_options(policy))
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(seed), episodes))
    step = jax.jit(jax.vmap(env.step))
    papers = [_paper(jax.device_get(state.obs))]
    alive = np.ones((episodes, 1), dtype=bool)
    for _ in range(max_steps or env.config.episode_length):
        state = step(state, policy.act(flatten(jax.device_get(state.obs))).astype(np.float32))
        papers.append(np.where(alive, _paper(jax.device_get(state.obs)), papers[-1]))
        alive &= np.asarray(state.done)[:, None] == 0
    p = np.asarray(papers, dtype=np.float64)  # (T+1, E, 9)
    goals = np.asarray(state.info["goal"], dtype=np.float64)
    return [
        Trace(p[:, i, 3:9], p[:, i, :3], goals[i], env.config.episode_length, "mjx")
        for i in range(episodes)
    ]


def read_log(path) -> Trace:
    """One episode of the robot runner's ``--log`` CSV (``episode_NNN.csv``) as a trace."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} has no rows")
    episodes = {row["episode"] for row in rows}
    if len(episodes) > 1:
        raise ValueError(f"{path} holds episodes {sorted(episodes)}; pass one episode's file")

    def columns(names):
        return np.array([[float(row[n]) for n in names] for row in rows])

    joints = columns([f"q_{name}" for name in widowx.ACTUATED])
    ee = columns(["ee_x", "ee_y", "ee_z"])
    goal = columns(["goal_x", "goal_y", "goal_z"])[0]
    return Trace(joints, ee, goal, len(rows) - 1, "real arm")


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

    def __init__(self, width: int = 320, height: int = 240, camera: Camera = Camera()):
        self.model = scene_model(camera.fovy)
        self.data = mujoco.MjData(self.model)
        self.width, self.height, self.camera = width, height, camera
        try:
            self._renderer = mujoco.Renderer(self.model, height, width)
        except mujoco.FatalError as exc:
            raise RuntimeError(
                f"no OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}): set MUJOCO_GL="
                "osmesa (CPU, Debian package libosmesa6) or egl (GPU) before mujoco is imported"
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

    def __init__(self, width: int = 320, height: int = 240, camera: Camera = Camera()):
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


def make_renderer(backend: str, width: int = 320, height: int = 240, camera: Camera = Camera()):
    """The renderer that draws a backend's traces (PyBullet's own for pybullet)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    cls = BulletRenderer if backend == "pybullet" else MujocoRenderer
    return cls(width, height, camera)


@functools.lru_cache(maxsize=8)
def _font(size: int):
    return ImageFont.load_default(size=size)


def overlay(
    image: np.ndarray, step: int, steps: int, distance: float, label: str = ""
) -> np.ndarray:
    """The image with step, distance and the success radii (green where reached) stamped on."""
    im = Image.fromarray(image)
    draw = ImageDraw.Draw(im, "RGBA")
    size = max(8, im.height // 18)
    font = _font(size)
    draw.rectangle([0, 0, im.width, 2 * size + 8], fill=(0, 0, 0, 150))
    draw.text(
        (4, 2), f"step {step}/{steps}   d = {distance * 1000:.1f} mm", fill="white", font=font
    )
    if label:
        draw.text((im.width - 4, 2), label, fill="white", font=font, anchor="ra")
    x = 4
    for radius in widowx.SUCCESS_THRESHOLDS:
        text = f"{radius * 1000:g}"
        width = draw.textlength(text, font=font) + 6
        reached = distance <= radius
        draw.rectangle(
            [x, size + 5, x + width, 2 * size + 6],
            fill=(0, 170, 0, 255) if reached else (90, 90, 90, 255),
        )
        draw.text((x + 3, size + 5), text, fill="white", font=font)
        x += width + 3
    draw.text((x + 2, size + 5), "mm", fill="white", font=font)
    return np.asarray(im)


def render_trace(renderer, trace: Trace, stride: int = 1) -> list[np.ndarray]:
    """Overlaid frames of every ``stride``-th step of a trace (the last step always)."""
    distance = trace.distance
    last = len(trace.ee) - 1
    steps = sorted({*range(0, last + 1, stride), last})
    frames = []
    for t in steps:
        image = renderer.frame(trace.joints[t], trace.goal, trace.ee[: t + 1])
        frames.append(overlay(image, t, trace.steps, float(distance[t]), trace.label))
    return frames


def tile(videos: list[list[np.ndarray]], cols: int) -> list[np.ndarray]:
    """Videos of equal frame size tiled into a grid; short ones hold their last frame."""
    length = max(len(v) for v in videos)
    h, w, _ = videos[0][0].shape
    rows = -(-len(videos) // cols)
    frames = []
    for t in range(length):
        canvas = np.zeros((rows * h, cols * w, 3), dtype=np.uint8)
        for i, video in enumerate(videos):
            r, c = divmod(i, cols)
            canvas[r * h : (r + 1) * h, c * w : (c + 1) * w] = video[min(t, len(video) - 1)]
        frames.append(canvas)
    return frames


def write_video(path, frames: list[np.ndarray], fps: float = 10.0) -> Path:
    """Write frames to ``.mp4`` (H.264 through imageio-ffmpeg) or ``.gif`` (looping)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        images = [Image.fromarray(f) for f in frames]
        images[0].save(
            path,
            save_all=True,
            append_images=images[1:],
            loop=0,
            duration=round(1000 / fps),
            optimize=True,
        )
        return path
    import imageio.v2 as imageio

    with warnings.catch_warnings():  # JAX warns of any fork; ffmpeg's fork execs at once
        warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
        with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
            for frame in frames:
                w.append_data(frame)
    return path


def render_policy(
    policy_path,
    out_dir,
    episodes: int = 4,
    seed: int = 0,
    backend: str = "mujoco",
    grid: int = 0,
    size=(320, 240),
    gif: bool = True,
    max_steps: int | None = None,
) -> list[Path]:
    """Episode videos (MP4, and GIF) of a policy file, and a grid video of ``grid`` MJX episodes.

    Files are named after the policy's seed directory (``seed_0_episode_1.mp4``, ``..._grid.mp4``).
    A fixed-goal policy's episodes are all alike: it gets one.
    """
    policy = load_policy(policy_path)
    if policy.env.get("goal") == "fixed":
        episodes = 1
    stem = Path(policy_path).parent.name
    out_dir = Path(out_dir)
    if backend == "mjx":
        traces = jax_rollouts(policy, episodes, seed, max_steps)
    else:
        traces = rollouts(policy, draw_goals(policy, episodes, seed), backend, max_steps)
    written = []
    renderer = make_renderer(backend, *size)
    try:
        for i, trace in enumerate(traces):
            frames = render_trace(renderer, trace)
            for suffix in (".mp4", ".gif") if gif else (".mp4",):
                written.append(write_video(out_dir / f"{stem}_episode_{i}{suffix}", frames))
    finally:
        renderer.close()
    if grid:
        written.append(
            render_grid(policy, out_dir / f"{stem}_grid.mp4", grid, seed, size, max_steps)
        )
    return written


def render_grid(
    policy: Policy,
    path,
    episodes: int = 16,
    seed: int = 0,
    size=(320, 240),
    max_steps: int | None = None,
) -> Path:
    """One video of ``episodes`` parallel MJX episodes, tiled (tiles of half ``size``)."""
    traces = jax_rollouts(policy, episodes, seed, max_steps)
    renderer = MujocoRenderer(size[0] // 2, size[1] // 2)
    try:
        videos = [render_trace(renderer, trace) for trace in traces]
    finally:
        renderer.close()
    return write_video(path, tile(videos, cols=int(np.ceil(np.sqrt(episodes)))))


def render_replay(log_path, out_dir, policy_path=None, size=(320, 240)) -> list[Path]:
    """A robot log replayed in MuJoCo; with a policy, side by side with its simulated twin
    (the same policy from the reset pose towards the log's goal on the MuJoCo C env)."""
    log = read_log(log_path)
    traces = [log]
    if policy_path is not None:
        policy = load_policy(policy_path)
        traces += rollouts(policy, [log.goal], "mujoco")
        traces[-1] = replace(traces[-1], label="simulation")
    renderer = MujocoRenderer(*size)
    try:
        videos = [render_trace(renderer, trace) for trace in traces]
    finally:
        renderer.close()
    frames = tile(videos, cols=len(videos))
    stem = Path(log_path).stem + ("_vs_sim" if policy_path is not None else "_replay")
    return [write_video(Path(out_dir) / f"{stem}{suffix}", frames) for suffix in (".mp4", ".gif")]


def cli(args) -> int:
    """``mjx-reach render``: episode videos of a run's policy (or a file's), or a log replay."""
    if args.backend not in BACKENDS:
        raise ValueError(f"unknown backend {args.backend!r}; choose one of {BACKENDS}")
    policy = args.policy
    if policy is None and args.run:
        policy = args.runs_dir / args.run / f"seed_{args.seed}" / "policy.npz"
    if policy is None and args.replay is None:
        raise ValueError("pass --run NAME, --policy FILE or --replay LOG.csv")
    if args.out is not None:
        out = args.out
    elif args.run:
        out = args.runs_dir / args.run / "render"
    else:
        out = Path(args.replay or policy).parent / "render"
    if args.replay is not None:
        written = render_replay(args.replay, out, policy)
    else:
        written = render_policy(
            policy, out, args.episodes, args.goal_seed, args.backend, args.grid, gif=not args.no_gif
        )
    print("\n".join(map(str, written)))
    return 0


def view(policy_path, episodes: int = 10, seed: int = 0) -> None:
    """Play deterministic MuJoCo C rollouts of a policy in the interactive viewer at the control
    rate (a new goal each episode, the trail drawn in ``user_scn``); close the window to stop."""
    import mujoco.viewer

    policy = load_policy(policy_path)
    model = scene_model()
    data = mujoco.MjData(model)
    dt = float(policy.env.get("ctrl_dt", widowx.CONTROL_DT))
    with mujoco.viewer.launch_passive(model, data) as viewer:
        for goal in draw_goals(policy, episodes, seed):
            (trace,) = rollouts(policy, [goal], "mujoco")
            for t in range(len(trace.ee)):
                if not viewer.is_running():
                    return
                set_pose(model, data, trace.joints[t], trace.goal)
                with viewer.lock():
                    viewer.user_scn.ngeom = 0
                    add_trail(viewer.user_scn, trace.ee[: t + 1])
                viewer.sync()
                time.sleep(dt)
