"""[learn] jitter_*, head and dropout: what the learner trains on and how its head pools.

The jitter (daemon/learn/augment.py) must keep a crop a crop of the same object: the shape, the
label, the black padding, and nothing done when it is off. The heads (daemon/learn/net.py) must
export to ONNX Runtime serving what torch trained, and a checkpoint of one head must not load
into another."""

from __future__ import annotations

import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from daemon.config import LearnConfig
from daemon.learn.augment import Jitter, jitter, mix_within_class
from daemon.learn.net import ProduceNet
from daemon.learn.trainer import CheckpointError, Trainer
from daemon.serve.preprocess import to_nchw
from tests.test_colour_input import SIZE, VEGBOT, fruit, served
from tests.test_colour_input import trained as colour_trained

JITTER = dict(jitter_degrees=15.0, jitter_scale=0.1, jitter_shift=0.05, jitter_gain=0.1)


def trained(tmp_path: Path, steps: int = 20, **keys: object) -> Trainer:
    """test_colour_input's small trainer at the default colour input and rate."""
    d = LearnConfig()
    return colour_trained(tmp_path, d.input_colour, steps, **{"lr": d.lr, **keys})


def test_jitter_off_leaves_crops_and_draws_alone() -> None:
    x = torch.from_numpy(to_nchw(fruit(np.random.default_rng(1), 4)))
    rng = np.random.default_rng(5)
    assert not Jitter().active
    assert torch.equal(jitter(x, rng, Jitter()), x)
    assert rng.random() == np.random.default_rng(5).random()  # nothing was drawn


def test_jitter_moves_pixels_keeps_shape_range_and_black_padding() -> None:
    crops = fruit(np.random.default_rng(2), 8, spotted=True)
    x = torch.from_numpy(to_nchw(crops))
    out = jitter(x, np.random.default_rng(3), Jitter(15.0, 0.1, 0.05, 0.1))
    assert out.shape == x.shape and out.dtype == x.dtype
    assert float(out.min()) >= 0.0 and float(out.max()) <= 255.0
    assert float((out - x).abs().mean()) > 1.0  # it did something
    # The corners lie outside every fruit and a turn of 15 degrees keeps them outside.
    assert float(out[:, :, 0, 0].abs().max()) == 0.0
    # A relighting alone never lights the padding.
    lit = jitter(x, np.random.default_rng(3), Jitter(gain=0.3))
    assert torch.equal(lit == 0, x == 0)


def test_a_quarter_turn_is_a_rotation_of_the_crop() -> None:
    """The geometry is the documented one: a 90 degree turn of a square crop, drawn at exactly
    90 degrees, moves every pixel as torch.rot90 does (one way or the other)."""
    x = torch.from_numpy(to_nchw(fruit(np.random.default_rng(4), 2)))

    class Top:
        """A generator whose every uniform draw is the top of its range."""

        def uniform(self, lo: float, hi: float, size: object = None) -> np.ndarray:
            return np.full(size, hi)  # type: ignore[call-overload]

    out = jitter(x, Top(), Jitter(degrees=90.0))  # type: ignore[arg-type]
    best = min(float((out - torch.rot90(x, k, (2, 3))).abs().max()) for k in (1, 3))
    assert best < 1e-2


def test_the_trainer_jitters_its_batches_deterministically(tmp_path: Path) -> None:
    """Steps with jitter differ from steps without (the batches were changed), and the same
    config gives the same weights twice (replay stays deterministic)."""
    plain = trained(tmp_path / "a", steps=5, jitter_degrees=0.0, jitter_scale=0.0,
                    jitter_shift=0.0, jitter_gain=0.0)
    jit = trained(tmp_path / "b", steps=5, **JITTER)
    again = trained(tmp_path / "c", steps=5, **JITTER)
    w = [t.net.features[0].weight.detach() for t in (plain, jit, again)]
    assert not torch.equal(w[0], w[1])
    assert torch.equal(w[1], w[2])


@pytest.mark.parametrize("head", ["flat+max", "flat+anomaly"])
def test_onnx_runtime_serves_each_head_as_torch_trained_it(tmp_path: Path, head: str) -> None:
    trainer = trained(tmp_path, head=head, dropout=0.3, lr=1e-3)
    predictor = served(tmp_path, trainer)
    crops = fruit(np.random.default_rng(9), 6, spotted=True)
    net = trainer.exportable().eval()
    with torch.no_grad():
        p_torch = torch.softmax(net(torch.from_numpy(to_nchw(crops))), 1)[:, 1].mean()
    assert abs(predictor.predict(crops).p_remove - float(p_torch)) < 1e-5


def test_the_anomaly_head_scores_a_spot_the_same_wherever_it_is() -> None:
    """The anomaly score (the max of its map) does not depend on where the spot lies (two
    places the same on the convolutions' grid), so a bruise counts wherever it is."""
    net = ProduceNet(SIZE, 3, 4, 8, 16, head="flat+anomaly").eval()
    x = torch.zeros(2, 3, SIZE, SIZE)
    x[0, :, 4:8, 4:8] = 200.0
    x[1, :, 20:24, 20:24] = 200.0
    with torch.no_grad():
        h = net.features[:-1](net.colour(x))
        score = net.anomaly(h).amax(dim=(2, 3))
    assert torch.allclose(score[0], score[1], atol=1e-5)


def test_default_net_is_the_old_one() -> None:
    """The paper's head without dropout is the net before the heads existed: the same layers
    under the same names, so existing checkpoints load."""
    keys = set(ProduceNet(SIZE, 3, 8, 16, 32).state_dict())
    assert keys == {f"{m}.{p}" for m in ("features.0", "features.4", "classifier.1",
                                          "classifier.3") for p in ("weight", "bias")} | {
        f"features.3.{p}" for p in ("weight", "bias", "running_mean", "running_var",
                                    "num_batches_tracked")}


def test_a_checkpoint_for_another_head_is_refused(tmp_path: Path) -> None:
    trainer = trained(tmp_path, steps=2)
    trainer.save_checkpoint()
    with pytest.raises(CheckpointError, match="head"):
        Trainer(replace(trainer.cfg, head="flat+max"), tmp_path).load_checkpoint()
    assert Trainer(replace(trainer.cfg, **JITTER, dropout=0.2), tmp_path).load_checkpoint()


@pytest.mark.parametrize("line, key", [('head = "avg"', "learn.head"),
                                       ("jitter_degrees = 200.0", "learn.jitter_degrees"),
                                       ("dropout = 1.0", "learn.dropout")])
def test_a_bad_value_exits_78_naming_the_key(tmp_path: Path, line: str, key: str) -> None:
    if not VEGBOT.exists():
        pytest.skip("no vegbot console script in this venv")
    cfg = tmp_path / "vegbot.toml"
    cfg.write_text('[belt]\nspeed_cm_s = 50.0\n[cameras]\nfps = 30.0\ndistance_cm = 90.0\n'
                   'px_per_cm = 12.0\n[cameras.anterior]\nsource = "a.mp4"\n'
                   f'[cameras.posterior]\nsource = "p.mp4"\n[learn]\n{line}\n')
    r = subprocess.run([str(VEGBOT), "check-config", str(cfg)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 78, r.stderr
    assert r.stderr.strip().count("\n") == 0 and key in r.stderr


def test_mixing_within_a_class_blends_only_same_label_crops_inside_the_own_object() -> None:
    """mix_within_class: each crop is lam * own + (1 - lam) * another of its label, lam in
    [0.5, 1), only where both objects are; so a sound crop never takes on a defect, the black
    padding stays black, and share 0 changes nothing."""
    n = 12
    x = torch.zeros(n, 3, 8, 8)
    x[:, :, 1:7, 1:7] = 10.0  # every object covers the middle
    x[0, :, 0, :] = 50.0  # the first object alone reaches the top row
    value = 100.0 * torch.arange(n, dtype=torch.float32) + 5.0
    x[:, :, 3, 3] = value[:, None]
    y = torch.tensor([0, 1] * (n // 2))
    rng = np.random.default_rng(4)
    out = mix_within_class(x, y, rng, 1.0)
    mixed = out[:, 0, 3, 3]
    for i in range(n):
        same = value[y == y[i]]
        # a convex blend of the own value and one of its class's, at least half its own
        lam = [(float(mixed[i]) - float(v)) / (float(value[i]) - float(v))
               for v in same if v != value[i]]
        assert any(0.5 <= w < 1.0 + 1e-6 for w in lam), i
    assert not torch.equal(out, x)  # it did something
    assert torch.equal(out[:, :, 7, :], x[:, :, 7, :])  # padding stays black
    assert torch.equal(out[:, :, 0, :], x[:, :, 0, :])  # where only the own object is: it
    rng = np.random.default_rng(4)
    assert torch.equal(mix_within_class(x, y, rng, 0.0), x)


def test_the_trainer_mixes_its_batches_only_when_asked(tmp_path: Path) -> None:
    plain = trained(tmp_path / "a", steps=5)
    mixed = trained(tmp_path / "b", steps=5, mix_within_class=0.5)
    again = trained(tmp_path / "c", steps=5, mix_within_class=0.5)
    w = [t.net.features[0].weight.detach() for t in (plain, mixed, again)]
    assert not torch.equal(w[0], w[1])
    assert torch.equal(w[1], w[2])
