"""The CollisionModel contract with DeepCollide on the demo scene: accuracy against the majority
baseline, save/load, file errors, seeded reproducibility, batched == single state, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dcplan.cli import main
from dcplan.dataset import sample_uniform
from dcplan.errors import ConfigurationError, DatasetError, ModelError
from dcplan.metrics import confusion, majority_accuracy
from dcplan.models import CollisionModel, DeepCollide, load_model, read_header, train_model
from dcplan.models.deepcollide import DeepCollideNet

SMALL = {"L": 4, "width": 64, "epochs": 20, "patience": 0, "threads": 1, "seed": 0}


@pytest.fixture(scope="module")
def data(demo_scene):
    return sample_uniform(demo_scene, 3000, seed=21, workers=1), sample_uniform(demo_scene, 1000, seed=22, workers=1)


@pytest.fixture(scope="module")
def model(demo_scene, data):
    return DeepCollide(demo_scene, **SMALL).fit(data[0])


@pytest.fixture(scope="module")
def model_file(model, tmp_path_factory):
    path = tmp_path_factory.mktemp("m") / "dc.safetensors"
    model.save(path)
    return path


def test_constructor_stores_hyperparameters_only(demo_scene):
    m = DeepCollide(demo_scene, L="8", width=32, sigma="0.5")
    assert m.hp.L == 8 and m.hp.width == 32 and m.hp.sigma == 0.5 and m.threshold == 0.0
    assert not m.fitted and m.net_ is None
    assert isinstance(m, CollisionModel) and m.check.__func__ is CollisionModel.collides
    with pytest.raises(ModelError, match="not fitted"):
        m.score(np.zeros(demo_scene.dof))


def test_unknown_and_bad_hyperparameters(demo_scene):
    with pytest.raises(ModelError, match=r"unknown hyperparameter depth; valid: L, sigma, beta, width"):
        DeepCollide(demo_scene, depth=3)
    with pytest.raises(ModelError, match="deepcollide hyperparameter L: expected int, got '1.5'"):
        DeepCollide(demo_scene, L="1.5")
    with pytest.raises(ModelError, match="width: expected an integer >= 1, got 0"):
        DeepCollide(demo_scene, width=0)


def test_network_shape_follows_the_paper(demo_scene):
    net = DeepCollideNet(n_features=42, L=12, sigma=1.0, width=256)
    assert net.n_encoding == 2 * 12 * 42
    assert net.block1[0].in_features == 2 * 12 * 42 and net.block2[0].in_features == 2 * 12 * 42 + 256
    assert net.block2[-2].out_features == 1 and net.block2[-1].num_features == 1
    x = np.linspace(-1, 1, 42, dtype=np.float32)[None]
    import torch

    enc = net.encode(torch.from_numpy(x)).numpy()[0]
    k3 = enc[2 * 42 : 3 * 42]  # sin(3 sigma x)
    np.testing.assert_allclose(k3, np.sin(3 * x[0]), atol=1e-6)
    np.testing.assert_allclose(enc[12 * 42 : 13 * 42], np.cos(x[0]), atol=1e-6)


def test_beats_the_majority_baseline(model, data):
    _, test = data
    c = confusion(model.collides(test.q), test.collides)
    assert c.accuracy >= majority_accuracy(test.collides) + 0.05
    s = model.training_summary_
    assert 1 <= s["best_epoch"] <= s["epochs_run"] == 20 and s["n_validation"] == 150 and s["n_fit"] == 2850


def test_shapes_and_single_state_equal_batched(model, data, demo_scene):
    q = data[1].q[:40]
    batched = model.score(q)
    assert batched.shape == (40,) and batched.dtype == np.float64
    assert model.score(q[0]).shape == () and model.score(q[0]) == pytest.approx(batched[0])
    assert model.collides(q[0]) == (batched[0] > 0) and model.score(q[:0]).shape == (0,)
    one = np.array([model.score_one(row) for row in q])
    np.testing.assert_allclose(one, batched, rtol=1e-5, atol=1e-5)
    assert [model.collides_one(row) for row in q] == list(model.collides(q))
    np.testing.assert_array_equal(model.check(q), batched > 0)
    with pytest.raises(ConfigurationError, match=r"expected shape \(N, 14\)"):
        model.score(np.zeros((3, 5)))
    with pytest.raises(ConfigurationError, match=r"expected shape \(14,\)"):
        model.score_one(np.zeros((2, 14)))


def test_folded_inference_matches_the_trained_network(model, data):
    import torch

    x = model.features(data[1].q)
    with torch.no_grad():
        ref = model.net_(torch.from_numpy(x.astype(np.float32))).numpy()
    np.testing.assert_allclose(model.score_features(x), ref, rtol=1e-4, atol=1e-4)


def test_save_load_round_trip(model, model_file, data, demo_scene):
    m2 = load_model(model_file, demo_scene)
    assert isinstance(m2, DeepCollide)
    np.testing.assert_array_equal(m2.score(data[1].q), model.score(data[1].q))
    assert m2.hyperparameters == model.hyperparameters
    assert m2.training_summary_["best_epoch"] == model.training_summary_["best_epoch"]
    h = read_header(model_file)
    assert h["kind"] == "deepcollide" and h["scene"]["fingerprint"] == demo_scene.fingerprint
    assert h["features"] == {"type": "fk-com", "n_features": 42, "arms": 2, "robot": "kuka_iiwa/model.urdf"}


def test_threshold_is_saved(model, data, demo_scene, tmp_path):
    model.threshold = 0.25
    try:
        model.save(tmp_path / "t.safetensors")
    finally:
        model.threshold = 0.0
    m2 = load_model(tmp_path / "t.safetensors", demo_scene)
    assert m2.threshold == 0.25
    np.testing.assert_array_equal(m2.collides(data[1].q), model.score(data[1].q) > 0.25)


def test_fingerprint_mismatch(model_file, pareto0):
    with pytest.raises(ModelError, match=r"fitted on scene 'demo' \(fingerprint [0-9a-f]+\), expected scene 'paper/pareto-0'"):
        load_model(model_file, pareto0)


def test_corrupt_truncated_and_foreign_files(model_file, demo_scene, tmp_path):
    raw = model_file.read_bytes()
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ModelError, match=str(cut)):
        load_model(cut, demo_scene)
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"\x00" * 64)
    with pytest.raises(ModelError, match="not a readable model file"):
        load_model(junk, demo_scene)
    text = tmp_path / "model.txt"
    text.write_text("hello")
    with pytest.raises(ModelError, match="not a readable model file"):
        load_model(text, demo_scene)
    from safetensors.numpy import save_file

    foreign = tmp_path / "foreign.safetensors"
    save_file({"w": np.zeros(3, dtype=np.float32)}, str(foreign))
    with pytest.raises(ModelError, match="not a dcplan model"):
        load_model(foreign, demo_scene)
    with pytest.raises(ModelError, match="no such model file"):
        load_model(tmp_path / "missing.safetensors", demo_scene)
    # A valid safetensors file with a dcplan header but a missing tensor.
    from safetensors import safe_open

    with safe_open(str(model_file), framework="numpy") as fh:
        meta = fh.metadata()
        tensors = {k: fh.get_tensor(k) for k in fh.keys() if k != "block1.0.weight"}  # noqa: SIM118
    partial = tmp_path / "partial.safetensors"
    save_file(tensors, str(partial), metadata=meta)
    with pytest.raises(ModelError, match="tensor 'block1.0.weight' is missing"):
        load_model(partial, demo_scene)


def test_seeded_training_is_reproducible(demo_scene, data):
    small = data[0].subset(slice(0, 800))
    kw = {"L": 4, "width": 16, "epochs": 3, "threads": 1}
    a = DeepCollide(demo_scene, seed=5, **kw).fit(small).score(data[1].q)
    b = DeepCollide(demo_scene, seed=5, **kw).fit(small).score(data[1].q)
    c = DeepCollide(demo_scene, seed=6, **kw).fit(small).score(data[1].q)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_early_stopping(demo_scene, data):
    m = DeepCollide(demo_scene, L=4, width=16, epochs=50, patience=2, lr=0.3, threads=1).fit(data[0].subset(slice(0, 600)))
    s = m.training_summary_
    assert s["epochs_run"] < 50 and s["epochs_run"] - s["best_epoch"] == 2


def test_train_model_helper_and_dataset_check(demo_scene, pareto0, data):
    m = train_model("deepcollide", demo_scene, data[0].subset(slice(0, 400)), {"width": "8", "L": "2", "epochs": "1"})
    assert m.fitted and m.hp.width == 8
    with pytest.raises(ModelError, match="model kind 'svm' is unknown; valid: deepcollide, fastron"):
        train_model("svm", demo_scene, data[0])
    with pytest.raises(DatasetError, match="fingerprint"):
        DeepCollide(pareto0).fit(data[0])


def test_cli_train_and_eval(data, tmp_path, capsys):
    train, test = data
    tr, te = tmp_path / "train.npz", tmp_path / "test.npz"
    train.subset(slice(0, 1500)).save(tr)
    train.subset(slice(1500, 3000)).save(tmp_path / "train2.npz")
    test.save(te)
    out = tmp_path / "m.safetensors"
    rc = main(["train", "--data", str(tr), str(tmp_path / "train2.npz"), "--model", "deepcollide",
               "--set", "width=32", "--set", "L=4", "--set", "epochs=15", "--seed", "2", "--quiet", "-o", str(out)])
    assert rc == 0 and out.exists()
    assert "deepcollide on demo (3000 samples)" in capsys.readouterr().out
    assert main(["eval", "--model", str(out), "--data", str(te), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    for key in ("accuracy", "tpr", "tnr", "per_config_us", "per_config_us_no_fk"):
        assert isinstance(res[key], float)
    # a clear margin over the held-out majority class (demo: ~70 % free), not over a coin
    assert res["n"] == 1000 and majority_accuracy(test.collides) + 0.03 <= res["accuracy"] <= 1.0, res
    rc = main(["train", "--data", str(tr), "--model", "fastron", "--set", "gama=3", "-o", str(tmp_path / "f")])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown hyperparameter gama; valid: gamma" in err
    rc = main(["train", "--data", str(tr), "--model", "fastron", "--set", "gamma", "-o", str(tmp_path / "f")])
    assert rc == 2 and "--set: expected KEY=VALUE, got 'gamma'" in capsys.readouterr().err
    rc = main(["eval", "--model", str(te), "--data", str(te)])
    assert rc == 2 and "not a readable model file" in capsys.readouterr().err
