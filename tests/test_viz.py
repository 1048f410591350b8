"""The meshcat viewer: drawings, path files, and the page in a real headless Chromium.

Browser tests drive Debian's chromium (``/usr/bin/chromium``, or ``$DCPLAN_CHROMIUM``) through
Playwright; they fail (never skip) when it is missing. They open the static HTML from ``file://``
with every other request blocked, and the live page from a real meshcat server on 127.0.0.1, and
check the pixels: arm, obstacle and collision colours where the scene file and our FK put them.
"""

from __future__ import annotations

import colorsys
import io
import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dcplan import viz
from dcplan.cli import main
from dcplan.errors import ConfigurationError
from dcplan.groundtruth import GroundTruth
from dcplan.kinematics import Kinematics
from dcplan.pathfile import PathFileError, load_path, parse_path
from dcplan.scene import Scene
from dcplan.transforms import matrix_from_quat
from dcplan.urdf import load_chain

CHROMIUM = os.environ.get("DCPLAN_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox", "--headless", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
    "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
]
VIEWPORT = {"width": 960, "height": 640}
NEXT_FRAMES = "new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => requestAnimationFrame(r))))"


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def demo_path(demo_scene: Scene) -> np.ndarray:
    """Three waypoints in the demo scene: free, in collision, free (by ground truth)."""
    rng = np.random.default_rng(0)
    q = rng.uniform(demo_scene.lower, demo_scene.upper, size=(60, demo_scene.dof))
    gt = GroundTruth(demo_scene)
    labels = gt.check(q)
    gt.close()
    free, hit = q[~labels], q[labels]
    return np.stack([free[0], hit[0], free[1]])


@pytest.fixture(scope="module")
def path_file(demo_scene: Scene, demo_path: np.ndarray, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("path") / "PATH.json"
    out.write_text(json.dumps({"scene": "demo", "fingerprint": demo_scene.fingerprint,
                               "waypoints": demo_path.tolist(), "planner": "test", "time_s": 0.1}))
    return out


@pytest.fixture(scope="module")
def chromium():
    """A headless Chromium (Playwright, Debian's binary); fails with a clear message if missing."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f"browser tests need Chromium at {CHROMIUM} (apt-get install -y chromium, or set "
                    "DCPLAN_CHROMIUM); they are not skipped", pytrace=False)
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail("browser tests need Playwright (pip install playwright); they are not skipped", pytrace=False)
    pw = sync_playwright().start()
    browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
    try:
        yield browser
    finally:
        browser.close()
        pw.stop()


# --------------------------------------------------------------------------- pixels


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float64) / 255.0


def _hsv(rgb: np.ndarray) -> np.ndarray:
    import matplotlib.colors

    return matplotlib.colors.rgb_to_hsv(rgb)


def _hue(color: int) -> float:
    r, g, b = ((color >> 16) & 0xFF) / 255, ((color >> 8) & 0xFF) / 255, (color & 0xFF) / 255
    return colorsys.rgb_to_hsv(r, g, b)[0]


def _like(hsv: np.ndarray, color: int, tol: float = 0.035) -> np.ndarray:
    """Mask of pixels with the hue of ``color`` (any shade of it), saturated enough to be paint."""
    d = np.abs(hsv[..., 0] - _hue(color))
    d = np.minimum(d, 1.0 - d)
    return (d < tol) & (hsv[..., 1] > 0.3) & (hsv[..., 2] > 0.12)


def _project(page, points: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N, 2) of world points (N, 3) metres, through the page's meshcat camera."""
    js = """(pts) => {
        const T = MeshCat.THREE;
        viewer.scene.updateMatrixWorld(true);
        viewer.camera.updateMatrixWorld(true);
        const r = viewer.renderer.domElement.getBoundingClientRect();
        return pts.map(p => {
            const v = new T.Vector3(p[0], p[1], p[2]).applyMatrix4(viewer.scene.matrixWorld).project(viewer.camera);
            return [r.left + (v.x + 1) / 2 * r.width, r.top + (1 - v.y) / 2 * r.height];
        });
    }"""
    return np.array(page.evaluate(js, np.asarray(points).tolist()))


def _share_at(mask: np.ndarray, xy: np.ndarray, half: int = 4) -> float:
    x, y = round(float(xy[0])), round(float(xy[1]))
    win = mask[max(0, y - half): y + half + 1, max(0, x - half): x + half + 1]
    return float(win.mean()) if win.size else 0.0


def _seek(page, t: float) -> None:
    page.evaluate(f"viewer.animator.pause(); viewer.animator.seek({t})")
    page.evaluate(NEXT_FRAMES)


def _bare_screenshot(page) -> np.ndarray:
    """Screenshot (H, W, 3) of the canvas alone: overlays (controls, legend) hidden."""
    page.evaluate("""() => {
        viewer.gui.domElement.style.display = 'none';
        const legend = document.getElementById('dcplan-legend');
        if (legend) legend.style.display = 'none';
    }""")
    page.evaluate(NEXT_FRAMES)
    return _pixels(page.screenshot())


def _check_picture(page, scene: Scene, q: np.ndarray, rgb: np.ndarray) -> dict[str, int]:
    """Assert the scene is drawn where the scene file and FK say, at configuration ``q``."""
    hsv = _hsv(rgb)
    background = np.array(viz.BACKGROUND_RGB)
    drawn = np.abs(rgb - background).max(axis=-1) > 0.04
    assert drawn.mean() > 0.2, f"only {100 * drawn.mean():.1f} % of the canvas differs from the background"
    counts = {}
    # Every arm: its colour is on screen, and at the centre of mass of its links 1..7 (our FK).
    com = Kinematics(scene).features(q).reshape(len(scene.arms), -1, 3)
    for a in range(len(scene.arms)):
        mask = _like(hsv, viz.arm_color(a))
        counts[f"arm_{a}"] = int(mask.sum())
        assert mask.sum() > 300, f"arm {a}: {mask.sum()} pixels of its colour"
        hits = [_share_at(mask, xy) > 0.25 for xy in _project(page, com[a])]
        assert sum(hits) >= 4, f"arm {a}: only {sum(hits)} of 7 link centres show the arm's colour"
    # Obstacles: orange where the scene file puts them (allow one or two hidden behind an arm).
    orange = _like(hsv, viz.OBSTACLE_COLOR)
    centres = np.array([o.position for o in scene.obstacles])
    seen = [_share_at(orange, xy) > 0.5 for xy in _project(page, centres)]
    assert sum(seen) >= len(seen) - 2, f"obstacles seen at their positions: {seen}"
    counts["obstacles_seen"] = sum(seen)
    # The floor: its colour at the projected floor point in front of the arm bases.
    floor_px = np.abs(rgb - np.array([0xC9, 0xCC, 0xD1]) / 255).max(axis=-1) < 0.12
    lo = np.array([a.base for a in scene.arms]).min(axis=0)
    spot = _project(page, [[lo[0], lo[1] - 0.9, 0.0]])[0]
    assert _share_at(floor_px | (hsv[..., 1] < 0.15), spot, 6) > 0.8, "no floor in front of the arms"
    return counts


# --------------------------------------------------------------------------- no browser


def test_interpolate_bounds_steps_and_keeps_waypoints():
    w = np.array([[0.0, 0.0], [1.0, -0.5], [1.0, -0.5], [0.0, 0.3]])
    frames, index = viz.interpolate(w, step=0.1)
    assert np.array_equal(frames[index], w)
    assert np.abs(np.diff(frames, axis=0)).max() <= 0.1 + 1e-12
    assert index.tolist() == [0, 10, 11, 21]
    capped, cap_index = viz.interpolate(w, step=0.001, max_frames=50)
    assert len(capped) <= 50 and np.array_equal(capped[cap_index], w)
    one, one_index = viz.interpolate(w[:1])
    assert one.shape == (1, 2) and one_index.tolist() == [0]
    with pytest.raises(ValueError, match="step"):
        viz.interpolate(w, step=0.0)


def test_quaternions_from_matrices_round_trip():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    # Include the awkward ones: half turns about skew axes (w = 0) and the identity.
    q[:3] = [[0.70710678, 0.70710678, 0.0, 0.0], [0.0, 0.6, 0.8, 0.0], [0.0, 0.0, 0.0, 1.0]]
    r = matrix_from_quat(q)
    back = viz._quat_xyzw(r)
    assert np.allclose(matrix_from_quat(back), r, atol=1e-12)
    assert np.allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)


def test_colliding_links_agree_with_check(demo_scene):
    rng = np.random.default_rng(1)
    q = rng.uniform(demo_scene.lower, demo_scene.upper, size=(40, demo_scene.dof))
    gt = GroundTruth(demo_scene)
    labels = gt.check(q)
    links = [gt.colliding_links(row) for row in q]
    gt.close()
    assert 0 < labels.sum() < len(q)
    assert [bool(s) for s in links] == labels.tolist()
    assert all(0 <= a < 2 and 0 <= k < 8 for s in links for a, k in s)


def test_drawing_marks_collisions_per_frame(demo_scene, demo_path):
    d = viz.draw(demo_scene, demo_path, step=0.05)
    assert d.animated and d.frames.shape[1] == demo_scene.dof
    assert np.array_equal(d.frames[d.waypoint_frames], demo_path)
    hit_frames = d.colliding_frames
    assert d.waypoint_frames[1] in hit_frames and 0 not in hit_frames and len(d.frames) - 1 not in hit_frames
    gt = GroundTruth(demo_scene)
    assert np.array_equal(gt.check(d.frames), d.colliding.any(axis=(1, 2)))
    gt.close()
    objects = {c.path.lower() for c in d.commands if type(c).__name__ == "SetObject"}
    for a in range(2):
        for k in range(8):
            hit = f"/meshcat/dcplan/arms/arm_{a}/link_{k}/hit"
            assert (hit in objects) == bool(d.colliding[:, a, k].any())
    assert "/meshcat/dcplan/traces/arm_1" in objects and len([o for o in objects if "/obstacles/" in o]) == 8
    assert sum(type(c).__name__ == "SetAnimation" for c in d.commands) == 1
    still = viz.draw(demo_scene, collisions=False, trace=False)
    assert not still.animated and not any(type(c).__name__ == "SetAnimation" for c in still.commands)


def test_html_has_no_external_references(demo_scene, tmp_path):
    out = tmp_path / "v.html"
    viz.write_html(demo_scene, None, out, collisions=False)
    text = out.read_text()
    assert "<script src" not in text and "<link" not in text and "fetch(" not in text.split("MeshCat.Viewer(")[-1]
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically, nothing left beside it
    # Each link mesh is stored once, though both arms (and red copies) use it.
    chain = load_chain(demo_scene.robot.urdf)
    for link in chain.links:
        first_vertex = next(line for line in link.visual_mesh.read_text().splitlines() if line.startswith("v "))
        assert text.count(first_vertex) == 1, link.name


def test_viewer_stops_its_server_and_leaves_an_attached_one(demo_scene):
    d = viz.draw(demo_scene, collisions=False)
    with viz.Viewer() as own:
        assert own.owns_server and own.url.startswith("http://127.0.0.1:")
        own.show(d)
        attached = viz.Viewer(own.zmq_url)
        assert not attached.owns_server and attached.url == own.url
        attached.show(d)
        attached.close()
        assert own.server_proc.poll() is None  # the attached viewer left it running
        proc = own.server_proc
    assert proc.returncode is not None


# --------------------------------------------------------------------------- path files and bad input


def test_path_files(demo_scene, pareto0, demo_path, tmp_path):
    assert np.array_equal(parse_path(demo_path.tolist()).check(demo_scene), demo_path)
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"waypoints": demo_path.tolist(), "extra": {"any": 1}}))
    assert np.array_equal(load_path(f, demo_scene), demo_path)

    def error(data, scene=demo_scene):
        with pytest.raises((PathFileError, ConfigurationError)) as exc:
            parse_path(data, "p.json").check(scene)
        return str(exc.value)

    fp = demo_scene.fingerprint
    msg = error({"fingerprint": fp, "waypoints": np.zeros((2, 21)).tolist()}, pareto0)
    assert msg.startswith(f"p.json: this path was made for another scene (fingerprint {fp}), not for scene "
                          f"'paper/pareto-0' (fingerprint {pareto0.fingerprint})")
    assert "made for scene 'demo'" in error({"scene": "demo", "waypoints": np.zeros((2, 21)).tolist()}, pareto0)
    assert error([[0.0] * 7, [0.0] * 7]) == \
        "p.json: waypoints have 7 values each, but scene 'demo' has 14 joints (2 arms x 7)"
    assert error([[0.0] * 14, [0.0] * 13]) == \
        "p.json: waypoints[1] has 13 values, but waypoints[0] has 14; all must be equal"
    assert error([[4.0] + [0.0] * 13]).startswith("p.json: waypoints[0][0] = 4 rad is outside the joint limits")
    assert error({"path": []}) == "p.json: missing required key 'waypoints'; found keys ['path']"
    assert error([]) == "p.json: the list of configurations: expected a non-empty list of configurations, got []"
    assert error([[0.0] * 13 + ["x"]]) == "p.json: waypoints[0][13]: expected a finite number (radians), got 'x'"
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(PathFileError, match="not valid JSON"):
        load_path(tmp_path / "bad.json", demo_scene)


def test_view_bad_input_is_one_clear_line(demo_scene, pareto0, path_file, tmp_path):
    out = tmp_path / "x.html"

    def run(*args):
        r = subprocess.run([sys.executable, "-m", "dcplan.cli", "view", *args], capture_output=True, text=True,
                           check=False)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert not out.exists()
        return r.stderr.strip()

    assert run("--scene", "nowhere", "--html", str(out)).startswith("dcplan: error: --scene: nowhere: unknown scene name")
    assert run("--scene", "paper/pareto-0", "--path", str(path_file), "--html", str(out)) == (
        f"dcplan: error: {path_file}: this path was made for scene 'demo' (fingerprint {demo_scene.fingerprint}), "
        f"not for scene 'paper/pareto-0' (fingerprint {pareto0.fingerprint}); view it with the scene it was planned in")
    short = tmp_path / "short.json"
    short.write_text("[[0, 0, 0, 0, 0, 0, 0]]")
    assert run("--scene", "demo", "--path", str(short), "--html", str(out)) == (
        f"dcplan: error: {short}: waypoints have 7 values each, but scene 'demo' has 14 joints (2 arms x 7)")
    assert run("--path", str(short), "--html", str(out)) == f"dcplan: error: view: give --scene NAME_OR_FILE ({short} names no scene)"
    assert "no meshcat server answers at tcp://127.0.0.1:1" in run("--scene", "demo", "--zmq-url", "tcp://127.0.0.1:1")


# --------------------------------------------------------------------------- in the browser


@pytest.mark.browser
def test_static_html_offline_in_chromium(chromium, demo_scene, demo_path, path_file, tmp_path, capsys):
    out = tmp_path / "view.html"
    assert main(["view", "--path", str(path_file), "--html", str(out)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {out}: demo, ")
    drawing = viz.draw(demo_scene, demo_path, collisions=False)  # the same frames, for the checks below

    page = chromium.new_page(viewport=VIEWPORT)
    outside: list[str] = []

    def only_local(route):
        url = route.request.url
        if url.startswith(("file:", "data:", "blob:")):
            route.continue_()
        else:
            outside.append(url)
            route.abort()

    page.route("**/*", only_local)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(out.resolve().as_uri())
    page.wait_for_function("window.dcplan && window.dcplan.ready", timeout=60_000)
    info = page.evaluate("window.dcplan")
    assert info["frames"] == len(drawing.frames) and info["fingerprint"] == demo_scene.fingerprint
    assert info["colliding_frames"] and drawing.waypoint_frames[1] in info["colliding_frames"]

    # The animation exists: meshcat's controls are in the DOM and the clips span the whole path.
    page.wait_for_selector(".dg li.title:has-text('Animations')", state="attached")
    names = page.eval_on_selector_all(".dg .property-name", "els => els.map(e => e.textContent)")
    assert {"play", "pause", "reset", "time"} <= set(names)
    assert page.evaluate("viewer.animator.actions.length") > 0
    assert page.evaluate("viewer.animator.duration") == pytest.approx(drawing.duration, abs=1e-3)
    page.evaluate(NEXT_FRAMES)
    page.screenshot(path=str(tmp_path / "view_controls.png"))

    # Start of the path: everything where the scene file and FK say, nothing red.
    _seek(page, 0.0)
    start = _bare_screenshot(page)
    page.screenshot(path=str(tmp_path / "view_start.png"))
    _check_picture(page, demo_scene, demo_path[0], start)
    assert _like(_hsv(start), viz.COLLISION_COLOR).sum() < 20

    # The colliding waypoint: the animated link poses are FK's, and the colliding links are red.
    k = int(drawing.waypoint_frames[1])
    _seek(page, k / drawing.fps)
    hit = _bare_screenshot(page)
    page.screenshot(path=str(tmp_path / "view_collision.png"))
    poses = Kinematics(demo_scene).link_poses(demo_path[1])
    shown = page.evaluate("""() => [0, 1].map(a => viewer.scene_tree.find(
        ["meshcat", "dcplan", "arms", "arm_" + a, "link_7"]).object.position.toArray())""")
    assert np.allclose(shown, poses[:, 7, :3, 3], atol=1e-4)
    red = _like(_hsv(hit), viz.COLLISION_COLOR)
    assert red.sum() > 100, f"{red.sum()} red pixels in a colliding frame"

    # It plays: after play(), the mixer's time moves on.
    page.evaluate("viewer.animator.play()")
    page.wait_for_function("viewer.animator.actions[0].time > 0.2", timeout=30_000)
    assert not errors and not outside, (errors, outside)
    page.close()


@pytest.mark.browser
def test_live_server_in_chromium_and_stopped_on_ctrl_c(chromium, demo_scene, demo_path, path_file, tmp_path):
    n_commands = len(viz.draw(demo_scene, demo_path, collisions=True).commands)
    proc = subprocess.Popen([sys.executable, "-m", "dcplan.cli", "view", "--path", str(path_file)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        m = re.search(r"at (http://127\.0\.0\.1:\d+/static/) +\(meshcat server pid (\d+),", line)
        assert m, (line, proc.stderr.read() if proc.poll() is not None else "")
        url, server_pid = m.group(1), int(m.group(2))
        page = chromium.new_page(viewport=VIEWPORT)
        page.goto(url)
        page.wait_for_function(f"viewer.num_messages_received >= {n_commands} && viewer.animator.actions.length > 0",
                               timeout=60_000)
        _seek(page, 0.0)
        rgb = _bare_screenshot(page)
        page.screenshot(path=str(tmp_path / "live_start.png"))
        _check_picture(page, demo_scene, demo_path[0], rgb)
        page.close()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert f"stopped meshcat server (pid {server_pid})" in out
    with pytest.raises(ProcessLookupError):
        os.kill(server_pid, 0)


def test_view_stops_its_server_on_sigterm(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "dcplan.cli", "view", "--scene", "demo", "--no-collisions"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        m = re.search(r"\(meshcat server pid (\d+),", line)
        assert m, line
        server_pid = int(m.group(1))
        os.kill(server_pid, 0)  # running
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert f"stopped meshcat server (pid {server_pid})" in out
    with pytest.raises(ProcessLookupError):
        os.kill(server_pid, 0)


def test_view_attaches_to_a_running_server_and_leaves_it_running(demo_scene):
    with viz.Viewer() as own:
        proc = subprocess.Popen([sys.executable, "-m", "dcplan.cli", "view", "--scene", "demo", "--no-collisions",
                                 "--zmq-url", own.zmq_url], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = proc.stdout.readline()
            assert f"viewing demo at {own.url}  (attached to {own.zmq_url}" in line, line
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert proc.returncode == 0 and "stopped" not in out, (out, err)
        assert own.server_proc.poll() is None


def test_view_html_open_hands_the_file_to_the_browser(tmp_path):
    seen = tmp_path / "seen.txt"
    browser = tmp_path / "browser.sh"
    browser.write_text(f'#!/bin/sh\necho "$1" > {seen}\n')
    browser.chmod(0o755)
    out = tmp_path / "still.html"
    r = subprocess.run([sys.executable, "-m", "dcplan.cli", "view", "--scene", "demo", "--html", str(out), "--open"],
                       capture_output=True, text=True, check=False, env=dict(os.environ, BROWSER=str(browser)))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"wrote {out}: demo, a still picture"
    assert seen.read_text().strip() == out.resolve().as_uri()


def test_hostile_scene_name_runs_no_script_in_chromium(chromium, demo_scene, tmp_path):
    """A scene name that closes the page's <script> block stays text: nothing of it runs."""
    import dataclasses

    name = "</script><script>window.pwned = 1</script><!--"
    hostile = dataclasses.replace(demo_scene, name=name)
    out = tmp_path / "hostile.html"
    viz.write_html(hostile, None, out)
    page = chromium.new_page(viewport=VIEWPORT)
    page.goto(out.resolve().as_uri())
    page.wait_for_function("window.dcplan && window.dcplan.ready", timeout=60_000)
    assert page.evaluate("typeof window.pwned") == "undefined"
    assert page.evaluate("window.dcplan.scene") == name  # the name arrives intact, as data
    assert page.title() == f"dcplan: {name}"
    page.close()
