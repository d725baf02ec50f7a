"""How a replay draws an env copy: Rerun scenes built from what its env family declares
(unified.envs.base.scene_spec: an image, a cart and pole, a MuJoCo model)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Callable, Optional

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from torchrl.envs import EnvBase

from unified.envs.base import CartPoleSceneSpec, ImageSceneSpec, MujocoSceneSpec, scene_spec


class Scene(ABC):
    """How one env copy is drawn: `snapshot()` captures its state now (cheap numpy copies),
    `draw` logs a snapshot, `log_static` what never moves, `view` the view that shows it."""

    survives_done = True  # False: the env resets itself when an episode ends (gymnasium autoreset)

    @abstractmethod
    def snapshot(self) -> Any:
        """The env copy's state now, to draw later."""

    def log_static(self, rec: rr.RecordingStream, path: str) -> None:
        pass

    @abstractmethod
    def draw(self, rec: rr.RecordingStream, path: str, snapshot: Any) -> None:
        """Logs one snapshot under `path`."""

    def view(self, path: str) -> rrb.View:
        return rrb.Spatial2DView(origin=path, name="Scene")


class ImageScene(Scene):
    """An env that draws itself (Catch, Driving): its `render(0)` image, HxWx3 uint8."""

    def __init__(self, render: Callable[[], np.ndarray]):
        self.render = render

    def snapshot(self) -> np.ndarray:
        return np.asarray(self.render())

    def draw(self, rec, path, snapshot) -> None:
        rec.log(f"{path}/image", rr.Image(snapshot))


class CartPoleScene(Scene):
    """Cart and pole as 2D shapes, in metres (y down, as 2D views have it)."""

    CART_HALF = (0.25, 0.125)

    def __init__(
        self,
        state: Callable[[], tuple[float, float]],
        half_length: float,
        x_threshold: float,
        survives_done: bool = True,
    ):
        self.state, self.pole = state, 2 * half_length
        self.x_threshold, self.survives_done = x_threshold, survives_done

    def snapshot(self) -> tuple[float, float]:
        x, theta = self.state()
        return float(x), float(theta)

    def log_static(self, rec, path) -> None:
        ground, edge = self.CART_HALF[1], self.x_threshold
        rec.log(
            f"{path}/track",
            rr.LineStrips2D([[[-edge - 0.5, ground], [edge + 0.5, ground]]], radii=0.01, colors=[(90, 90, 90)]),
            static=True,
        )
        rec.log(
            f"{path}/limits",
            rr.LineStrips2D(
                [[[-edge, ground], [-edge, ground - 0.3]], [[edge, ground], [edge, ground - 0.3]]],
                radii=0.01,
                colors=[(200, 60, 50)],
                labels=["x limit", "x limit"],
            ),
            static=True,
        )

    def draw(self, rec, path, snapshot) -> None:
        x, theta = snapshot
        axle = (x, -self.CART_HALF[1])
        tip = (x + self.pole * np.sin(theta), -self.CART_HALF[1] - self.pole * np.cos(theta))
        rec.log(f"{path}/cart", rr.Boxes2D(centers=[(x, 0.0)], half_sizes=[self.CART_HALF], colors=[(40, 40, 40)]))
        rec.log(f"{path}/pole", rr.LineStrips2D([[axle, tip]], radii=0.03, colors=[(200, 130, 70)]))

    def view(self, path: str) -> rrb.View:
        reach = self.x_threshold + 0.6
        bounds = rrb.VisualBounds2D(x_range=[-reach, reach], y_range=[-self.pole - 0.5, 0.5])
        return rrb.Spatial2DView(origin=path, name="Scene", visual_bounds=bounds)


class MujocoScene(Scene):
    """A MuJoCo model's visible geoms as Rerun primitives (boxes, ellipsoids, capsules,
    cylinders, meshes), each under its body; a step logs only the bodies' poses, so the viewer
    can orbit the scene in 3D. `sync(data)` copies the env copy's positions into scratch data."""

    def __init__(self, model, sync: Callable[[Any], None], survives_done: bool = True):
        import mujoco

        self.mujoco, self.model, self.sync, self.survives_done = mujoco, model, sync, survives_done
        self.data = mujoco.MjData(model)
        self.geoms = [g for g in range(model.ngeom) if self._primitive(g) is not None]
        bodies = sorted({int(model.geom_bodyid[g]) for g in self.geoms})
        # welded to the world and not mocap: the pose never changes, so it is logged once
        self.fixed = [b for b in bodies if model.body_weldid[b] == 0 and model.body_mocapid[b] < 0]
        self.moving = [b for b in bodies if b not in self.fixed]
        self.names = {b: rr.escape_entity_path_part(model.body(b).name or f"body_{b}") for b in bodies}

    def _primitive(self, g: int):
        """The archetype drawing geom `g` in its own frame, or None (invisible, or hfield/SDF)."""
        mj, m = self.mujoco, self.model
        if m.geom_group[g] > 2:  # groups 3-5: collision-only by MuJoCo's convention (hidden by its viewer)
            return None
        material = m.geom_matid[g]
        rgba = m.mat_rgba[material] if material >= 0 else m.geom_rgba[g]
        if rgba[3] <= 0:
            return None
        if (
            material >= 0 and (np.asarray(m.mat_texid[material]) >= 0).any()
        ):  # a texture (floors' checkers): its mean, roughly
            rgba = np.array([0.45, 0.5, 0.55, rgba[3]]) * np.array([*rgba[:3], 1.0])
        color = [np.round(np.clip(rgba, 0, 1) * 255).astype(np.uint8)]
        size, kind, solid = m.geom_size[g], m.geom_type[g], rr.components.FillMode.Solid
        if kind == mj.mjtGeom.mjGEOM_BOX:
            return rr.Boxes3D(half_sizes=[size], colors=color, fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_PLANE:  # size 0 means infinite: drawn 10 m wide
            return rr.Boxes3D(half_sizes=[[size[0] or 10.0, size[1] or 10.0, 1e-3]], colors=color, fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_SPHERE:
            return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=color, fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_ELLIPSOID:
            return rr.Ellipsoids3D(half_sizes=[size], colors=color, fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_CAPSULE:  # Rerun's capsule starts at its translation and runs along +z
            return rr.Capsules3D(
                lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]], colors=color, fill_mode=solid
            )
        if kind == mj.mjtGeom.mjGEOM_CYLINDER:
            return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=color, fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_MESH and m.geom_dataid[g] >= 0:
            mesh = m.geom_dataid[g]
            v0, nv, f0, nf = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh], m.mesh_faceadr[mesh], m.mesh_facenum[mesh]
            return rr.Mesh3D(
                vertex_positions=m.mesh_vert[v0 : v0 + nv],
                triangle_indices=m.mesh_face[f0 : f0 + nf],
                albedo_factor=color[0],
            )
        return None

    def _poses(self, bodies: list[int]) -> tuple[np.ndarray, np.ndarray]:
        self.sync(self.data)
        self.mujoco.mj_kinematics(self.model, self.data)
        return self.data.xpos[bodies].copy(), self.data.xquat[bodies][:, [1, 2, 3, 0]].copy()  # wxyz -> xyzw

    def snapshot(self) -> tuple[np.ndarray, np.ndarray]:
        return self._poses(self.moving)

    def log_static(self, rec, path) -> None:
        m = self.model
        rec.log(path, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # MuJoCo is z-up
        for g in self.geoms:
            entity = (
                f"{path}/{self.names[int(m.geom_bodyid[g])]}/"
                f"{rr.escape_entity_path_part(m.geom(g).name or f'geom_{g}')}"
            )
            rec.log(
                entity,
                rr.Transform3D(translation=m.geom_pos[g], quaternion=rr.Quaternion(xyzw=m.geom_quat[g][[1, 2, 3, 0]])),
                static=True,
            )
            rec.log(entity, self._primitive(g), static=True)
        positions, quaternions = self._poses(self.fixed)
        for b, p, q in zip(self.fixed, positions, quaternions):
            rec.log(
                f"{path}/{self.names[b]}", rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=q)), static=True
            )

    def draw(self, rec, path, snapshot) -> None:
        for b, p, q in zip(self.moving, *snapshot):
            rec.log(f"{path}/{self.names[b]}", rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=q)))

    def view(self, path: str) -> rrb.View:
        """From the side (-y) at 2.5 times the moving bodies' radius, following a robot that walks
        away; fitting the whole scene would show a cheetah as a dot on its 80 m floor."""
        m, data = self.model, self.mujoco.MjData(self.model)
        moving = [g for g in self.geoms if int(m.geom_bodyid[g]) in self.moving]
        if not moving:
            return rrb.Spatial3DView(origin=path, name="Scene (3D: drag to orbit)")
        self.mujoco.mj_kinematics(m, data)  # the model's reference pose
        centres, reach = data.geom_xpos[moving], m.geom_rbound[moving][:, None]
        low, high = (centres - reach).min(0), (centres + reach).max(0)
        centre, radius = (low + high) / 2, max(float(np.linalg.norm(high - low)) / 2, 0.1)
        root = self._tracked_root()
        eye = rrb.EyeControls3D(
            position=centre + radius * np.array([0.0, -2.5, 1.0]),
            look_target=centre,
            eye_up=[0.0, 0.0, 1.0],
            tracking_entity=None if root is None else f"{path}/{self.names[root]}",
        )
        return rrb.Spatial3DView(origin=path, name="Scene (3D: drag to orbit)", eye_controls=eye)

    def _tracked_root(self) -> Optional[int]:
        """The moving root body with the largest subtree, if it can translate (free or slide joint)."""
        m, mj = self.model, self.mujoco
        roots = [b for b in self.moving if m.body_parentid[b] == 0]
        if not roots:
            return None
        size = {b: int(np.sum(m.body_rootid == b)) for b in roots}
        root = max(roots, key=lambda b: size[b])
        joints = m.jnt_type[m.jnt_bodyid == root]
        translates = np.isin(joints, [mj.mjtJoint.mjJNT_FREE, mj.mjtJoint.mjJNT_SLIDE]).any()
        return root if translates else None


def scene_for(env: EnvBase) -> Optional[Scene]:
    """The scene of copy 0 of `env`, or None for an env we cannot draw."""
    spec = scene_spec(env)
    if isinstance(spec, MujocoSceneSpec):
        return MujocoScene(spec.model, spec.sync, survives_done=spec.survives_done)
    if isinstance(spec, CartPoleSceneSpec):
        return CartPoleScene(spec.state, spec.half_length, spec.x_threshold, survives_done=spec.survives_done)
    if isinstance(spec, ImageSceneSpec):
        return ImageScene(spec.render)
    return None
