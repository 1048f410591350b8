"""DeepCollide's training recipe (issue 13): the cosine schedule reaches lr_min at the last step of
the last epoch, the best validation epoch is the one kept, the whole schedule runs by default;
named settings (fast, plus) in the library, the CLI and the sweeps; the model cache key covers the
resolved settings, the code version and the data, and the model file records them."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from dcplan import cache
from dcplan.cli import main
from dcplan.dataset import sample_uniform
from dcplan.errors import ModelError
from dcplan.models import MODEL_KINDS, DeepCollide, named_model, read_header
from dcplan.models.deepcollide import (
    FAST_SETTING,
    NAMED_SETTINGS,
    PLUS_SETTING,
    DeepCollideHyperparameters,
    cosine_lr,
)

TINY = {"L": 2, "width": 8, "threads": 1, "seed": 0}


@pytest.fixture(scope="module")
def small(demo_scene):
    return sample_uniform(demo_scene, 700, seed=31, workers=1)


def test_cosine_schedule_runs_from_lr_to_lr_min_at_the_last_step():
    total = 50 * 7
    lrs = np.array([cosine_lr(s, total, 1e-3, 1e-7) for s in range(total)])
    assert lrs[0] == 1e-3 and lrs[-1] == pytest.approx(1e-7, rel=1e-9, abs=0)
    assert np.all(np.diff(lrs) < 0)  # strictly decreasing: no step reaches lr_min early
    assert lrs[total // 2] == pytest.approx(0.5 * (1e-3 + 1e-7), rel=1e-2)
    assert cosine_lr(0, 1, 1e-3, 1e-7) == 1e-3  # one step: the initial rate


def test_the_recipe_defaults_are_the_papers():
    hp = DeepCollideHyperparameters()
    assert (hp.epochs, hp.lr, hp.lr_min, hp.validation_fraction, hp.batch_size) == (50, 1e-3, 1e-7, 0.05, 512)
    assert (hp.L, hp.sigma, hp.beta, hp.width) == (12, 1.0, 1.0, 256)
    assert hp.patience == 0  # the whole cosine schedule (measured better than patience 20; see NAMED_SETTINGS)


def test_training_reaches_lr_min_at_the_last_step_of_epoch_50(demo_scene, small):
    m = DeepCollide(demo_scene, **TINY).fit(small)  # default epochs 50, no early stopping
    hist = m.training_summary_["history"]
    assert m.training_summary_["epochs_run"] == 50 and len(hist) == 50
    assert hist[-1]["lr_last"] == pytest.approx(1e-7, rel=1e-9, abs=0)
    assert hist[-2]["lr_last"] > 1e-7
    steps = m.training_summary_["steps_per_epoch"]
    assert hist[0]["lr_last"] == pytest.approx(cosine_lr(steps - 1, 50 * steps, 1e-3, 1e-7))


def test_the_best_validation_epoch_is_the_one_kept(demo_scene, small):
    states: list[dict[str, torch.Tensor]] = []

    def keep(epoch, net):
        assert epoch == len(states) + 1 and not net.training
        states.append({k: v.detach().clone() for k, v in net.state_dict().items()})

    # a large learning rate makes the validation loss jump about, so the best epoch is not the last
    m = DeepCollide(demo_scene, **{**TINY, "epochs": 12, "lr": 0.2}).fit(small, on_epoch=keep)
    s = m.training_summary_
    val = [h["val_loss"] for h in s["history"]]
    best = int(np.argmin(val)) + 1
    assert s["best_epoch"] == best and s["best_validation_loss"] == min(val)
    kept = m.net_.state_dict()
    for k, v in states[best - 1].items():
        assert torch.equal(kept[k], v), k
    if best < len(states):  # the last epoch's network differs from the one kept
        assert any(not torch.equal(kept[k], v) for k, v in states[-1].items() if v.is_floating_point())


def test_patience_stops_when_the_validation_loss_stalls(demo_scene, small):
    full = DeepCollide(demo_scene, **{**TINY, "epochs": 30, "lr": 0.2}).fit(small).training_summary_
    stop = DeepCollide(demo_scene, **{**TINY, "epochs": 30, "lr": 0.2, "patience": 2}).fit(small).training_summary_
    val = [h["val_loss"] for h in full["history"]]
    # the run with patience is the first epochs of the run without (deterministic training)
    ran = stop["epochs_run"]
    assert [h["val_loss"] for h in stop["history"]] == val[:ran]
    assert stop["best_epoch"] == int(np.argmin(val[:ran])) + 1 and ran - stop["best_epoch"] == 2 or ran == 30


def test_named_settings_resolve_everywhere():
    from dcplan.demo import DEFAULT_CHECKERS, DEMO_TRAIN, default_spec, default_train_size
    from dcplan.sweep.spec import KINDS

    assert set(NAMED_SETTINGS) == {c for c in DEFAULT_CHECKERS if c.startswith("deepcollide")}
    assert set(NAMED_SETTINGS) <= set(KINDS)
    assert named_model("deepcollide-fast") == ("deepcollide", FAST_SETTING)
    assert default_spec("deepcollide-plus") == ("deepcollide", PLUS_SETTING)
    assert named_model("fastron") == ("fastron", {})
    assert default_train_size("deepcollide-plus") == NAMED_SETTINGS["deepcollide-plus"][1] > 30_000
    assert default_train_size("deepcollide-fast") == default_train_size("deepcollide") == DEMO_TRAIN
    with pytest.raises(ModelError, match="deepcollide setting 'deepcollide-huge' is unknown; valid: deepcollide, "):
        named_model("deepcollide-huge")


def test_train_cli_takes_a_named_setting_and_set_overrides_it(tmp_path, small, capsys):
    data, out = tmp_path / "d.npz", tmp_path / "m.safetensors"
    small.save(data)
    assert main(["train", "--data", str(data), "--model", "deepcollide-fast", "--set", "epochs=2", "--set",
                 "width=16", "--quiet", "-o", str(out)]) == 0
    assert "deepcollide-fast on demo" in capsys.readouterr().out
    h = read_header(out)
    assert h["kind"] == "deepcollide" and h["code_version"] == DeepCollide.code_version
    assert h["hyperparameters"]["L"] == FAST_SETTING["L"] and h["hyperparameters"]["width"] == 16
    assert h["training"]["setting_name"] == "deepcollide-fast" and h["training"]["data_digest"] == small.digest()


@pytest.mark.parametrize("kv", ["sigma=nan", "beta=inf", "lr=nan", "lr=2", "threads=-3", "seed=-1", "epochs=0"])
def test_train_cli_refuses_bad_settings_of_a_named_setting_before_reading_data(tmp_path, kv, capsys):
    out = tmp_path / "m.safetensors"
    rc = main(["train", "--data", str(tmp_path / "missing.npz"), "--scene", "demo", "--model", "deepcollide-plus",
               "--set", kv, "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and kv.split("=")[0] in err and not out.exists()
    assert "missing.npz" not in err  # refused before the data were opened


def test_cache_key_covers_resolved_settings_defaults_and_code_version(demo_scene, monkeypatch):
    path = cache.model_path(demo_scene, "deepcollide", 1000, 0, {})
    # settings equal to the defaults resolve to the same model; anything else does not
    assert cache.model_path(demo_scene, "deepcollide", 1000, 0, {"patience": 0, "L": "12"}) == path
    assert cache.model_path(demo_scene, "deepcollide", 1000, 0, {"patience": 20}) != path
    assert cache.model_path(demo_scene, "deepcollide", 1000, 1, {}) != path  # other data
    assert cache.model_path(demo_scene, "deepcollide", 2000, 0, {}) != path
    key = cache.model_key(demo_scene, "deepcollide", 1000, 0, {})
    assert key["hyperparameters"]["patience"] == 0 and key["code_version"] == DeepCollide.code_version
    assert key["data"] == {"fingerprint": demo_scene.fingerprint, "source": "uniform", "n": 1000, "seed": 0}

    # a changed default: the same (empty) settings give another file
    @dataclasses.dataclass
    class Patient(DeepCollideHyperparameters):
        patience: int = 20

    monkeypatch.setitem(MODEL_KINDS, "deepcollide", MODEL_KINDS["deepcollide"])  # restored after the test
    new_default = type("NewDefault", (DeepCollide,), {"Hyperparameters": Patient})
    assert MODEL_KINDS["deepcollide"] is new_default
    assert cache.model_path(demo_scene, "deepcollide", 1000, 0, {}) != path
    assert cache.model_path(demo_scene, "deepcollide", 1000, 0, {"patience": 0}) == path
    # changed training code
    monkeypatch.setitem(MODEL_KINDS, "deepcollide", type("NewCode", (DeepCollide,), {"code_version": 99}))
    assert cache.model_path(demo_scene, "deepcollide", 1000, 0, {}) != path


def test_cached_model_records_its_key_and_says_whether_it_was_trained(demo_scene, tmp_path, monkeypatch):
    monkeypatch.setenv("DCPLAN_CACHE", str(tmp_path))
    settings = {**TINY, "epochs": 2}
    model, trained = cache.cached_model(demo_scene, "deepcollide", 400, 3, settings, workers=1)
    path = cache.model_path(demo_scene, "deepcollide", 400, 3, settings)
    assert trained and path.exists() and cache.provenance(model) == f"trained now, cached at {path}"
    h = read_header(path)
    assert h["training"]["cache_key"] == json.loads(json.dumps(cache.model_key(demo_scene, "deepcollide", 400, 3,
                                                                                 settings)))
    data = cache.cached_uniform(demo_scene, 400, 3)
    assert h["training"]["data_digest"] == data.digest() and h["code_version"] == DeepCollide.code_version
    again, trained = cache.cached_model(demo_scene, "deepcollide", 400, 3, settings)
    assert not trained and cache.provenance(again) == f"loaded from {path}"
    assert np.array_equal(again.score(data.q[:50]), model.score(data.q[:50]))
    # another default for the same given settings is another model, trained anew
    _, trained = cache.cached_model(demo_scene, "deepcollide", 400, 3, {**settings, "patience": 1})
    assert trained


def test_sweep_spec_takes_a_named_setting_and_tasks_train_it(demo_scene):
    from dcplan.sweep.runner import _task_dict
    from dcplan.sweep.spec import spec_from_dict
    from dcplan.sweep.task import run_task

    spec = spec_from_dict({"scenes": ["demo"], "train_sizes": [500], "test_size": 100,
                           "models": {"deepcollide-fast": {"epochs": [2], "width": [8]}}})
    (task,) = spec.tasks()
    tr, te = sample_uniform(demo_scene, 500, seed=1, workers=1), sample_uniform(demo_scene, 100, seed=2, workers=1)
    row = run_task(_task_dict(task), {"q": tr.q, "collides": tr.collides}, {"q": te.q, "collides": te.collides})
    assert row["model"] == "deepcollide-fast" and row["setting"]["L"] == FAST_SETTING["L"]
    assert row["setting"]["width"] == 8
    with pytest.raises(Exception, match="models.deepcollide-plus.sigma"):
        spec_from_dict({"scenes": ["demo"], "train_sizes": [300], "models": {"deepcollide-plus": {"sigma": ["nan"]}}})


def test_early_stopping_rule_reads_the_run_as_the_training_loop_would():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from early_stopping import kept_epoch

    val = [5.0, 4.0, 4.5, 4.2, 3.9, 4.1, 4.3, 4.4]
    assert kept_epoch(val, 0) == (5, 8)  # no early stopping: the best of all epochs
    assert kept_epoch(val, 2) == (2, 4)  # two epochs without a better loss after epoch 2
    assert kept_epoch(val, 3) == (5, 8)


def test_early_stopping_quick_writes_consistent_outputs(tmp_path, monkeypatch):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import early_stopping

    monkeypatch.setenv("DCPLAN_CACHE", str(tmp_path / "cache"))
    assert early_stopping.main(["--quick", "-o", str(tmp_path / "out")]) == 0
    r = json.loads((tmp_path / "out" / "early_stopping.json").read_text())
    md = (tmp_path / "out" / "early_stopping.md").read_text()
    assert len(r["runs"]) == 2 and r["patience"] == [0, 2]
    for run in r["runs"]:
        assert len(run["test_accuracy"]) == len(run["val_loss"]) == 6
        for p, rule in run["rules"].items():
            assert (rule["kept_epoch"], rule["epochs_run"]) == early_stopping.kept_epoch(run["val_loss"], int(p))
            assert rule["accuracy"] == run["test_accuracy"][rule["kept_epoch"] - 1]
            assert f"{100 * rule['accuracy']:.2f} ({rule['kept_epoch']}/{rule['epochs_run']})" in md


def test_the_recommended_recipe_beats_the_papers_on_held_out_demo_data(demo_scene):
    """deepcollide-plus against the paper's recipe on the demo scene, both scaled down alike: the
    same (narrow) network, the paper's recipe on 1,500 samples, plus on as many times more as
    PLUS_TRAIN is of the paper's 30,000, with plus's own settings (its epochs)."""
    from dcplan.metrics import confusion
    from dcplan.models import train_model

    ratio = NAMED_SETTINGS["deepcollide-plus"][1] // NAMED_SETTINGS["deepcollide"][1]
    assert ratio >= 3
    narrow = {"width": 32, "L": 8, "threads": 1, "seed": 0}
    big = sample_uniform(demo_scene, 1500 * ratio, seed=41, workers=2)
    test = sample_uniform(demo_scene, 2000, seed=42, workers=2)
    paper = train_model("deepcollide", demo_scene, big.subset(slice(0, 1500)), narrow)
    plus = train_model("deepcollide", demo_scene, big, {**PLUS_SETTING, **narrow})
    assert plus.hp.epochs == PLUS_SETTING["epochs"] and paper.hp.epochs == 50
    acc_paper = confusion(paper.collides(test.q), test.collides).accuracy
    acc_plus = confusion(plus.collides(test.q), test.collides).accuracy
    assert acc_plus > acc_paper + 0.02, (acc_plus, acc_paper)
