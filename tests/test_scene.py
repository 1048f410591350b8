"""Scene format: validation errors name the file and field; round trip; fingerprint; shipped files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from dcplan.errors import ConfigurationError, SceneError
from dcplan.generator import shipped_scenes
from dcplan.scene import list_scenes, load_scene, save_scene, scene_from_dict, scene_to_dict


def _good() -> dict:
    return {
        "name": "t",
        "arms": [{"base": [0, 0, 0], "yaw": 0.5}, {"base": [1.0, 0, 0]}],
        "obstacles": [
            {"shape": "box", "half_extents": [0.1, 0.2, 0.3], "position": [0.5, 0.5, 0.5]},
            {"shape": "sphere", "radius": 0.1, "position": [0.5, -0.5, 0.5], "orientation": [0, 0, 0, 1]},
        ],
    }


def _write(tmp_path: Path, data: object) -> Path:
    p = tmp_path / "scene.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_minimal_scene_defaults_from_urdf():
    s = scene_from_dict(_good())
    assert s.dof == 14
    assert s.lower.shape == (14,)
    np.testing.assert_allclose(s.upper[:7], np.radians([170, 120, 170, 120, 170, 120, 175]))
    assert not s.collision.self_collision and not s.collision.floor


@pytest.mark.parametrize(
    "mutate, field, words",
    [
        (lambda d: d.update(colour="red"), "colour", "unknown key"),
        (lambda d: d.update(arms=[]), "arms", "at least one arm"),
        (lambda d: d["arms"][0].update(base=[0, 0]), "arms[0].base", "list of 3 numbers"),
        (lambda d: d["arms"][1].update(yaw="north"), "arms[1].yaw", "expected a number"),
        (lambda d: d["obstacles"][0].update(half_extents=[0.1, -0.2, 0.3]), "obstacles[0].half_extents[1]", "positive"),
        (lambda d: d["obstacles"][1].update(radius=0), "obstacles[1].radius", "positive"),
        (lambda d: d["obstacles"][1].update(shape="cone"), "obstacles[1].shape", "unknown shape 'cone'"),
        (lambda d: d["obstacles"][0].pop("half_extents"), "obstacles[0].half_extents", "missing"),
        (lambda d: d["obstacles"][1].update(orientation=[0, 0, 0, 2]), "obstacles[1].orientation", "unit quaternion"),
        (lambda d: d.update(collision={"floor": "yes"}), "collision.floor", "true or false"),
        (lambda d: d.update(collision={"walls": True}), "collision.walls", "unknown key"),
        (lambda d: d.update(robot={"joint_limits": [[-1, 1]] * 6}), "robot.joint_limits", "expected 7"),
        (lambda d: d.update(robot={"joint_limits": [[1, -1]] * 7}), "robot.joint_limits[0]", "lower < upper"),
        (lambda d: d.update(robot={"urdf": "nope/missing.urdf"}), "robot.urdf", "cannot read URDF"),
        (lambda d: d.pop("name"), "name", "missing required key"),
    ],
)
def test_bad_files_name_file_and_field(tmp_path, mutate, field, words):
    data = _good()
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(SceneError) as err:
        load_scene(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: {field}: "), msg
    assert words in msg
    assert err.value.field == field


def test_not_a_mapping_and_bad_yaml(tmp_path):
    p = _write(tmp_path, [1, 2, 3])
    with pytest.raises(SceneError, match="expected a mapping"):
        load_scene(p)
    p.write_text("name: [unclosed")
    with pytest.raises(SceneError, match="not valid YAML"):
        load_scene(p)


def test_unknown_name_and_missing_file(tmp_path):
    with pytest.raises(SceneError, match="unknown scene name"):
        load_scene("paper/no-such-scene")
    with pytest.raises(SceneError, match="no such file"):
        load_scene(tmp_path / "absent.yaml")


def test_round_trip_and_fingerprint(tmp_path):
    s = scene_from_dict(_good())
    save_scene(s, tmp_path / "a.yaml")
    t = load_scene(tmp_path / "a.yaml")
    assert t == s and t.fingerprint == s.fingerprint
    # name and provenance do not change the fingerprint; geometry does.
    d = scene_to_dict(s)
    d["name"], d["provenance"] = "other", {"seed": 9}
    assert scene_from_dict(d).fingerprint == s.fingerprint
    d["obstacles"][0]["position"][2] += 1e-3
    assert scene_from_dict(d).fingerprint != s.fingerprint
    d = scene_to_dict(s)
    d["collision"] = {"floor": True}
    assert scene_from_dict(d).fingerprint != s.fingerprint


def test_atomic_save_leaves_no_temporary(tmp_path):
    save_scene(scene_from_dict(_good()), tmp_path / "s.yaml")
    assert [p.name for p in tmp_path.iterdir()] == ["s.yaml"]


def test_shipped_families_present_and_regenerate_identically():
    names = set(list_scenes())
    assert {"demo", "paper/pareto-0", "paper/pareto-2", "paper/dof-6arms-2", "paper/density-far-60obs-1"} <= names
    assert sum(n.startswith("paper/dof-") for n in names) == 18
    assert sum(n.startswith("paper/density-") for n in names) == 36
    for fresh in shipped_scenes():
        shipped = load_scene(fresh.name)
        assert shipped.name == fresh.name
        assert shipped.fingerprint == fresh.fingerprint, fresh.name


def test_validate_configurations(demo_scene):
    q = demo_scene.validate_configurations(np.zeros(demo_scene.dof))
    assert q.shape == (1, demo_scene.dof)
    with pytest.raises(ConfigurationError, match=r"expected shape \(N, 14\)"):
        demo_scene.validate_configurations(np.zeros(13))
    bad = np.zeros((2, demo_scene.dof))
    bad[1, 3] = 3.0
    with pytest.raises(ConfigurationError, match=r"q\[1\]\[3\] = 3 rad is outside the joint limits"):
        demo_scene.validate_configurations(bad)
