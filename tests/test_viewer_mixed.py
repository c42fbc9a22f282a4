"""The 3-D viewer on mixed arms: variable, elastic and rigid joints are drawn apart.

Issue 19: a joint of a :class:`vsc.stiffness.PerJointStiffness` arm is "variable" (its σ is
commanded), "elastic" (a series-elastic spring of fixed k) or, once the layout allows it,
"rigid". The run records the kinds (``meta["plant"]["joint_stiffness_kinds"]``); the
viewer colours and sizes only the variable joints by σ, draws an elastic joint as a grey
sphere of fixed size and a rigid one as a dark cube, and spans its colour scale over the
variable joints' σ alone.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import pytest

import vsc
from vsc.exceptions import ParameterError
from vsc.simulation import Results
from vsc.stiffness import ConstantStiffness, DirectStiffness, PerJointStiffness
from vsc.viewer import RobotScene, build_animation, view_results, write_animation_html
from vsc.viewer._data import joint_kinds
from vsc.viewer.animation import build_recorded_scene, sample_times
from vsc.viewer.markers import ELASTIC_COLOR, RIGID_COLOR, StiffnessScale
from vsc.viewer.scene import MARKER_MESH_NAME

sys.path.insert(0, str(Path(__file__).parent / "browser"))
import vsc_browser  # noqa: E402
from test_stiffness import CASES, IDS, N  # noqa: E402

FPS = 200.0
COLOUR_TRACK = MARKER_MESH_NAME + ".material.color"


@pytest.fixture(scope="module")
def mixed() -> Results:
    """A short two_link_mixed run: joint 1 antagonistic exponential, joint 2 constant k."""
    return vsc.run_scenario(vsc.load_scenario("two_link_mixed").with_simulation(duration=0.05))


@pytest.fixture(scope="module")
def single() -> Results:
    """A short run of the single-model fig2 scenario (every joint variable)."""
    return vsc.run_scenario(vsc.load_scenario("fig2").with_simulation(duration=0.05))


def _with_sigma(results: Results, joint: int, k: np.ndarray) -> Results:
    """A copy of `results` whose joint `joint` has stiffness (and reference) `k`."""
    out = copy.deepcopy(results)
    out.k[:, joint] = k
    out.k_des[:, joint] = k[::-1]
    return out


def _track(scene: RobotScene, animation, path: str, name: str) -> np.ndarray:
    """The values of one animation track of a scene node, one row per frame."""
    lowered = {entry["path"]: entry["clip"] for entry in animation.lower()}
    tracks = {tr["name"]: tr for tr in lowered[scene.full_path(path)]["tracks"]}
    return np.array([key["value"] for key in tracks[name]["keys"]], dtype=float)


def _distance_to_map(scale: StiffnessScale, rgb: np.ndarray) -> float:
    """Distance in RGB of a colour from the scale's blue-to-red segment."""
    soft, stiff = np.asarray(scale.soft_color), np.asarray(scale.stiff_color)
    d = stiff - soft
    x = np.clip(np.dot(rgb - soft, d) / np.dot(d, d), 0.0, 1.0)
    return float(np.linalg.norm(rgb - (soft + x * d)))


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_every_model_names_its_joints_variable_or_elastic(case):
    """A model with a stiffness input is "variable" on every joint, one without "elastic"."""
    model = case.make()
    expected = "variable" if model.has_stiffness_input else "elastic"
    assert model.joint_stiffness_kinds(N) == (expected,) * N
    assert (expected == "elastic") == (case.name == "constant")


def test_a_mixed_model_names_each_joint_by_its_own_model():
    """PerJointStiffness answers joint by joint: its constant joints are the elastic ones."""
    rng = np.random.default_rng(11)
    constant = rng.random(7) < 0.5
    assert constant.any() and not constant.all()  # both kinds on this draw
    models = [ConstantStiffness(float(rng.uniform(20, 300))) if c else DirectStiffness()
              for c in constant]
    kinds = PerJointStiffness.of(models).joint_stiffness_kinds(7)
    assert kinds == tuple("elastic" if c else "variable" for c in constant)


def test_a_mixed_run_records_each_joints_kind(mixed, single, tmp_path):
    """meta["plant"] names joint 1 variable and joint 2 elastic; a saved file keeps it."""
    assert mixed.meta["plant"]["joint_stiffness_kinds"] == ["variable", "elastic"]
    assert single.meta["plant"]["joint_stiffness_kinds"] == ["variable", "variable"]
    loaded = Results.load(mixed.save(tmp_path / "mixed.npz"))
    assert joint_kinds(loaded, 2) == ("variable", "elastic")
    # A file from before the kinds were recorded: every joint variable.
    old = copy.deepcopy(mixed)
    del old.meta["plant"]["joint_stiffness_kinds"]
    assert joint_kinds(old, 2) == ("variable", "variable")
    old.meta.pop("plant")
    assert joint_kinds(old, 2) == ("variable", "variable")


def test_elastic_marker_is_fixed_and_the_variable_one_follows_sigma(mixed):
    """Joint 2's sphere keeps a grey off the colour map and one radius; joint 1's follows σ."""
    rng = np.random.default_rng(7)
    sigma = rng.uniform(100.0, 200.0) + rng.uniform(20.0, 60.0) * np.sin(40.0 * mixed.t)
    results = _with_sigma(mixed, 0, sigma)  # joint 2 keeps its spring's k = 60 N m/rad
    scene, _ = build_recorded_scene(results, fps=FPS)
    assert scene.joint_kinds == ("variable", "elastic")
    animation = build_animation(scene, results, fps=FPS)
    times = sample_times(results.t, FPS)
    variable, elastic = (f"stiffness/{name}" for name in scene.joint_names)

    grey = _track(scene, animation, elastic, COLOUR_TRACK)
    np.testing.assert_allclose(grey, np.broadcast_to(ELASTIC_COLOR, grey.shape))
    assert _distance_to_map(scene.scale, grey[0]) > 0.2
    radius = _track(scene, animation, elastic, ".scale")
    np.testing.assert_allclose(radius, scene.elastic_radius)
    assert scene.scale.radius_min < scene.elastic_radius < scene.scale.radius_max

    k = np.interp(times, results.t, sigma)
    colours = _track(scene, animation, variable, COLOUR_TRACK)
    np.testing.assert_allclose(colours, scene.scale.color(k), atol=1e-12)
    radii = _track(scene, animation, variable, ".scale")[:, 0]
    np.testing.assert_allclose(radii, scene.scale.radius(k), atol=1e-12)
    assert np.ptp(colours[:, 0]) > 0.3  # the variable joint's colour does change


def test_the_colour_scale_spans_the_variable_joints_only(mixed):
    """The scale's range is joint 1's σ and σ_des; joint 2's k lies outside it."""
    sigma = np.linspace(150.0, 250.0, mixed.t.size)
    results = _with_sigma(mixed, 0, sigma)
    scene, vis = build_recorded_scene(results, fps=FPS)
    assert (scene.scale.low, scene.scale.high) == (150.0, 250.0)
    assert not scene.scale.low <= results.k[0, 1] <= scene.scale.high
    page = vis.window.overlay_html
    assert 'id="vsc-colorbar"' in page
    assert 'id="vsc-elastic-mark"' in page and "elastic joint" in page
    assert scene.joint_names[1] in page.split('id="vsc-elastic-mark"')[1].split("</div>")[0]
    assert "vsc-rigid-mark" not in page
    assert [it.path for it in scene.items if it.kind == "legend"].count("legend/elastic") == 1


def test_a_single_model_run_is_drawn_as_before(single):
    """fig2: every joint variable, every sphere on the colour map, no kind legend."""
    scene, vis = build_recorded_scene(single, fps=FPS)
    assert scene.joint_kinds == ("variable",) * scene.n
    k = np.concatenate([single.k.ravel(), single.k_des.ravel()])
    k = k[np.isfinite(k)]
    expected = StiffnessScale.from_values(k)
    assert (scene.scale.low, scene.scale.high) == (expected.low, expected.high)
    animation = build_animation(scene, single, fps=FPS)
    times = sample_times(single.t, FPS)
    for j, name in enumerate(scene.joint_names):
        colours = _track(scene, animation, f"stiffness/{name}", COLOUR_TRACK)
        kj = np.interp(times, single.t, single.k[:, j])
        np.testing.assert_allclose(colours, scene.scale.color(kj), atol=1e-12)
    assert "-mark" not in vis.window.overlay_html
    assert not any(it.path in ("legend/elastic", "legend/rigid") for it in scene.items)


def test_a_rigid_joint_gets_a_dark_cube_and_no_sphere(single):
    """Kind "rigid": no stiffness sphere, a cube posed with its joint frame, a legend line."""
    results = copy.deepcopy(single)
    results.meta["plant"]["joint_stiffness_kinds"] = ["rigid", "variable"]
    scene, vis = build_recorded_scene(results, fps=FPS)
    first, second = scene.joint_names
    paths = {it.path: it for it in scene.items}
    assert f"stiffness/{first}" not in paths and f"stiffness/{second}" in paths
    assert paths[f"rigid/{first}"].kind == "rigid"
    assert paths[f"rigid/{first}"].obj.material.color == sum(
        int(round(255 * c)) << s for c, s in zip(RIGID_COLOR, (16, 8, 0)))
    rng = np.random.default_rng(3)
    q = rng.uniform(-2.0, 2.0, scene.n)
    pose, rgba = scene.frame(q, results.k[0])[f"rigid/{first}"]
    assert rgba is None
    np.testing.assert_allclose(pose, scene.joint_placements(q)[0])
    assert scene.marker_radii(results.k[0])[0] == 0.0
    assert 'id="vsc-rigid-mark"' in vis.window.overlay_html
    assert "legend/rigid" in scene.legend_placements()
    # Without any variable joint there is no colour bar, only the kinds' lines.
    results.meta["plant"]["joint_stiffness_kinds"] = ["rigid", "elastic"]
    scene, vis = build_recorded_scene(results, fps=FPS)
    assert "vsc-colorbar" not in vis.window.overlay_html
    assert not any(p.startswith("legend/bar") for p in scene.legend_placements())
    assert {"legend/rigid", "legend/elastic"} <= set(scene.legend_placements())


@pytest.mark.parametrize("kinds", [["variable"], ["variable", "spring"], "variable"])
def test_unknown_or_misshapen_kinds_are_refused(single, kinds):
    """A kinds list of another length or with an unknown kind raises ParameterError."""
    results = copy.deepcopy(single)
    results.meta["plant"]["joint_stiffness_kinds"] = kinds
    with pytest.raises(ParameterError, match="joint_stiffness_kinds"):
        joint_kinds(results, 2)
    with pytest.raises(ParameterError, match="joint_kinds"):
        RobotScene(vsc.load_arm("two_link_planar"), (1.0, 2.0), joint_kinds=kinds)


def test_the_live_viewer_draws_the_runs_kinds(mixed):
    """view_results loads the mixed run with joint 2 elastic: its sphere grey, fixed size."""
    viewer = view_results(mixed, port=17400, block=False, on_url=lambda url: None)
    try:
        scene = viewer.scene
        assert scene.joint_kinds == ("variable", "elastic")
        pose = scene.frame(mixed.q[-1], mixed.k[-1])
        np.testing.assert_allclose(pose[f"stiffness/{scene.joint_names[1]}"][1][:3],
                                   ELASTIC_COLOR)
        assert scene.marker_radii(mixed.k[-1])[1] == scene.elastic_radius
    finally:
        viewer.close()


needs_browser = pytest.mark.skipif(not vsc_browser.available(),
                                   reason="needs /usr/bin/chromium and playwright")


@needs_browser
@pytest.mark.browser
def test_browser_legend_names_the_elastic_mark(chromium, mixed, tmp_path):
    """Chromium shows the mixed page: two spheres, the elastic one grey, the legend naming it."""
    path = write_animation_html(mixed, tmp_path / "mixed.html", fps=60)
    scene = RobotScene(vsc.load_arm("two_link_planar"), None)
    root = scene.root.strip("/").split("/")
    with vsc_browser.new_page(chromium) as page:
        page.goto(path.as_uri(), wait_until="commit", timeout=60000)
        page.wait_for_function("window.vsc && window.vsc.loaded", timeout=60000)
        assert page.evaluate("window.vsc.errors") == []
        legend = page.inner_text("#vsc-elastic-mark")
        assert "grey sphere" in legend and "elastic joint" in legend
        assert scene.joint_names[1] in legend
        assert page.is_visible("#vsc-elastic-mark")
        page.wait_for_function(
            "(p) => { try { let c = 0; viewer.scene_tree.find(p).object.traverse("
            "o => { if (o.name === 'vsc_marker') c++; }); return c >= 2; } "
            "catch (e) { return false; } }", arg=root + ["stiffness"], timeout=40000)
        colour = page.evaluate(
            "(p) => { let c = null; viewer.animator.pause(); viewer.animator.seek(0.02);"
            " viewer.scene_tree.find(p).object.traverse(o => { if (o.name === 'vsc_marker')"
            " c = o.material.color.toArray(); }); return c; }",
            root + ["stiffness", scene.joint_names[1]])
        np.testing.assert_allclose(colour, ELASTIC_COLOR, atol=0.02)
