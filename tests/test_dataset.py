"""Datasets: sampling within limits, labels, atomic .npz storage, loading errors, joins and splits."""

from __future__ import annotations

import numpy as np
import pytest

from dcplan.dataset import Dataset, concatenate, sample_uniform, uniform_samples
from dcplan.errors import DatasetError
from dcplan.groundtruth import GroundTruth


def test_sample_label_save_load(demo_scene, tmp_path):
    ds = sample_uniform(demo_scene, 500, seed=3, workers=2)
    assert ds.q.shape == (500, demo_scene.dof) and ds.collides.shape == (500,)
    assert np.all(ds.q >= demo_scene.lower) and np.all(ds.q <= demo_scene.upper)
    np.testing.assert_array_equal(ds.collides, GroundTruth(demo_scene).check(ds.q))
    path = tmp_path / "d.npz"
    ds.save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["d.npz"]
    back = Dataset.load(path, demo_scene)
    np.testing.assert_array_equal(back.q, ds.q)
    np.testing.assert_array_equal(back.collides, ds.collides)
    assert (back.fingerprint, back.scene, back.source, back.seed) == (demo_scene.fingerprint, "demo", "uniform", 3)
    with np.load(path) as z:
        assert z["q"].dtype == np.float64 and z["collides"].dtype == bool and str(z["fingerprint"]) == demo_scene.fingerprint


def test_seeded_sampling():
    from dcplan.scene import load_scene

    s = load_scene("demo")
    np.testing.assert_array_equal(uniform_samples(s, 10, 1), uniform_samples(s, 10, 1))
    assert not np.array_equal(uniform_samples(s, 10, 1), uniform_samples(s, 10, 2))


def test_wrong_scene_and_bad_files(demo_scene, pareto0, tmp_path):
    ds = Dataset(uniform_samples(demo_scene, 5, 0), np.zeros(5, bool), demo_scene.fingerprint, "demo")
    ds.save(tmp_path / "d.npz")
    with pytest.raises(DatasetError, match=f"not for scene 'paper/pareto-0' \\(fingerprint {pareto0.fingerprint}\\)"):
        Dataset.load(tmp_path / "d.npz", pareto0)
    with pytest.raises(DatasetError, match="no such dataset file"):
        Dataset.load(tmp_path / "absent.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip at all")
    with pytest.raises(DatasetError, match="junk.npz: not a readable .npz dataset"):
        Dataset.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(DatasetError, match="other.npz: not a dcplan dataset \\(missing q, collides, fingerprint\\)"):
        Dataset.load(tmp_path / "other.npz")
    truncated = (tmp_path / "d.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(truncated[: len(truncated) // 2])
    with pytest.raises(DatasetError, match="cut.npz"):
        Dataset.load(tmp_path / "cut.npz")


def test_concatenate_and_split(demo_scene, pareto0):
    a = Dataset(np.zeros((3, 14)), np.array([1, 0, 1], bool), demo_scene.fingerprint, "demo", "uniform")
    b = Dataset(np.ones((2, 14)), np.array([0, 0], bool), demo_scene.fingerprint, "demo", "harvest")
    ab = concatenate([a, b])
    assert len(ab) == 5 and ab.source == "uniform+harvest" and ab.occupancy == pytest.approx(0.4)
    c = Dataset(np.zeros((1, 21)), np.zeros(1, bool), pareto0.fingerprint)
    with pytest.raises(DatasetError, match="different scenes"):
        concatenate([a, c])
    fit, val = ab.split(0.6, seed=0)
    assert len(fit) == 3 and len(val) == 2
    assert sorted(map(tuple, np.vstack([fit.q, val.q]))) == sorted(map(tuple, ab.q))
