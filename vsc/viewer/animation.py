"""Offline 3-D replay of a simulation: a meshcat ``Animation`` in one self-contained HTML.

The animation is sampled at ``fps`` frames per second of simulated time (the recorded
samples are linearly interpolated), and the three.js player runs it in real time. Each
frame poses the URDF visuals at q(t), the translucent ghost at q_des(t), and sets the
colour and radius of every variable joint's stiffness marker from σ(t) (Sec. II of the
paper: the joint stiffness is the second controlled output, next to the link position). On
a mixed arm the joints' kinds come from the run (``meta["plant"]["joint_stiffness_kinds"]``):
an elastic joint's grey sphere keeps its colour and size, a rigid joint's dark cube only
moves, and the colour scale spans the variable joints' σ alone.
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import meshcat.path
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation, AnimationClip, AnimationTrack

from vsc._io import MARK, check_new_file, write_atomic
from vsc._version import __version__
from vsc.exceptions import ParameterError
from vsc.viewer._data import joint_kinds, resolve_arm, stiffness_range, trajectory
from vsc.viewer._meshcat import Visualizer
from vsc.viewer.markers import ELASTIC_COLOR, RIGID_COLOR, StiffnessScale, check_joint_kinds
from vsc.viewer.recorder import SceneRecorder
from vsc.viewer.scene import KIND_LABELS, MARKER_MESH_NAME, MARKER_RADII, RobotScene


class _NamedTrack(AnimationTrack):
    """An animation track whose three.js name is used verbatim (no leading ``.``).

    meshcat prefixes its track names with ``.`` (a property of the node itself); the marker
    colour lives on the node's child mesh, which three.js addresses as
    ``vsc_marker.material.color``.
    """

    def lower(self) -> dict:
        """The track as three.js JSON."""
        data = super().lower()
        data["name"] = self.name
        return data


#: The frame rates an animation may have [frames per second of simulated time].
FPS_RANGE: tuple[float, float] = (0.01, 240.0)

#: Default cap on the frames of an offline page: a longer run is shown at a lower frame
#: rate (a frame of the two-link arm takes about 2 kB of page, 3600 frames about 8 MB;
#: arms with more links take more).
MAX_FRAMES: int = 3600


def check_fps(fps: float) -> float:
    """``fps`` as a float, checked to lie in :data:`FPS_RANGE`.

    Raises:
        ParameterError: If it does not (or is not a number).
    """
    try:
        value = float(fps)
    except (TypeError, ValueError):
        value = math.nan
    low, high = FPS_RANGE
    if not (low <= value <= high):
        raise ParameterError("fps", fps, f"a number of frames per second in [{low:g}, "
                             f"{high:g}]")
    return value


def sample_times(t: np.ndarray, fps: float) -> np.ndarray:
    """Frame times in [s] from ``t[0]`` to ``t[-1]`` at ``fps`` (the last sample included).

    Raises:
        ParameterError: If ``fps`` is outside :data:`FPS_RANGE`.
    """
    fps = check_fps(fps)
    duration = float(t[-1] - t[0])
    count = int(math.floor(duration * fps + 1e-9)) + 1
    return t[0] + np.arange(count) / fps


def _interp(t: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    out = np.empty((times.size, values.shape[1]))
    for j in range(values.shape[1]):
        out[:, j] = np.interp(times, t, values[:, j])
    return out


def default_scale(results: Any, scene_length: float, kinds: Any = None) -> StiffnessScale:
    """The stiffness scale of a run: the range its variable joints' σ and σ_des span.

    A run that keeps σ in 30–90 N m/rad on a device of 13.2–400 N m/rad is drawn from blue
    at 30 to red at 90, so its changes show; the device's range is written beside the colour
    bar (:func:`stiffness_range`). A constant stiffness gets ±10 % (at least ±1 N m/rad)
    around its value (:meth:`StiffnessScale.from_values`). Only a run with no finite
    stiffness sample falls back to the device's range. Elastic and rigid joints
    (``kinds``) are left out: their fixed stiffness would only squeeze the variable
    joints' colours (an arm without variable joints spans all of its joints).

    Args:
        results: The results (``k``, ``k_des`` and ``meta`` are used).
        scene_length: The arm's size in [m] (:attr:`RobotScene.length`), for the radii.
        kinds: Each joint's kind (:data:`~vsc.viewer.markers.JOINT_KINDS`); None: the
            run's (:func:`vsc.viewer._data.joint_kinds`).

    Returns:
        The :class:`StiffnessScale`.
    """
    radius_min, radius_max = (f * scene_length for f in MARKER_RADII)
    traj = trajectory(results)
    n = traj.q.shape[1]
    kinds = joint_kinds(results, n) if kinds is None else check_joint_kinds(kinds, n)
    variable = np.array([kind == "variable" for kind in kinds])
    columns = variable if variable.any() else np.ones(n, dtype=bool)
    k, k_des = traj.k[:, columns], traj.k_des[:, columns]
    if np.isfinite(k).any() or np.isfinite(k_des).any():
        return StiffnessScale.from_values(k, k_des, radius_min=radius_min,
                                          radius_max=radius_max)
    found = stiffness_range(results)
    if found is None:
        raise ParameterError("results.k", "no finite stiffness sample",
                             "a run with finite stiffness values or a stiffness range in "
                             "its metadata")
    return StiffnessScale(found[0], found[1], radius_min=radius_min, radius_max=radius_max)


def build_animation(scene: RobotScene, results: Any, fps: float = 30.0) -> Animation:
    """The meshcat animation of a run on a loaded scene.

    Args:
        scene: The scene (its paths are the animation's targets).
        results: The run (``t``, ``q``, ``k``, ``q_des``).
        fps: Frames per second of simulated time.

    Returns:
        A ``meshcat.animation.Animation`` with one clip per moving scene node.
    """
    traj = trajectory(results)
    if traj.q.shape[1] != scene.n:
        raise ParameterError("results.q", f"{traj.q.shape[1]} joints",
                             f"{scene.n} joints, as the arm {scene.name!r}")
    times = sample_times(traj.t, fps)
    q = _interp(traj.t, traj.q, times)
    k = _interp(traj.t, traj.k, times)
    q_des = _interp(traj.t, traj.q_des, times)
    index = {it.path: it for it in scene.items}
    tracks: dict[str, dict[str, AnimationTrack]] = {}
    for f in range(times.size):
        kf = k[f] if np.all(np.isfinite(k[f])) else np.nan_to_num(k[f], nan=scene.scale.low
                                                                  if scene.scale else 0.0)
        radii = scene.marker_radii(kf)
        for path, (T, rgba) in scene.frame(q[f], kf, q_des[f]).items():
            node = tracks.setdefault(path, {})
            quat = pin.Quaternion(T[:3, :3]).normalized().coeffs()  # x, y, z, w
            _key(node, "position", "vector3", f, [float(x) for x in T[:3, 3]])
            _key(node, "quaternion", "quaternion", f, [float(x) for x in quat])
            if rgba is not None:
                r = float(radii[index[path].index])
                _key(node, "scale", "vector3", f, [r, r, r])
                _key(node, MARKER_MESH_NAME + ".material.color", "color", f,
                     [float(c) for c in rgba[:3]], named=True)
    animation = Animation(default_framerate=fps)
    for path, node in tracks.items():
        key = meshcat.path.Path().append(scene.full_path(path))
        animation.clips[key] = AnimationClip(tracks=node, fps=fps)
    return animation


def _key(node: dict, name: str, jstype: str, frame: int, value: list[float],
         named: bool = False) -> None:
    if name not in node:
        node[name] = (_NamedTrack if named else AnimationTrack)(name, jstype)
    node[name].frames.append(frame)
    node[name].values.append(value)


def _overlay(scene: RobotScene, results: Any, title: str | None) -> str:
    meta = getattr(results, "meta", None) or {}
    controller = meta.get("controller")
    if isinstance(controller, dict):
        controller = controller.get("name") or controller.get("kind") or controller.get("class")
    traj = trajectory(results)
    lines = [f"<b>{html.escape(title or scene.name)}</b>",
             f"{traj.t[-1] - traj.t[0]:.3g} s, {scene.n} joints"]
    if controller:
        lines.append("controller: " + html.escape(str(controller)))
    if scene.ghost:
        lines.append("translucent blue: desired pose q<sub>des</sub>")
    text = "<br>".join(lines)
    legend = ""
    if scene.scale is not None and "variable" in scene.joint_kinds:
        legend = (
            '<div style="margin-top:6px">joint stiffness &sigma; (sphere colour and size)</div>'
            f'<div id="vsc-colorbar" style="width:220px;height:12px;'
            f'background:{scene.scale.css_gradient()}"></div>'
            '<div style="display:flex;justify-content:space-between;width:220px">'
            f"<span>{scene.scale.low:.4g}</span><span>N m/rad</span>"
            f"<span>{scene.scale.high:.4g}</span></div>"
        )
        device = stiffness_range(results)
        if device is not None:
            legend += (f'<div id="vsc-device-range">device range {device[0]:.4g}–'
                       f"{device[1]:.4g} N m/rad</div>")
    if scene.scale is not None:
        legend += _kind_legend(scene)
    return (f'<div class="vsc-overlay" id="vsc-caption">{text}{legend}'
            f"{_controls_html(traj.t)}</div>")


def _css_rgb(rgb: tuple[float, float, float]) -> str:
    r, g, b = (int(round(255 * c)) for c in rgb)
    return f"rgb({r},{g},{b})"


def _kind_legend(scene: RobotScene) -> str:
    """One line per non-variable joint kind present: its mark and which joints have it."""
    swatch = {"elastic": f"border-radius:50%;background:{_css_rgb(ELASTIC_COLOR)}",
              "rigid": f"background:{_css_rgb(RIGID_COLOR)}"}
    lines = []
    for kind in KIND_LABELS:
        joints = [name for name, k in zip(scene.joint_names, scene.joint_kinds) if k == kind]
        if not joints:
            continue
        lines.append(
            f'<div id="vsc-{kind}-mark" style="margin-top:4px">'
            f'<span style="display:inline-block;width:10px;height:10px;{swatch[kind]}">'
            f"</span> {html.escape(KIND_LABELS[kind])} ({html.escape(', '.join(joints))})"
            "</div>")
    return "".join(lines)


def _controls_html(t: np.ndarray) -> str:
    """Play/pause, a time slider and the simulated time (driven by :data:`CONTROLS_JS`)."""
    span = float(t[-1] - t[0])
    return ('<div id="vsc-controls" style="margin-top:6px;display:flex;gap:6px;'
            'align-items:center">'
            '<button id="vsc-play" type="button" style="width:56px">Pause</button>'
            f'<input id="vsc-scrub" type="range" min="0" max="{span:.9g}" step="any" '
            'value="0" style="width:150px" aria-label="animation time">'
            f'<span id="vsc-time" data-t0="{float(t[0]):.9g}">t = {float(t[0]):.3f} s</span>'
            f"<span>/ {float(t[-1]):.3f} s</span></div>")


#: The page's animation controls: ``#vsc-play`` toggles meshcat's animator, ``#vsc-scrub``
#: seeks (and pauses), ``#vsc-time`` shows the simulated time t0 + the animator's time in
#: [s]; ``window.vsc.controls.time()`` returns that time (for checks).
CONTROLS_JS = """
  (function () {
    var animator = viewer.animator;
    var play = document.getElementById("vsc-play");
    var scrub = document.getElementById("vsc-scrub");
    var label = document.getElementById("vsc-time");
    if (!play || !scrub || !label) return;
    var t0 = parseFloat(label.getAttribute("data-t0"));
    function clip() {  // the actions' time: right after a seek too (animator.time lags)
      var t = 0;
      animator.actions.forEach(function (a) { t = Math.max(t, a.time); });
      return t;
    }
    function time() { return t0 + clip(); }
    function show() {
      label.textContent = "t = " + time().toFixed(3) + " s";
      if (document.activeElement !== scrub) scrub.value = clip();
      play.textContent = animator.playing ? "Pause" : "Play";
    }
    play.addEventListener("click", function () {
      if (animator.playing) { animator.pause(); } else { animator.play(); }
      show();
    });
    scrub.addEventListener("input", function () {
      var at = parseFloat(scrub.value);
      animator.pause();
      animator.seek(at);
      animator.display_progress(at);
      show();
    });
    (function tick() { show(); window.requestAnimationFrame(tick); })();
    window.vsc.controls = {time: time, show: show};
  })();
"""


def build_recorded_scene(results: Any, arm: Any = None, *, fps: float = 30.0,
                         ghost: bool = True, scale: StiffnessScale | None = None,
                         loop: bool = True, title: str | None = None
                         ) -> tuple[RobotScene, Visualizer]:
    """The scene and animation of a run, recorded in memory (see :func:`write_animation_html`).

    Returns:
        ``(scene, visualizer)``; ``visualizer.window`` is the :class:`SceneRecorder` and
        ``visualizer.static_html()`` the page.
    """
    arm = resolve_arm(results, arm)
    probe = RobotScene(arm, None, ghost=False)
    kinds = joint_kinds(results, probe.n)
    if scale is None:
        scale = default_scale(results, probe.length, kinds)
    traj = trajectory(results)
    # Without any position reference the ghost would only hide inside the arm.
    scene = RobotScene(arm, scale, ghost=ghost and bool(np.isfinite(traj.q_des).any()),
                       joint_kinds=kinds)
    recorder = SceneRecorder()
    vis = Visualizer(recorder)
    scene.load(vis)
    scene.show(vis, traj.q[0], traj.k[0] if np.all(np.isfinite(traj.k[0])) else None,
               traj.q_des[0])
    animation = build_animation(scene, results, fps=fps)
    vis.set_animation(animation, play=True, repetitions=math.inf if loop else 1)
    recorder.overlay_html = _overlay(scene, results, title)
    x, y, z = scene.center  # the camera's frame is y-up: world (x, y, z) is (x, z, -y) there
    recorder.extra_js = (f"  viewer.controls.target.set({x:.6g}, {z:.6g}, {-y:.6g});"
                         " viewer.controls.update(); viewer.set_dirty();" + CONTROLS_JS)
    return scene, vis


def frame_rate(results: Any, fps: float, max_frames: int | None = MAX_FRAMES
               ) -> tuple[float, str | None]:
    """The frame rate an offline page of ``results`` gets: ``fps``, lowered to fit a cap.

    Args:
        results: The run (its ``t``).
        fps: The frame rate asked for, in :data:`FPS_RANGE`.
        max_frames: Most frames of the page (None: no cap).

    Returns:
        ``(fps, note)``: the rate to use and a sentence saying it was lowered (else None).

    Raises:
        ParameterError: If ``fps`` is outside :data:`FPS_RANGE` or ``max_frames`` < 2.
    """
    fps = check_fps(fps)
    if max_frames is None:
        return fps, None
    if isinstance(max_frames, bool) or int(max_frames) != max_frames or max_frames < 2:
        raise ParameterError("max_frames", max_frames, "an integer >= 2, or None")
    t = np.asarray(results.t, dtype=float)
    duration = float(t[-1] - t[0]) if t.size else 0.0
    if duration * fps + 1 <= max_frames:
        return fps, None
    lowered = (max_frames - 1) / duration
    return lowered, (f"the run lasts {duration:.4g} s: the animation has {max_frames} frames "
                     f"at {lowered:.3g} frames/s instead of {fps:g} (at most {max_frames} "
                     "frames keep the page small)")


def write_animation_html(results: Any, path: str | os.PathLike, arm: Any = None, *,
                         fps: float = 30.0, ghost: bool = True,
                         scale: StiffnessScale | None = None, loop: bool = True,
                         title: str | None = None, max_frames: int | None = MAX_FRAMES,
                         note: Callable[[str], None] | None = None,
                         overwrite: bool = False) -> Path:
    """Write a self-contained HTML file that replays a run in 3-D.

    The file embeds meshcat's viewer and the arm's meshes (no network access needed); the
    animation plays in real time, with the stiffness markers, a colour-bar legend (and a
    line naming the elastic and rigid joints' marks on a mixed arm) and controls:
    play/pause, a time slider and the simulated time in [s].

    Args:
        results: A :class:`vsc.simulation.Results`.
        path: The ``.html`` file to write (atomically: a temporary file, then a rename).
        arm: The arm; by default loaded from ``results.meta["robot"]``.
        fps: Animation frames per second of simulated time (e.g. 30–60).
        ghost: Whether to draw the translucent desired pose q_des (never drawn when q_des
            is NaN throughout).
        scale: The stiffness colour/size map; by default the range the run's ``k`` and
            ``k_des`` span (:func:`default_scale`; the device's range is printed beside it).
        loop: Whether the animation repeats forever (else it plays once).
        title: Caption title (default: the arm's name).
        max_frames: Most frames of the page (default :data:`MAX_FRAMES`; None: no cap): a
            longer run is animated at a lower frame rate (see :func:`frame_rate`).
        note: Called with a sentence when the frame rate was lowered (None: silent).
        overwrite: Whether an existing file at ``path`` may be replaced.

    Returns:
        The path written.

    Raises:
        ParameterError: If ``fps`` is outside :data:`FPS_RANGE`, the arm cannot be
            resolved, or the results have another number of joints than the arm.
        URDFError: If a mesh of the arm cannot be read.
        OutputExistsError: If ``path`` exists and ``overwrite`` is false (checked before
            the page is built, and again when it is written).
        OutputLocationError: If the file cannot be written.
    """
    if not overwrite:
        check_new_file(path)
    fps, lowered = frame_rate(results, fps, max_frames)
    if lowered is not None and note is not None:
        note(lowered)
    _, vis = build_recorded_scene(results, arm, fps=fps, ghost=ghost, scale=scale, loop=loop,
                                  title=title)
    page = vis.static_html()
    page = page.replace("<head>", f'<head>\n<meta name="generator" content="vsc '
                        f'{html.escape(_version())} {MARK}">', 1)
    return write_atomic(path, page.encode("utf-8"), overwrite=overwrite)


def _version() -> str:
    return __version__
