"""An arm's URDF visual geometry, stiffness markers and legend as a meshcat scene.

:class:`RobotScene` turns the ``visual_model`` of a :class:`vsc.arm.Arm` (a
``pin.GeometryModel`` whose meshes are absolute file paths) into meshcat objects:

- ``visual/<geometry>``: the URDF visuals. COLLADA files keep their own materials unless
  the URDF gives a colour; STL/OBJ meshes and primitives (box, cylinder, sphere, capsule,
  cone) take the URDF colour. Mesh files are embedded in the scene, so a static HTML export
  needs no other file.
- ``ghost/<geometry>``: an optional translucent copy posed at the desired configuration
  q_des (triangle meshes read from the loaded geometry, so the file is not embedded twice).
- ``stiffness/<joint>``: a sphere at each variable-stiffness joint whose colour and radius
  follow the joint stiffness σ through a :class:`~vsc.viewer.markers.StiffnessScale`; at an
  elastic (fixed-stiffness, series-elastic) joint a grey sphere of fixed radius that does
  not follow σ (:data:`~vsc.viewer.markers.ELASTIC_COLOR`).
- ``rigid/<joint>``: at a rigid joint (no spring) a small dark cube, turning with the joint
  frame, and no stiffness sphere.
- ``legend/...``: a colour bar with the range in [N m/rad] as text sprites (only when some
  joint is variable), and one label per other joint kind drawn.

Poses come from Pinocchio: ``pin.forwardKinematics`` and ``pin.updateGeometryPlacements``.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack

from vsc._validation import as_vector
from vsc.exceptions import ParameterError
from vsc.viewer._meshcat import Visualizer
from vsc.viewer.markers import ELASTIC_COLOR, RIGID_COLOR, StiffnessScale, check_joint_kinds

#: Opacity of the desired-pose ghost.
GHOST_OPACITY: float = 0.3
#: RGB colour of the desired-pose ghost.
GHOST_COLOR: int = 0x7FB2FF
#: Opacity of the stiffness markers.
MARKER_OPACITY: float = 0.92
#: Marker radii at the softest and stiffest σ, as fractions of the arm's size.
MARKER_RADII: tuple[float, float] = (0.025, 0.065)
#: Side of a rigid joint's cube, as a multiple of the scale's smallest marker radius.
RIGID_CUBE_SIDE: float = 2.0
#: Legend labels (the page's overlay) of the joint kinds that are not drawn by σ.
KIND_LABELS: dict[str, str] = {
    "elastic": "grey sphere: elastic joint, fixed k",
    "rigid": "dark cube: rigid joint, no spring",
}
#: The same, short enough for a 3-D text sprite.
KIND_SPRITES: dict[str, str] = {"elastic": "grey: elastic (fixed k)", "rigid": "cube: rigid"}
#: three.js name of the marker sphere, used by the colour animation track.
MARKER_MESH_NAME: str = "vsc_marker"


def sanitize(name: str) -> str:
    """A scene-tree path element made of ``[A-Za-z0-9_-]`` only (other characters → ``_``)."""
    clean = re.sub(r"[^A-Za-z0-9_-]", "_", str(name))
    return clean or "_"


def _hex(rgb: tuple[float, float, float]) -> int:
    """An RGB triple in [0, 1] as a 0xRRGGBB integer."""
    r, g, b = (int(round(255 * c)) for c in rgb)
    return (r << 16) | (g << 8) | b


def _column_major(matrix: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(matrix, dtype=float).flatten(order="F")]


def _rgba_to_material(rgba: np.ndarray, **kwargs: Any) -> mg.MeshPhongMaterial:
    rgba = np.clip(np.asarray(rgba, dtype=float), 0.0, 1.0)
    r, g, b = (int(round(255 * c)) for c in rgba[:3])
    return mg.MeshPhongMaterial(color=(r << 16) | (g << 8) | b, opacity=float(rgba[3]), **kwargs)


class _MatrixGeometry(mg.Geometry):
    """A meshcat geometry wrapper that carries an intrinsic 4×4 transform."""

    def __init__(self, inner: mg.Geometry, matrix: np.ndarray):
        super().__init__()
        self.inner = inner
        self.uuid = inner.uuid
        self.matrix = np.asarray(matrix, dtype=float)

    def intrinsic_transform(self) -> np.ndarray:
        return self.matrix

    def lower(self, object_data: dict) -> dict:
        return self.inner.lower(object_data)


class SceneMesh(mg.Mesh):
    """A meshcat ``Mesh`` with a column-major intrinsic matrix, a name and a render order.

    Attributes:
        name: three.js object name ("" for none).
        render_order: three.js ``renderOrder`` (higher is drawn later).
    """

    def __init__(self, geometry: mg.Geometry, material: mg.Material, name: str = "",
                 render_order: int = 0):
        super().__init__(geometry, material)
        self.name = name
        self.render_order = int(render_order)

    def lower(self) -> dict:
        """The three.js JSON of the object (meshcat's ``set_object`` payload)."""
        data = super().lower()
        data["object"]["matrix"] = _column_major(self.geometry.intrinsic_transform())
        if self.name:
            data["object"]["name"] = self.name
        if self.render_order:
            data["object"]["renderOrder"] = self.render_order
        return data


class MeshFileObject(mg.Object):
    """A COLLADA/OBJ/STL file drawn with its own materials (meshcat's ``_meshfile_object``).

    Attributes:
        path: The mesh file.
        mesh_format: ``"dae"``, ``"obj"`` or ``"stl"``.
        matrix: Intrinsic 4×4 transform (the URDF mesh scale).
    """

    def __init__(self, path: str, matrix: np.ndarray):
        mg.SceneElement.__init__(self)
        self.path = str(path)
        self.mesh_format = os.path.splitext(self.path)[1].lower().lstrip(".")
        self.matrix = np.asarray(matrix, dtype=float)

    def lower(self) -> dict:
        """The ``_meshfile_object`` JSON, with the file's contents embedded."""
        if self.mesh_format == "stl":
            with open(self.path, "rb") as handle:
                data: Any = umsgpack.Ext(0x12, handle.read())
        else:
            with open(self.path, encoding="utf-8", errors="replace") as handle:
                data = handle.read()
        return {
            "metadata": {"version": 4.5, "type": "Object"},
            "geometries": [],
            "materials": [],
            "object": {
                "uuid": self.uuid,
                "type": "_meshfile_object",
                "format": self.mesh_format,
                "data": data,
                "resources": {},
                "matrix": _column_major(self.matrix),
            },
        }


class TextSprite(mg.Object):
    """A camera-facing text label (a three.js ``Sprite`` with a meshcat ``_text`` texture).

    Attributes:
        text: The label.
        width: Side of the square sprite in [m]; the text fills its middle band.
    """

    def __init__(self, text: str, width: float, font_size: int = 44):
        mg.SceneElement.__init__(self)
        self.text = str(text)
        self.width = float(width)
        self.font_size = int(font_size)
        self.texture_uuid = mg.SceneElement().uuid
        self.material_uuid = mg.SceneElement().uuid

    def lower(self) -> dict:
        """The three.js JSON of the sprite, its material and its text texture."""
        w = self.width
        return {
            "metadata": {"version": 4.5, "type": "Object"},
            "geometries": [],
            "textures": [{"uuid": self.texture_uuid, "type": "_text", "text": self.text,
                          "font_size": self.font_size, "font_face": "sans-serif"}],
            "materials": [{"uuid": self.material_uuid, "type": "SpriteMaterial",
                           "map": self.texture_uuid, "transparent": True,
                           "color": 0xFFFFFF, "depthTest": False}],
            "object": {"uuid": self.uuid, "type": "Sprite", "material": self.material_uuid,
                       "renderOrder": 20,
                       "matrix": _column_major(np.diag([w, w, 1.0, 1.0]))},
        }


class GhostPointsMaterial(mg.Material):
    """A translucent one-colour ``PointsMaterial`` (the ghost's vertex cloud)."""

    def __init__(self, size: float, color: int = 0x7FB2FF, opacity: float = 0.3):
        super().__init__()
        self.size = float(size)
        self.color = int(color)
        self.opacity = float(opacity)

    def lower(self, object_data: dict) -> dict:
        """The three.js JSON of the material."""
        return {"uuid": self.uuid, "type": "PointsMaterial", "color": self.color,
                "size": self.size, "transparent": True, "opacity": self.opacity,
                "depthWrite": False, "sizeAttenuation": True}


#: Most points drawn per ghost mesh (vertices are thinned evenly beyond this).
GHOST_MAX_POINTS: int = 1500


def _bvh_vertices(obj: pin.GeometryObject) -> np.ndarray:
    """Vertices (float32, in [m], URDF mesh scale applied) of a loaded mesh, thinned evenly.

    Returns:
        At most :data:`GHOST_MAX_POINTS` vertices, shape ``(V, 3)``.
    """
    vertices = np.asarray(obj.geometry.vertices(), dtype=np.float32)
    step = max(1, -(-len(vertices) // GHOST_MAX_POINTS))
    return np.ascontiguousarray(vertices[::step])


def _primitive(obj: pin.GeometryObject) -> mg.Geometry | None:
    """The meshcat primitive of a coal shape (with its intrinsic transform), or None."""
    geometry = obj.geometry
    kind = type(geometry).__name__
    to_z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # y → z
    if kind == "Box":
        return mg.Box(list(2.0 * np.asarray(geometry.halfSide, dtype=float)))
    if kind == "Sphere":
        return mg.Sphere(float(geometry.radius))
    if kind == "Ellipsoid":
        return mg.Ellipsoid(list(np.asarray(geometry.radii, dtype=float)))
    if kind in ("Cylinder", "Capsule"):
        length = 2.0 * float(geometry.halfLength)
        if kind == "Capsule":
            length += 2.0 * float(geometry.radius)
        return _MatrixGeometry(mg.Cylinder(length, float(geometry.radius)), to_z)
    if kind == "Cone":
        cone = mg.Cylinder(2.0 * float(geometry.halfLength), radiusTop=0.0,
                           radiusBottom=float(geometry.radius))
        return _MatrixGeometry(cone, to_z)
    return None


def _is_mesh_file(obj: pin.GeometryObject) -> bool:
    path = str(obj.meshPath)
    return os.path.splitext(path)[1].lower() in (".dae", ".stl", ".obj") and os.path.isfile(path)


def visual_object(obj: pin.GeometryObject) -> mg.Object | None:
    """The meshcat object of one URDF visual, or None when its shape cannot be drawn.

    Args:
        obj: A geometry object of the arm's ``visual_model``.

    Returns:
        A :class:`MeshFileObject` (COLLADA without URDF colour), a mesh of the file's
        geometry with the URDF colour, or a primitive; None for shapes without a mesh file
        that are not primitives.
    """
    scale = np.diag(np.append(np.asarray(obj.meshScale, dtype=float), 1.0))
    if _is_mesh_file(obj):
        path = str(obj.meshPath)
        ext = os.path.splitext(path)[1].lower()
        if ext == ".dae" and not obj.overrideMaterial:
            return MeshFileObject(path, scale)
        if ext == ".stl":
            geometry = mg.StlMeshGeometry.from_file(path)
        elif ext == ".obj":
            geometry = mg.ObjMeshGeometry.from_file(path)
        else:
            geometry = mg.DaeMeshGeometry.from_file(path)
        return SceneMesh(_MatrixGeometry(geometry, scale), _rgba_to_material(obj.meshColor))
    primitive = _primitive(obj)
    if primitive is not None:
        return SceneMesh(primitive, _rgba_to_material(obj.meshColor))
    return None


def ghost_object(obj: pin.GeometryObject, point_size: float) -> mg.Object | None:
    """A translucent copy of a URDF visual for the desired pose, or None.

    Primitives are drawn as translucent solids; meshes as a cloud of their vertices (cheap
    to build and to embed: the mesh file is not stored twice).

    Args:
        obj: A geometry object of the arm's ``visual_model``.
        point_size: Diameter of the cloud's points in [m].
    """
    primitive = _primitive(obj)
    if primitive is not None:
        material = mg.MeshPhongMaterial(color=GHOST_COLOR, opacity=GHOST_OPACITY,
                                        transparent=True, depthWrite=False)
        return SceneMesh(primitive, material, render_order=5)
    if hasattr(obj.geometry, "vertices") and int(getattr(obj.geometry, "num_vertices", 0)):
        vertices = _bvh_vertices(obj)
        return mg.Points(mg.PointsGeometry(vertices.T),
                         GhostPointsMaterial(point_size, GHOST_COLOR, 1.5 * GHOST_OPACITY))
    return None


@dataclass(frozen=True)
class SceneItem:
    """One object of a :class:`RobotScene`.

    Attributes:
        path: Path below the scene root, e.g. ``"visual/panda_link0_0"``.
        kind: ``"visual"``, ``"ghost"``, ``"marker"`` (a stiffness sphere), ``"rigid"`` (a
            rigid joint's cube) or ``"legend"``.
        obj: The meshcat object.
        index: The geometry index (visual, ghost) or joint index (marker, rigid); -1 for
            legend.
    """

    path: str
    kind: str
    obj: Any
    index: int


class RobotScene:
    """The meshcat objects of an arm and how to pose them for a configuration.

    Args:
        arm: A :class:`vsc.arm.Arm` (anything with ``model`` and ``visual_model``; ``name``
            is used when present).
        scale: The stiffness colour/radius map; a ``(low, high)`` pair in [N m/rad] gets
            radii proportional to the arm's size. None draws no markers and no legend.
        ghost: Whether to add the translucent desired-pose copy.
        root: Name of the scene-tree folder under meshcat's root.
        joint_kinds: Each joint's kind, "variable", "elastic" or "rigid" (q order; see
            :data:`~vsc.viewer.markers.JOINT_KINDS`); None: every joint variable.

    Attributes:
        name: The arm's name.
        n: Number of joints.
        joint_names: Joint names in q order.
        length: Characteristic size of the arm in [m] (farthest joint origin at q = 0).
        center: Centre in [m] of the box around the joint and visual origins at q = 0.
        scale: The :class:`StiffnessScale` or None.
        joint_kinds: Each joint's kind, in q order.
        elastic_radius: Radius in [m] of an elastic joint's sphere: the middle of the
            scale's radii (0 without a scale).
        items: Every :class:`SceneItem`, visuals first.

    Raises:
        ParameterError: If the model has ``nq != nv`` (lock free joints first), or
            ``joint_kinds`` is not n known kinds.
    """

    def __init__(self, arm: Any, scale: StiffnessScale | tuple[float, float] | None = None,
                 *, ghost: bool = True, root: str = "vsc", joint_kinds: Any = None):
        self.model: pin.Model = arm.model
        if self.model.nq != self.model.nv:
            raise ParameterError("arm.model", f"nq = {self.model.nq}, nv = {self.model.nv}",
                                 "a model with nq == nv (one-dof joints only)")
        self.visual_model: pin.GeometryModel = arm.visual_model
        self.name = str(getattr(arm, "name", "") or self.model.name or "robot")
        self.n = int(self.model.nq)
        self.data = self.model.createData()
        self.visual_data = pin.GeometryData(self.visual_model)
        self.joint_ids = [j for j in range(1, self.model.njoints)
                          if self.model.joints[j].nq > 0]
        self.q_index = [int(self.model.joints[j].idx_q) for j in self.joint_ids]
        self.joint_names = tuple(self.model.names[j] for j in self.joint_ids)
        self.root = "/" + sanitize(root) + "/" + sanitize(self.name)
        self.length = self._characteristic_length()
        if scale is not None and not isinstance(scale, StiffnessScale):
            low, high = scale
            scale = StiffnessScale(low, high, radius_min=MARKER_RADII[0] * self.length,
                                   radius_max=MARKER_RADII[1] * self.length)
        self.scale: StiffnessScale | None = scale
        self.joint_kinds = check_joint_kinds(joint_kinds, self.n)
        self.elastic_radius = (0.0 if scale is None
                               else 0.5 * (scale.radius_min + scale.radius_max))
        self.ghost = bool(ghost)
        self.items: list[SceneItem] = list(self._build_items())

    # -- construction ---------------------------------------------------------------------

    def _characteristic_length(self) -> float:
        q0 = pin.neutral(self.model)
        pin.forwardKinematics(self.model, self.data, q0)
        pin.updateGeometryPlacements(self.model, self.data, self.visual_model,
                                     self.visual_data, q0)
        points = [self.data.oMi[j].translation for j in self.joint_ids]
        points += [p.translation for p in self.visual_data.oMg]
        far = max([float(np.linalg.norm(p)) for p in points] + [0.0])
        cloud = np.array(points + [np.zeros(3)])
        self.center = 0.5 * (cloud.min(axis=0) + cloud.max(axis=0))
        return max(far, 0.1)

    def _build_items(self) -> Iterator[SceneItem]:
        for i, obj in enumerate(self.visual_model.geometryObjects):
            item = visual_object(obj)
            if item is None:
                warnings.warn(f"visual {obj.name!r} ({type(obj.geometry).__name__}) "
                              "cannot be drawn and is left out", stacklevel=3)
                continue
            yield SceneItem("visual/" + sanitize(obj.name), "visual", item, i)
        if self.ghost:
            for i, obj in enumerate(self.visual_model.geometryObjects):
                item = ghost_object(obj, 0.008 * self.length)
                if item is not None:
                    yield SceneItem("ghost/" + sanitize(obj.name), "ghost", item, i)
        if self.scale is None:
            return
        for i, (name, kind) in enumerate(zip(self.joint_names, self.joint_kinds)):
            if kind == "rigid":
                side = RIGID_CUBE_SIDE * self.scale.radius_min
                material = mg.MeshPhongMaterial(color=_hex(RIGID_COLOR), depthTest=False)
                cube = SceneMesh(mg.Box([side, side, side]), material, render_order=10)
                yield SceneItem("rigid/" + sanitize(name), "rigid", cube, i)
                continue
            color = (_hex(ELASTIC_COLOR) if kind == "elastic"
                     else self.scale.hex_color(self.scale.low))
            material = mg.MeshPhongMaterial(color=color, opacity=MARKER_OPACITY,
                                            transparent=True, side=0, depthTest=False)
            sphere = SceneMesh(mg.Sphere(1.0), material, name=MARKER_MESH_NAME,
                               render_order=10)
            yield SceneItem("stiffness/" + sanitize(name), "marker", sphere, i)
        yield from self._legend_items()

    def _legend_kinds(self) -> list[str]:
        """The kinds other than "variable" present, in :data:`KIND_LABELS` order."""
        return [kind for kind in KIND_LABELS if kind in self.joint_kinds]

    def _legend_items(self) -> Iterator[SceneItem]:
        L = self.length
        for kind in self._legend_kinds():
            yield SceneItem(f"legend/{kind}", "legend", TextSprite(KIND_SPRITES[kind], 0.45 * L),
                            -1)
        if "variable" not in self.joint_kinds:
            return
        scale = self.scale
        bars = 12
        height = 0.6 * L
        for b in range(bars):
            k = scale.low + (b + 0.5) / bars * (scale.high - scale.low)
            box = SceneMesh(mg.Box([0.05 * L, 0.05 * L, height / bars]),
                            mg.MeshLambertMaterial(color=scale.hex_color(k)))
            yield SceneItem(f"legend/bar_{b:02d}", "legend", box, -1)
        yield SceneItem("legend/title", "legend",
                        TextSprite("joint stiffness \u03c3", 0.45 * L), -1)
        yield SceneItem("legend/high", "legend",
                        TextSprite(f"{scale.high:.4g} N m/rad (stiff)", 0.45 * L), -1)
        yield SceneItem("legend/low", "legend",
                        TextSprite(f"{scale.low:.4g} N m/rad (soft)", 0.45 * L), -1)

    def legend_placements(self) -> dict[str, np.ndarray]:
        """Fixed world placements (4×4) of the legend items, beside the arm at −y."""
        out: dict[str, np.ndarray] = {}
        if self.scale is None:
            return out
        L = self.length
        bars = 12
        height = 0.6 * L
        base = self.center + np.array([0.0, -0.85 * L, -0.3 * L])
        for b in range(bars):
            T = np.eye(4)
            T[:3, 3] = base + [0.0, 0.0, (b + 0.5) * height / bars]
            out[f"legend/bar_{b:02d}"] = T
        for key, dz in (("title", height + 0.16 * L), ("high", height + 0.07 * L),
                        ("low", -0.07 * L)):
            T = np.eye(4)
            T[:3, 3] = base + [0.0, 0.0, dz]
            out[f"legend/{key}"] = T
        for row, kind in enumerate(self._legend_kinds()):
            T = np.eye(4)
            T[:3, 3] = base + [0.0, 0.0, -(0.16 + 0.09 * row) * L]
            out[f"legend/{kind}"] = T
        present = {it.path for it in self.items if it.kind == "legend"}
        return {path: T for path, T in out.items() if path in present}

    # -- paths ----------------------------------------------------------------------------

    def full_path(self, item: SceneItem | str) -> str:
        """The absolute meshcat scene-tree path of an item, e.g. ``/vsc/panda/visual/...``."""
        path = item.path if isinstance(item, SceneItem) else str(item)
        return self.root + "/" + path

    def paths(self, kind: str) -> list[str]:
        """Relative paths of the items of one kind, in item order."""
        return [it.path for it in self.items if it.kind == kind]

    # -- poses ----------------------------------------------------------------------------

    def _geometry_placements(self, q: np.ndarray) -> list[np.ndarray]:
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.visual_model,
                                     self.visual_data, q)
        return [p.homogeneous.copy() for p in self.visual_data.oMg]

    def visual_placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World placements (4×4) of the visuals at configuration q.

        Args:
            q: Joint positions in [rad] (or [m]), shape ``(n,)``.

        Returns:
            ``{relative path: 4×4 homogeneous matrix}`` for every visual item.
        """
        q = as_vector("q", q, self.n)
        placements = self._geometry_placements(q)
        return {it.path: placements[it.index] for it in self.items if it.kind == "visual"}

    def joint_placements(self, q: np.ndarray) -> np.ndarray:
        """World placements of the joint frames at q, shape ``(n, 4, 4)`` in q order."""
        q = as_vector("q", q, self.n)
        pin.forwardKinematics(self.model, self.data, q)
        out = np.empty((self.n, 4, 4))
        for i, j in enumerate(self.joint_ids):
            out[i] = self.data.oMi[j].homogeneous
        return out

    def frame(self, q: np.ndarray, k: np.ndarray | None = None,
              q_des: np.ndarray | None = None) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
        """Everything that changes over time, for one instant.

        Args:
            q: Joint positions, shape ``(n,)``.
            k: Joint stiffness σ in [N m/rad], shape ``(n,)``; None leaves markers at ``low``.
            q_des: Desired positions for the ghost, shape ``(n,)``; NaN entries (no
                reference) take the value of ``q``; None poses the ghost at ``q``.

        Returns:
            ``{relative path: (4×4 world pose, rgba or None)}``. Visual and ghost poses are
            the geometry placements; a marker's pose is the translation of its joint
            origin (its radius comes from :meth:`marker_radii`) with its RGBA colour (σ's
            on a variable joint, :data:`~vsc.viewer.markers.ELASTIC_COLOR` on an elastic
            one); a rigid joint's cube takes the joint frame's placement and no colour.
        """
        q = as_vector("q", q, self.n)
        out: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
        placements = self._geometry_placements(q)
        joints = np.array([self.data.oMi[j].homogeneous for j in self.joint_ids])
        for it in self.items:
            if it.kind == "visual":
                out[it.path] = (placements[it.index], None)
        if self.ghost:
            target = q.copy()
            if q_des is not None:
                q_des = np.asarray(q_des, dtype=float).reshape(self.n)
                target = np.where(np.isfinite(q_des), q_des, q)
            ghost_placements = self._geometry_placements(target)
            for it in self.items:
                if it.kind == "ghost":
                    out[it.path] = (ghost_placements[it.index], None)
        if self.scale is not None:
            kk = (np.full(self.n, self.scale.low) if k is None
                  else np.asarray(k, dtype=float).reshape(self.n))
            colors = self.scale.color(kk)
            for i, kind in enumerate(self.joint_kinds):
                if kind == "elastic":
                    colors[i] = ELASTIC_COLOR
            for it in self.items:
                if it.kind == "marker":
                    T = np.eye(4)
                    T[:3, 3] = joints[it.index][:3, 3]
                    rgba = np.append(colors[it.index], MARKER_OPACITY)
                    out[it.path] = (T, rgba)
                elif it.kind == "rigid":
                    out[it.path] = (joints[it.index].copy(), None)
        return out

    def marker_radii(self, k: np.ndarray | None) -> np.ndarray:
        """Marker radii in [m] for stiffness k (shape ``(n,)``); ``radius_min`` for None.

        An elastic joint's radius is :attr:`elastic_radius` whatever its σ; a rigid joint
        (no sphere) gets 0.
        """
        if self.scale is None:
            return np.zeros(self.n)
        if k is None:
            radii = np.full(self.n, self.scale.radius_min)
        else:
            radii = self.scale.radius(np.asarray(k, dtype=float).reshape(self.n))
        kinds = np.asarray(self.joint_kinds)
        radii[kinds == "elastic"] = self.elastic_radius
        radii[kinds == "rigid"] = 0.0
        return radii

    # -- meshcat --------------------------------------------------------------------------

    def camera_position(self) -> np.ndarray:
        """A world camera position in [m] that frames the arm and its legend."""
        return self.center + self.length * np.array([1.05, 0.8, 0.45])

    def load(self, vis: Visualizer) -> None:
        """Send every object, the legend placements, a light background and the camera.

        meshcat's default grid is hidden (at this scale it only shows as a horizon line).

        Args:
            vis: A meshcat visualizer (live, or the in-memory :class:`SceneRecorder`).
        """
        for it in self.items:
            vis[self.full_path(it)].set_object(it.obj)
        for path, T in self.legend_placements().items():
            vis[self.full_path(path)].set_transform(T)
        vis["/Grid"].set_property("visible", False)  # a 20 m grid: only a horizon line here
        vis["/Background"].set_property("top_color", [1.0, 1.0, 1.0])
        vis["/Background"].set_property("bottom_color", [0.80, 0.84, 0.90])
        x, y, z = self.camera_position()
        # The camera node is y-up: world (x, y, z) is (x, z, −y) there.
        vis["/Cameras/default/rotated/<object>"].set_property("position",
                                                              [float(x), float(z), float(-y)])

    def show(self, vis: Visualizer, q: np.ndarray, k: np.ndarray | None = None,
             q_des: np.ndarray | None = None) -> None:
        """Pose the loaded scene at one instant (transforms, marker colours and radii).

        Args:
            vis: The visualizer the scene was loaded into.
            q: Joint positions, shape ``(n,)``.
            k: Joint stiffness σ in [N m/rad], shape ``(n,)``, or None.
            q_des: Desired positions for the ghost, or None.
        """
        radii = self.marker_radii(k)
        index = {it.path: it for it in self.items}
        for path, (T, rgba) in self.frame(q, k, q_des).items():
            node = vis[self.full_path(path)]
            if rgba is not None:
                r = float(radii[index[path].index])
                node.set_transform(T @ np.diag([r, r, r, 1.0]))
                node.set_property("color", [float(c) for c in rgba])
            else:
                node.set_transform(T)
