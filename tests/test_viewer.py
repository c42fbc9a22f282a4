"""Tests of vsc.viewer: scene geometry, stiffness markers, offline HTML, live server, browser."""

from __future__ import annotations

import base64
import json
import os
import re
import socket
import subprocess
import sys
import textwrap
import time
import urllib.request
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from vsc.exceptions import OutputExistsError, ParameterError, ViewerError
from vsc.simulation import Results
from vsc.viewer import (
    LiveViewer,
    RobotScene,
    SceneRecorder,
    StiffnessScale,
    build_animation,
    view_results,
    write_animation_html,
)
from vsc.viewer._data import resolve_arm
from vsc.viewer._meshcat import Visualizer
from vsc.viewer.animation import build_recorded_scene, sample_times
from vsc.viewer.scene import MARKER_MESH_NAME, MeshFileObject, SceneMesh

sys.path.insert(0, str(Path(__file__).parent / "browser"))
import vsc_browser  # noqa: E402
from shared import get_arm  # noqa: E402

ARMS = ["two_link_planar", "panda"]
arm_named = get_arm


def make_results(arm, duration: float = 1.0, samples: int = 101, seed: int = 0) -> Results:
    """A run-like Results of `arm`: smooth q, q_des and stiffness in [20, 180] N m/rad."""
    rng = np.random.default_rng(seed)
    n = arm.n
    t = np.linspace(0.0, duration, samples)
    phase = rng.uniform(0, 2 * np.pi, n)
    q = 0.6 * np.sin(2 * np.pi * t[:, None] / duration + phase)
    k = 100.0 + 80.0 * np.sin(2 * np.pi * t[:, None] / duration + phase + 1.0)
    zeros = np.zeros_like(q)
    return Results(t=t, q=q, dq=zeros, theta=q, dtheta=zeros, k=k, dk=zeros, s=k, ds=zeros,
                   tau=zeros, tau_k=k, u_k=zeros, q_des=q + 0.05, k_des=k,
                   meta={"robot": {"name": arm.name, "source": arm.source,
                                   "locked_joints": list(arm.locked_joints)},
                         "vsa": {"stiffness_min": [20.0] * n, "stiffness_max": [180.0] * n}})


def recorded(scene: RobotScene) -> tuple[Visualizer, SceneRecorder]:
    recorder = SceneRecorder()
    vis = Visualizer(recorder)
    scene.load(vis)
    return vis, recorder


def column_major(T: np.ndarray) -> list[float]:
    return list(np.asarray(T, dtype=float).flatten(order="F"))


# -- stiffness markers ------------------------------------------------------------------------

@pytest.mark.parametrize("low, high", [(0.0, 1.0), (20.0, 180.0), (1e3, 5e4), (-5.0, 5.0)])
def test_marker_colour_and_radius_are_monotone_in_stiffness(low, high):
    """Red grows, blue shrinks and the radius grows with σ; ends map to the end colours."""
    scale = StiffnessScale(low, high, radius_min=0.02, radius_max=0.07)
    k = np.sort(np.random.default_rng(1).uniform(low, high, 200))
    colors = scale.color(k)
    radii = scale.radius(k)
    assert np.all(np.diff(colors[:, 0]) >= 0) and np.all(np.diff(colors[:, 2]) <= 0)
    assert np.all(np.diff(radii) > 0)
    np.testing.assert_allclose(scale.color(low), scale.soft_color)
    np.testing.assert_allclose(scale.color(high), scale.stiff_color)
    assert scale.radius(low) == pytest.approx(0.02) and scale.radius(high) == pytest.approx(0.07)
    # Outside the range the marker saturates at the ends.
    np.testing.assert_allclose(scale.radius([low - 10 * (high - low), high + 1e9]), [0.02, 0.07])


def test_stiffness_scale_rejects_empty_range_and_bad_radii():
    """An empty range, non-positive radius or bad colour raise ParameterError naming it."""
    with pytest.raises(ParameterError, match="high"):
        StiffnessScale(5.0, 5.0)
    with pytest.raises(ParameterError, match="radius_min"):
        StiffnessScale(0.0, 1.0, radius_min=0.0)
    with pytest.raises(ParameterError, match="radius_max"):
        StiffnessScale(0.0, 1.0, radius_min=0.1, radius_max=0.05)
    with pytest.raises(ParameterError, match="soft_color"):
        StiffnessScale(0.0, 1.0, soft_color=(2.0, 0.0, 0.0))


def test_scale_from_values_spans_finite_data_and_pads_constants():
    """from_values spans the finite entries; a constant σ gets a non-empty range around it."""
    scale = StiffnessScale.from_values(np.array([[3.0, np.nan], [7.0, 5.0]]), np.array([np.nan]))
    assert (scale.low, scale.high) == (3.0, 7.0)
    const = StiffnessScale.from_values(np.full(10, 50.0))
    assert const.low < 50.0 < const.high
    with pytest.raises(ParameterError, match="finite"):
        StiffnessScale.from_values(np.full(3, np.nan))


def test_default_scale_spans_the_runs_stiffness_not_the_devices():
    """The 3-D colour scale spans the run's σ and σ_des, so a 30–90 run is not all blue."""
    arm = arm_named("two_link_planar")
    results = make_results(arm)  # σ in [20, 180] on a device said to be 20–180
    results.k[:] = 60.0 + 30.0 * np.sin(results.t)[:, None]
    results.k_des[:] = results.k
    results.meta["vsa"] = {"stiffness_min": [13.2] * arm.n, "stiffness_max": [400.0] * arm.n}
    scene, vis = build_recorded_scene(results, arm, fps=10)
    low, high = np.nanmin(results.k), np.nanmax(results.k)
    assert (scene.scale.low, scene.scale.high) == (low, high)
    assert "device range 13.2–400 N m/rad" in vis.window.overlay_html
    results.k[:] = np.nan
    results.k_des[:] = np.nan
    scene, _ = build_recorded_scene(results, arm, fps=10)
    assert (scene.scale.low, scene.scale.high) == (13.2, 400.0)


# -- scene geometry ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ARMS)
def test_scene_has_one_object_per_urdf_visual(name):
    """Every URDF visual becomes one meshcat object; mesh files are embedded verbatim."""
    arm = arm_named(name)
    scene = RobotScene(arm, (20.0, 180.0))
    _, recorder = recorded(scene)
    geometries = arm.visual_model.geometryObjects
    visuals = [p for p in recorder.object_paths() if "/visual/" in p]
    assert len(visuals) == len(geometries) == len(scene.paths("visual"))
    markers = [p for p in recorder.object_paths() if "/stiffness/" in p]
    assert len(markers) == arm.n
    for item in scene.items:
        if item.kind != "visual":
            continue
        obj = geometries[item.index]
        path = str(obj.meshPath)
        if path.lower().endswith(".dae") and not obj.overrideMaterial:
            assert isinstance(item.obj, MeshFileObject)
            lowered = item.obj.lower()["object"]
            assert lowered["type"] == "_meshfile_object" and lowered["format"] == "dae"
            assert lowered["data"] == Path(path).read_text(encoding="utf-8", errors="replace")
        else:
            assert isinstance(item.obj, SceneMesh)
            material = item.obj.material
            rgba = np.asarray(obj.meshColor)
            expected = int(round(255 * rgba[0])) << 16 | int(round(255 * rgba[1])) << 8 | int(
                round(255 * rgba[2]))
            assert material.color == expected and material.opacity == pytest.approx(rgba[3])


def test_two_link_primitives_match_urdf_sizes():
    """The bundled arm's boxes, cylinders and spheres keep the URDF dimensions."""
    import coal

    arm = arm_named("two_link_planar")
    scene = RobotScene(arm)
    seen = set()
    for item in scene.items:
        geometry = arm.visual_model.geometryObjects[item.index].geometry
        lowered = item.obj.geometry.lower({})
        if isinstance(geometry, coal.Box):
            seen.add("box")
            np.testing.assert_allclose([lowered["width"], lowered["height"], lowered["depth"]],
                                       2 * np.asarray(geometry.halfSide))
        elif isinstance(geometry, coal.Cylinder):
            seen.add("cylinder")
            assert lowered["height"] == pytest.approx(2 * geometry.halfLength)
            assert lowered["radiusTop"] == pytest.approx(geometry.radius)
            # meshcat cylinders are along y; the intrinsic transform turns y into z.
            R = item.obj.geometry.intrinsic_transform()[:3, :3]
            np.testing.assert_allclose(R @ [0, 1, 0], [0, 0, 1], atol=1e-12)
        elif isinstance(geometry, coal.Sphere):
            seen.add("sphere")
            assert lowered["radius"] == pytest.approx(geometry.radius)
    assert seen, "the bundled arm has primitive visuals"


@pytest.mark.parametrize("name", ARMS)
def test_poses_follow_forward_kinematics(name):
    """Visual poses are oMi[parent] · placement and markers sit at the joint frames, any q."""
    arm = arm_named(name)
    scene = RobotScene(arm, (20.0, 180.0))
    model = arm.model
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = rng.uniform(-2.0, 2.0, arm.n)
        k = rng.uniform(20.0, 180.0, arm.n)
        frame = scene.frame(q, k, q_des=np.full(arm.n, np.nan))
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        for item in scene.items:
            if item.kind in ("visual", "ghost"):
                obj = arm.visual_model.geometryObjects[item.index]
                expected = (data.oMi[obj.parentJoint] * obj.placement).homogeneous
                np.testing.assert_allclose(frame[item.path][0], expected, atol=1e-12)
            elif item.kind == "marker":
                joint = scene.joint_names[item.index]
                fid = model.getFrameId(joint)
                np.testing.assert_allclose(frame[item.path][0][:3, 3],
                                           data.oMf[fid].translation, atol=1e-12)
                np.testing.assert_allclose(frame[item.path][1][:3],
                                           scene.scale.color(k[item.index]))


def test_show_sends_scaled_marker_transforms_and_colours():
    """show() records each marker's pose scaled by r(σ) and its colour from the scale."""
    arm = arm_named("two_link_planar")
    scene = RobotScene(arm, (20.0, 180.0))
    vis, recorder = recorded(scene)
    q = np.array([0.3, -0.8])
    k = np.array([30.0, 170.0])
    scene.show(vis, q, k, q + 0.1)
    frame = scene.frame(q, k, q + 0.1)
    radii = scene.scale.radius(k)
    for item in scene.items:
        full = scene.full_path(item)
        if item.kind == "marker":
            r = radii[item.index]
            expected = frame[item.path][0] @ np.diag([r, r, r, 1.0])
            np.testing.assert_allclose(recorder.transform(full),
                                       column_major(expected))
        elif item.kind in ("visual", "ghost"):
            np.testing.assert_allclose(recorder.transform(full),
                                       column_major(frame[item.path][0]))
    assert radii[1] > radii[0]


def test_ghost_takes_q_where_the_reference_is_missing():
    """NaN entries of q_des pose the ghost at the actual q for that joint."""
    arm = arm_named("two_link_planar")
    scene = RobotScene(arm)
    q = np.array([0.4, 0.2])
    with_nan = scene.frame(q, None, np.array([np.nan, 1.0]))
    explicit = scene.frame(q, None, np.array([0.4, 1.0]))
    for path in scene.paths("ghost"):
        np.testing.assert_allclose(with_nan[path][0], explicit[path][0])


# -- animation and offline HTML ---------------------------------------------------------------

def test_animation_keys_match_interpolated_results():
    """Each frame's keys are the poses/colours/radii at the run's state at that frame time."""
    arm = arm_named("two_link_planar")
    results = make_results(arm, duration=0.5, samples=51)
    scene = RobotScene(arm, (20.0, 180.0))
    fps = 40.0
    animation = build_animation(scene, results, fps=fps)
    times = sample_times(results.t, fps)
    assert times.size == 21
    lowered = {entry["path"]: entry["clip"] for entry in animation.lower()}
    assert all(clip["fps"] == fps for clip in lowered.values())
    f = 7
    q = np.array([np.interp(times[f], results.t, results.q[:, j]) for j in range(arm.n)])
    k = np.array([np.interp(times[f], results.t, results.k[:, j]) for j in range(arm.n)])
    q_des = q + 0.05
    expected = scene.frame(q, k, q_des)
    for item in scene.items:
        if item.kind == "legend":
            continue
        clip = lowered[scene.full_path(item)]
        tracks = {tr["name"]: tr for tr in clip["tracks"]}
        assert [key["time"] for key in tracks[".position"]["keys"]] == list(range(times.size))
        np.testing.assert_allclose(tracks[".position"]["keys"][f]["value"],
                                   expected[item.path][0][:3, 3], atol=1e-9)
        quat = pin.Quaternion(expected[item.path][0][:3, :3]).coeffs()
        got = np.asarray(tracks[".quaternion"]["keys"][f]["value"])
        assert min(np.linalg.norm(got - quat), np.linalg.norm(got + quat)) < 1e-9
        if item.kind == "marker":
            color = tracks[MARKER_MESH_NAME + ".material.color"]
            assert color["type"] == "color"
            np.testing.assert_allclose(color["keys"][f]["value"],
                                       scene.scale.color(k[item.index]), atol=1e-12)
            np.testing.assert_allclose(tracks[".scale"]["keys"][f]["value"],
                                       [scene.scale.radius(k[item.index])] * 3, atol=1e-12)


def test_sample_times_rejects_bad_fps():
    """The frame rate must be positive; the frame grid spans the run from its start."""
    t = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(sample_times(t, 10.0), np.linspace(0.0, 1.0, 11))
    with pytest.raises(ParameterError, match="fps"):
        sample_times(t, 0.0)


def _decoded_commands(page: str) -> list[dict]:
    match = re.search(r"var commands = (\[.*?\]);\n", page, re.S)
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(match.group(1))]


@pytest.mark.parametrize("name", ARMS)
def test_offline_html_is_self_contained(name, tmp_path):
    """The HTML references no external script, style, mesh or URL and embeds every mesh."""
    arm = arm_named(name)
    results = make_results(arm, duration=0.4, samples=21)
    path = write_animation_html(results, tmp_path / "run.html", arm, fps=30)
    page = path.read_text(encoding="utf-8")
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)\s*=", page, re.I)
    urls = set(re.findall(r"(?:https?|wss?|ftp)://[^\s\"'<>)]+", page))
    # Left: an XML namespace name and the template of Viewer.connect(), which the page never
    # calls; neither is fetched.
    assert urls <= {"http://www.w3.org/1999/xhtml", "ws://${location.host}`"}, urls
    assert "viewer.connect(" not in page
    assert "fetch(" not in page.split("<script>\nvar viewer")[1]
    commands = _decoded_commands(page)
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    files = {str(g.meshPath) for g in arm.visual_model.geometryObjects
             if os.path.isfile(str(g.meshPath))}
    embedded = [o["object"].get("data") for o in objects.values()
                if o["object"].get("type") == "_meshfile_object"]
    for geometry in (o for o in objects.values() if o.get("geometries")):
        embedded += [g.get("data") for g in geometry["geometries"] if "data" in g]
    assert len([e for e in embedded if e]) >= len(files)
    assert any(c["type"] == "set_animation" for c in commands)
    assert commands[-1]["type"] == "set_animation"  # after the objects it animates
    assert not list(tmp_path.glob(".*.tmp")), "no temporary file is left"


def test_offline_html_overwrites_atomically_and_resolves_arm_from_meta(tmp_path):
    """Without arm= the arm comes from meta['robot']; the caption shows both ranges.

    The colour bar spans the run's stiffness; the device's range is printed beside it.
    """
    arm = arm_named("two_link_planar")
    results = make_results(arm, duration=0.2, samples=11)
    target = tmp_path / "anim.html"
    target.write_text("old")
    with pytest.raises(OutputExistsError, match=re.escape(str(target)) + ".*overwrite=True"):
        write_animation_html(results, target, fps=20, title="fig2 run")
    assert target.read_text() == "old", "a file of the user's is kept without overwrite=True"
    write_animation_html(results, target, fps=20, title="fig2 run", overwrite=True)
    page = target.read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and "fig2 run" in page
    low, high = np.min(results.k), np.max(results.k)
    assert "vsc-colorbar" in page and f">{low:.4g}<" in page and f">{high:.4g}<" in page
    assert "device range 20–180 N m/rad" in page
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anim.html"]


def test_no_ghost_without_a_position_reference():
    """A run whose q_des is NaN throughout gets no ghost; σ colours still come from k."""
    arm = arm_named("two_link_planar")
    results = make_results(arm, duration=0.2, samples=11)
    results.q_des[:] = np.nan
    scene, vis = build_recorded_scene(results, arm, fps=10)
    assert not scene.ghost and scene.paths("ghost") == []
    assert not [p for p in vis.window.object_paths() if "/ghost/" in p]
    assert len(scene.paths("marker")) == arm.n


@pytest.mark.parametrize("name", ARMS)
def test_arm_from_metadata_is_the_recorded_arm(name):
    """meta['robot'] (source, locked joints) reloads the same arm, locks included."""
    arm = arm_named(name)
    again = resolve_arm(make_results(arm))
    assert again.joint_names == arm.joint_names and again.locked_joints == arm.locked_joints
    assert resolve_arm(make_results(arm), arm) is arm


def test_missing_robot_metadata_needs_an_arm(tmp_path):
    """Results without meta['robot'] and no arm= raise ParameterError asking for the arm."""
    arm = arm_named("two_link_planar")
    results = make_results(arm)
    results.meta.pop("robot")
    with pytest.raises(ParameterError, match="arm"):
        write_animation_html(results, tmp_path / "x.html")


def test_results_with_wrong_joint_count_are_refused():
    """An animation of an n-joint run on an arm with another n raises ParameterError."""
    results = make_results(arm_named("panda"))
    scene = RobotScene(arm_named("two_link_planar"), (1.0, 2.0))
    with pytest.raises(ParameterError, match="joints"):
        build_animation(scene, results)


def test_meshcat_is_used_without_ipython_and_stays_whole():
    """Building scenes does not import IPython; meshcat's own API still works afterwards."""
    code = textwrap.dedent("""
        import sys
        import vsc.viewer.animation, vsc.viewer.live, vsc.viewer.scene
        assert "IPython" not in sys.modules, "IPython was imported"
        import meshcat
        assert meshcat.geometry.Box([1, 1, 1]).lower({})["type"] == "BoxGeometry"
        assert meshcat.Visualizer.__name__ == "Visualizer" and callable(meshcat.viewer_assets_path)
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


# -- live server ------------------------------------------------------------------------------

def _listening(pid: int) -> list[tuple[str, int, str]]:
    """(family, port, hex address) of every TCP socket LISTENing in process `pid`."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        with_target = os.readlink(f"/proc/{pid}/fd/{fd}") if os.path.exists(
            f"/proc/{pid}/fd/{fd}") else ""
        if with_target.startswith("socket:["):
            inodes.add(with_target[8:-1])
    out = []
    for family in ("tcp", "tcp6"):
        with open(f"/proc/net/{family}") as handle:
            next(handle)
            for line in handle:
                fields = line.split()
                address, port = fields[1].split(":")
                if fields[3] == "0A" and fields[9] in inodes:
                    out.append((family, int(port, 16), address))
    return out


def _non_loopback_address() -> str | None:
    try:
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.connect(("192.0.2.1", 9))  # no packet is sent for UDP connect
        address = probe.getsockname()[0]
        probe.close()
    except OSError:
        return None
    return None if address.startswith("127.") else address


def _refused(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=2):
            return False
    except OSError:
        return True


@pytest.fixture(scope="module")
def live():
    """One live viewer of the two-link arm, shared by the tests that only use it."""
    arm = arm_named("two_link_planar")
    results = make_results(arm, duration=0.3, samples=31)
    viewer = view_results(results, port=17300, block=False, on_url=lambda url: None)
    yield viewer, results
    viewer.close()


def test_live_server_listens_on_loopback_only_and_stops_cleanly():
    """Web and ZMQ sockets bind 127.0.0.1 only; close() ends the process and frees the port."""
    with LiveViewer(17100, verbose=False) as viewer:
        listening = _listening(viewer.pid)
        ports = {port for _, port, _ in listening}
        assert viewer.port in ports and int(viewer.zmq_url.rsplit(":", 1)[1]) in ports
        assert all(fam == "tcp" and addr == "0100007F" for fam, _, addr in listening), listening
        assert viewer.url == f"http://127.0.0.1:{viewer.port}/static/"
        with urllib.request.urlopen(viewer.url, timeout=10) as reply:
            assert reply.status == 200 and b"MeshCat" in reply.read()
        other = _non_loopback_address()
        if other is not None:
            assert _refused(other, viewer.port)
        pid, port = viewer.pid, viewer.port
    assert viewer.closed and viewer._proc.returncode is not None
    assert not os.path.exists(f"/proc/{pid}")
    assert _refused("127.0.0.1", port)
    with pytest.raises(ViewerError, match="closed"):
        viewer.static_html()


def test_live_server_skips_a_port_in_use():
    """A taken port is skipped: the server takes the next free one and serves the page."""
    blocker = socket.socket()
    blocker.bind(("127.0.0.1", 0))
    blocker.listen(1)
    taken = blocker.getsockname()[1]
    try:
        with LiveViewer(taken, verbose=False) as viewer:
            assert viewer.port != taken and viewer.port > taken
            with urllib.request.urlopen(viewer.url, timeout=10) as reply:
                assert reply.status == 200
    finally:
        blocker.close()


@pytest.mark.parametrize("ending", ["normal", "hard"])
def test_no_orphan_server_after_the_parent_exits(ending, tmp_path):
    """A parent that exits without close() (atexit) or is gone hard (watchdog) leaves none."""
    script = tmp_path / "parent.py"
    exit_line = "sys.exit(0)" if ending == "normal" else "os._exit(0)"
    script.write_text(textwrap.dedent(f"""
        import os, sys
        from vsc.viewer import LiveViewer
        viewer = LiveViewer(17200, verbose=False)
        print(viewer.pid, flush=True)
        {exit_line}
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=120, check=True)
    pid = int(out.stdout.split()[0])
    deadline = time.monotonic() + 30.0
    while os.path.exists(f"/proc/{pid}") and time.monotonic() < deadline:
        with open(f"/proc/{pid}/stat") as handle:
            if handle.read().split(")")[-1].split()[0] == "Z":
                break  # exited; only its zombie waits for the init process to reap it
        time.sleep(0.1)
    if os.path.exists(f"/proc/{pid}"):
        with open(f"/proc/{pid}/stat") as handle:
            assert handle.read().split(")")[-1].split()[0] == "Z"


def test_live_playback_leaves_the_final_pose_on_the_server(live):
    """After play(), the server's scene holds the poses of the run's last sample."""
    viewer, results = live
    assert viewer.scene is not None and viewer.scene.n == results.n
    assert viewer.play(results, speed=50.0, loop=2) >= 2  # each pass ends on the last sample
    frames = viewer.play(results, speed=3.0)
    assert frames >= 1
    page = viewer.static_html()
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', page)
    commands = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
    transforms = {c["path"]: c["matrix"] for c in commands if c["type"] == "set_transform"}
    final = viewer.scene.frame(results.q[-1], results.k[-1], results.q_des[-1])
    for path in viewer.scene.paths("visual"):
        got = transforms[viewer.scene.full_path(path)]
        np.testing.assert_allclose(got, column_major(final[path][0]), atol=1e-6)


def test_blocking_view_serves_for_the_given_duration_then_stops():
    """view_results(block=True, duration=...) plays, serves, then stops its server."""
    arm = arm_named("two_link_planar")
    urls = []
    viewer = view_results(make_results(arm, duration=0.2, samples=21), port=17600,
                          duration=0.5, on_url=urls.append)
    assert urls == [viewer.url] and viewer.closed
    assert not os.path.exists(f"/proc/{viewer.pid}")


def test_live_viewer_rejects_bad_port_unloaded_use_and_wrong_runs(live):
    """Bad ports raise ParameterError; show() before load() and wrong runs are refused."""
    viewer, results = live
    with pytest.raises(ParameterError, match="port"):
        LiveViewer(0)
    with pytest.raises(ParameterError, match="joints"):
        viewer.play(make_results(arm_named("panda")))
    scene, viewer.scene = viewer.scene, None
    try:
        with pytest.raises(ViewerError, match="load"):
            viewer.show(np.zeros(2))
    finally:
        viewer.scene = scene


# -- real browser -----------------------------------------------------------------------------

needs_browser = pytest.mark.skipif(not vsc_browser.available(),
                                   reason="needs /usr/bin/chromium and playwright")


def _wait_scene(page, path: list[str], meshes: int, timeout: float = 40000) -> dict:
    page.wait_for_function(
        "([path, n]) => { try { let c = 0; viewer.scene_tree.find(path).object.traverse("
        "o => { if (o.isMesh) c++; }); return c >= n; } catch (e) { return false; } }",
        arg=[path, meshes], timeout=timeout)
    return page.evaluate(vsc_browser.COUNT_JS, path)


@needs_browser
@pytest.mark.browser
def test_browser_draws_the_offline_animation(chromium, tmp_path):
    """Chromium draws the offline page with no network: arm, markers, legend, animated colour."""
    arm = arm_named("two_link_planar")
    results = make_results(arm, duration=1.0, samples=101)
    scene, vis = build_recorded_scene(results, arm, fps=30)
    path = tmp_path / "anim.html"
    path.write_text(vis.static_html(), encoding="utf-8")
    n_visual = len(arm.visual_model.geometryObjects)
    root = scene.root.strip("/").split("/")
    with vsc_browser.new_page(chromium) as page:
        requests = []
        page.on("request", lambda r: requests.append(r.url))
        page.goto(path.as_uri(), wait_until="commit", timeout=60000)
        page.wait_for_function("window.vsc && window.vsc.loaded", timeout=60000)
        assert page.evaluate("window.vsc.errors") == []
        visual = _wait_scene(page, root + ["visual"], n_visual)
        assert visual["meshes"] == n_visual
        markers = page.evaluate(vsc_browser.COUNT_JS, root + ["stiffness"])
        assert markers["named_markers"] == arm.n
        assert page.evaluate(vsc_browser.COUNT_JS, root + ["legend"])["sprites"] == 3
        # The animation drives the marker colour: it follows σ(t) at two instants.
        colour_js = ("([path, t]) => { viewer.animator.pause(); viewer.animator.seek(t); "
                     "let c = null; viewer.scene_tree.find(path).object.traverse(o => { "
                     "if (o.name === 'vsc_marker') c = o.material.color.toArray(); });"
                     " return c; }")
        marker = root + ["stiffness", scene.joint_names[0]]
        for t in (0.2, 0.6):
            got = page.evaluate(colour_js, [marker, t])
            k = np.interp(t, results.t, results.k[:, 0])
            np.testing.assert_allclose(got, scene.scale.color(k), atol=0.02)
        page.wait_for_timeout(300)
        png = page.screenshot()
    colours, _ = vsc_browser.pixel_stats(png)
    assert colours > 200 and vsc_browser.saturated_fraction(png) > 0.002
    assert [u for u in requests if u != path.as_uri()] == [], requests


@needs_browser
@pytest.mark.browser
def test_browser_page_controls_pause_play_and_seek(chromium, tmp_path):
    """The page's controls work: pause stops the clock, the slider seeks, play resumes."""
    arm = arm_named("two_link_planar")
    results = make_results(arm, duration=4.0, samples=401)
    results.t[:] += 1.5  # the readout shows the simulated time, t0 included
    path = write_animation_html(results, tmp_path / "anim.html", arm, fps=30)
    with vsc_browser.new_page(chromium) as page:
        page.goto(path.as_uri(), wait_until="commit", timeout=60000)
        page.wait_for_function("window.vsc && window.vsc.loaded && window.vsc.controls",
                               timeout=60000)
        assert "5.500 s" in page.inner_text("#vsc-controls")
        page.wait_for_function("window.vsc.controls.time() > 1.6", timeout=20000)
        assert page.inner_text("#vsc-play") == "Pause"
        page.click("#vsc-play")
        assert page.inner_text("#vsc-play") == "Play"
        paused = page.evaluate("window.vsc.controls.time()")
        page.wait_for_timeout(400)
        assert page.evaluate("window.vsc.controls.time()") == paused
        page.fill("#vsc-scrub", "2.25")  # seek to t0 + 2.25 s
        page.wait_for_timeout(100)
        assert page.evaluate("window.vsc.controls.time()") == pytest.approx(3.75, abs=1e-6)
        assert page.inner_text("#vsc-time") == "t = 3.750 s"
        page.click("#vsc-play")
        page.wait_for_function("window.vsc.controls.time() > 3.9", timeout=20000)
        assert page.inner_text("#vsc-play") == "Pause"
        page.evaluate("viewer.animator.pause(); viewer.animator.seek(0.5)")  # meshcat's own
        page.wait_for_timeout(100)
        assert page.inner_text("#vsc-time") == "t = 2.000 s"


@needs_browser
@pytest.mark.browser
def test_browser_draws_the_live_scene(chromium, live):
    """Chromium on the live server's page receives the scene over the websocket and draws it."""
    viewer, results = live
    arm = arm_named("two_link_planar")
    root = viewer.scene.root.strip("/").split("/")
    n_visual = len(arm.visual_model.geometryObjects)
    with vsc_browser.new_page(chromium) as page:
        page.goto(viewer.url, wait_until="commit", timeout=60000)
        counts = _wait_scene(page, root + ["visual"], n_visual)
        assert counts["meshes"] == n_visual
        viewer.show(results.q[-1], results.k[-1], results.q_des[-1])
        # The new pose reaches the page: the last link's node moves to its FK position.
        last = viewer.scene.paths("visual")[-1]
        expected = viewer.scene.frame(results.q[-1], results.k[-1])[last][0][:3, 3]
        page.wait_for_function(
            "([p, x]) => { const o = viewer.scene_tree.find(p).object.position;"
            " return Math.abs(o.x - x[0]) + Math.abs(o.y - x[1]) + Math.abs(o.z - x[2]) < 1e-5; }",
            arg=[root + last.split("/"), [float(v) for v in expected]], timeout=20000)
        markers = page.evaluate(vsc_browser.COUNT_JS, root + ["stiffness"])
        assert markers["named_markers"] == arm.n
        page.wait_for_timeout(500)
        png = page.screenshot()
    colours, _ = vsc_browser.pixel_stats(png)
    assert colours > 200 and vsc_browser.saturated_fraction(png) > 0.002


# -- limits of the offline page and of the live viewer --------------------------------------

def test_frame_rate_is_capped_for_long_runs():
    """A run longer than MAX_FRAMES / fps gets MAX_FRAMES frames at a lower rate, with a note.

    A short one keeps its rate; fps outside FPS_RANGE is refused with the range.
    """
    from vsc.viewer.animation import FPS_RANGE, MAX_FRAMES, frame_rate

    arm = arm_named("two_link_planar")
    short = make_results(arm, duration=2.0, samples=21)
    assert frame_rate(short, 30.0) == (30.0, None)
    long = make_results(arm, duration=1000.0, samples=101)
    fps, note = frame_rate(long, 30.0)
    assert sample_times(long.t, fps).size == MAX_FRAMES
    assert "3600 frames" in note and "30" in note
    assert frame_rate(long, 30.0, max_frames=None) == (30.0, None)
    for bad in (0.0, -1.0, FPS_RANGE[1] * 2, float("nan"), float("inf")):
        with pytest.raises(ParameterError, match=r"fps .* in \[0\.01, 240\]"):
            frame_rate(short, bad)


def test_offline_page_of_a_long_run_is_decimated(tmp_path):
    """A run longer than max_frames / fps is written with max_frames frames, with a note.

    (MAX_FRAMES is the default, see the frame-rate test.)
    """
    arm = arm_named("two_link_planar")
    results = make_results(arm, duration=1000.0, samples=101)
    notes = []
    page = write_animation_html(results, tmp_path / "long.html", arm, note=notes.append,
                                max_frames=200)
    commands = _decoded_commands(page.read_text(encoding="utf-8"))
    animation = next(c for c in commands if c["type"] == "set_animation")
    keys = animation["animations"][0]["clip"]["tracks"][0]["keys"]
    assert len(keys) == 200 and len(notes) == 1 and "200 frames" in notes[0]


def test_pages_and_plots_carry_the_vsc_mark(tmp_path):
    """The page and the plot vsc writes carry vsc's mark (so --force may replace them)."""
    from vsc._io import written_by_vsc
    from vsc.viewer import plot_fig2

    arm = arm_named("two_link_planar")
    results = make_results(arm, duration=0.2, samples=11)
    page = write_animation_html(results, tmp_path / "a.html", arm)
    assert written_by_vsc(page)
    for suffix in (".png", ".pdf", ".svg"):
        assert written_by_vsc(plot_fig2(results, tmp_path / f"p{suffix}"))
    (tmp_path / "mine.png").write_bytes(b"\x89PNG not vsc's")
    assert not written_by_vsc(tmp_path / "mine.png")


def test_one_ctrl_c_during_the_replay_stops_the_live_viewer(monkeypatch):
    """view_results(block=True): a Ctrl-C during play() returns at once (no second Ctrl-C)."""
    import threading

    from vsc.viewer import live

    def interrupted_play(self, results, **kwargs):
        self.interrupted = True  # what play() does when Ctrl-C arrives
        return 0

    monkeypatch.setattr(live.LiveViewer, "play", interrupted_play)
    arm = arm_named("two_link_planar")
    results = make_results(arm, duration=0.2, samples=11)
    done = []
    thread = threading.Thread(target=lambda: done.append(
        live.view_results(results, arm, block=True, on_url=lambda url: None)), daemon=True)
    thread.start()
    thread.join(60)
    assert done and done[0].closed
