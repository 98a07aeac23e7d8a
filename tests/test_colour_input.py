"""[learn] input_colour: what the net sees of a crop's colour, the same in training and serving.

The centring runs inside the net (daemon/learn/net.py ColourInput), so the exported ONNX model
computes it itself from the raw crops the main process feeds it. These tests hold the two sides
to one definition: numpy references of "each pixel minus its object's mean colour, black
padding excluded" (and of the local mean, for "detail" and "ratio"), torch's version of them,
and ONNX Runtime serving the exported model."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from daemon.config import LearnConfig
from daemon.learn.net import ColourInput
from daemon.learn.trainer import CheckpointError, Trainer
from daemon.serve.infer import Predictor
from daemon.serve.modelstore import ModelStore
from daemon.serve.preprocess import to_nchw

SIZE = 32
VEGBOT = Path(sys.executable).parent / "vegbot"


def fruit(rng: np.random.Generator, n: int, colour: tuple[int, int, int] | None = None,
          spotted: bool = False) -> np.ndarray:
    """Round fruit on black padding, as the crops are cut; a dark spot on the removed ones."""
    yy, xx = np.mgrid[:SIZE, :SIZE]
    out = np.zeros((n, SIZE, SIZE, 3), np.uint8)
    for i in range(n):
        body = (xx - 16) ** 2 + (yy - 16) ** 2 <= rng.uniform(9, 13) ** 2
        base = np.array(colour if colour else rng.integers(60, 200, 3))
        img = np.where(body[..., None], base + rng.normal(0, 6, (SIZE, SIZE, 3)), 0)
        if spotted:
            sx, sy = rng.uniform(11, 21, 2)
            spot = ((xx - sx) ** 2 + (yy - sy) ** 2 <= 9) & body
            img = np.where(spot[..., None], base * 0.4, img)
        out[i] = np.clip(np.where(body[..., None], np.maximum(img, 1), 0), 0, 255)
    return out


def centred_reference(crops: np.ndarray) -> np.ndarray:
    """N x S x S x 3 uint8 -> N x 3 x S x S: the documented definition, in numpy."""
    x = crops.astype(np.float64)
    mask = x.max(axis=3, keepdims=True) > 0
    mean = (x * mask).sum(axis=(1, 2), keepdims=True) / np.maximum(mask.sum(axis=(1, 2),
                                                                            keepdims=True), 1)
    return ((x - mean) * mask * ColourInput.SCALE).transpose(0, 3, 1, 2)


def local_mean_reference(crops: np.ndarray) -> np.ndarray:
    """N x S x S x 3 uint8 -> N x S x S x 3: the Gaussian-weighted mean of each pixel's object's
    own pixels around it (sigma = side / DETAIL_SPAN, cut at 3 sigma), padding excluded; a direct
    sum over the window, in numpy."""
    x = crops.astype(np.float64)
    n, s = x.shape[0], x.shape[1]
    mask = (x.max(axis=3) > 0).astype(np.float64)
    sigma = s / ColourInput.DETAIL_SPAN
    r = int(3 * sigma)
    taps = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    weight = np.outer(taps, taps)
    xm = np.pad(x * mask[..., None], ((0, 0), (r, r), (r, r), (0, 0)))
    mp = np.pad(mask, ((0, 0), (r, r), (r, r)))
    out = np.zeros_like(x)
    for i in range(s):
        for j in range(s):
            w = weight[None, :, :]
            num = (xm[:, i:i + 2 * r + 1, j:j + 2 * r + 1] * w[..., None]).sum(axis=(1, 2))
            den = (mp[:, i:i + 2 * r + 1, j:j + 2 * r + 1] * w).sum(axis=(1, 2))
            out[:, i, j] = num / np.maximum(den, 1e-3 * weight.sum())[:, None]
    assert n == out.shape[0]
    return out


def detail_reference(crops: np.ndarray) -> np.ndarray:
    """The documented "detail": each pixel minus its local mean, padding kept at 0."""
    x = crops.astype(np.float64)
    mask = x.max(axis=3, keepdims=True) > 0
    out = (x - local_mean_reference(crops)) * mask * ColourInput.SCALE
    return out.transpose(0, 3, 1, 2)


def ratio_reference(crops: np.ndarray) -> np.ndarray:
    """The documented "ratio": each pixel over its local mean, minus 1, with the mean floored at
    RATIO_FLOOR levels ((x - m) / max(m, floor), so a flat patch under the floor stays 0),
    padding kept at 0."""
    x = crops.astype(np.float64)
    mask = x.max(axis=3, keepdims=True) > 0
    mean = local_mean_reference(crops)
    out = (x - mean) / np.maximum(mean, ColourInput.RATIO_FLOOR) * mask
    return (out * ColourInput.RATIO_SCALE).transpose(0, 3, 1, 2)


def trained(tmp_path: Path, colour: str, steps: int = 20, **keys: object) -> Trainer:
    """A small net trained on spotted and clean fruit; keys: other [learn] settings."""
    rng = np.random.default_rng(0)
    settings: dict[str, object] = {"lr": 1e-3, "input_colour": colour, **keys}
    cfg = replace(LearnConfig(), input_size=SIZE, conv1=8, conv2=16, fc=32,
                  **settings)  # type: ignore[arg-type]
    trainer = Trainer(cfg, tmp_path)
    for f in range(8):
        trainer.add(f, f % 2 == 0, fruit(rng, 6, spotted=f % 2 == 0))
    for _ in range(steps):
        trainer.step(8)
    return trainer


def served(tmp_path: Path, trainer: Trainer) -> Predictor:
    trainer.export()
    predictor = Predictor(ModelStore(tmp_path / "models"))
    predictor.refresh()
    assert predictor.version == trainer.version
    return predictor


def assert_input_is(mode: str, crops: np.ndarray, expected: np.ndarray, atol: float) -> np.ndarray:
    """The mode's channels are `expected`, "rgb+" + mode's are the colour and then those, and the
    padding stays 0; returns the mode's output."""
    x = torch.from_numpy(to_nchw(crops))
    got = ColourInput(mode, SIZE)(x).numpy()
    assert np.allclose(got, expected, atol=atol)
    both = ColourInput("rgb+" + mode, SIZE)(x).numpy()
    assert both.shape[1] == 6 and np.allclose(both[:, 3:], expected, atol=atol)
    assert np.allclose(both[:, :3], to_nchw(crops) / 255.0 - 0.5, atol=1e-6)
    assert np.all(got[:, :, 0, 0] == 0)  # the padding stays 0, whatever the object's colour
    return got


def test_the_nets_centring_is_the_documented_one() -> None:
    crops = fruit(np.random.default_rng(1), 5)
    assert_input_is("centred", crops, centred_reference(crops), 1e-5)


def test_the_nets_detail_is_the_documented_one() -> None:
    crops = fruit(np.random.default_rng(2), 3, spotted=True)
    assert_input_is("detail", crops, detail_reference(crops), 1e-4)


def test_the_nets_ratio_is_the_documented_one() -> None:
    rng = np.random.default_rng(3)
    # A dark fruit too (its red and green under the floor), so the floor is exercised.
    crops = np.concatenate([fruit(rng, 2, spotted=True),
                            fruit(rng, 1, colour=(20, 26, 150), spotted=True)])
    mean = local_mean_reference(crops)
    body = crops.max(axis=3) > 0
    assert (mean[body] < ColourInput.RATIO_FLOOR).any() and (mean[body] > 100).any()
    got = assert_input_is("ratio", crops, ratio_reference(crops), 1e-4)
    assert np.isfinite(got).all() and got.min() >= -ColourInput.RATIO_SCALE - 1e-5
    # The spot reads unlike the detail input: as a share of its skin, not in levels.
    detail = ColourInput("detail", SIZE)(torch.from_numpy(to_nchw(crops))).numpy()
    assert float(np.abs(got - detail).max()) > 0.1


def dome(spot_at: float | None, size: int = 48) -> np.ndarray:
    """One fruit of uniform colour lit as a dome (the light falls from 1 in the middle to 0.4 at
    the rim, and multiplies the albedo), with a round spot at 0.6 of the albedo `spot_at` px
    right of the middle."""
    yy, xx = np.mgrid[:size, :size].astype(np.float64)
    r2 = ((xx - size / 2) ** 2 + (yy - size / 2) ** 2) / (0.44 * size) ** 2
    body = r2 <= 1
    albedo = np.ones((size, size))
    if spot_at is not None:
        spot = (xx - size / 2 - spot_at) ** 2 + (yy - size / 2) ** 2 <= 2.5 ** 2
        albedo = np.where(spot, 0.6, 1.0)
    img = np.array([90.0, 140.0, 170.0]) * (albedo * (1 - 0.6 * r2))[..., None]
    return np.where(body[..., None], np.clip(np.round(img), 1, 255), 0).astype(np.uint8)[None]


def test_ratio_keeps_a_spots_contrast_wherever_the_light_puts_it() -> None:
    """Shading multiplies. The spot's contrast (the input with the spot minus the same fruit
    without, at the spot) falls with the light under detail (by 1/3 where the light is at 0.69)
    and barely moves under ratio; under ratio it is also the same in every channel, whatever the
    skin's colour."""
    size = 48
    contrast: dict[str, list[np.ndarray]] = {"detail": [], "ratio": []}
    for at in (0, 15):  # the middle (light 1.0) and near the rim (light 0.69)
        x = torch.from_numpy(to_nchw(np.concatenate([dome(at, size), dome(None, size)])))
        for mode in contrast:
            out = ColourInput(mode, size)(x).numpy()
            contrast[mode].append(out[0, :, size // 2, size // 2 + at]
                                  - out[1, :, size // 2, size // 2 + at])
    middle, rim = contrast["ratio"]
    assert np.all(middle < -0.5) and np.all(rim < -0.5)
    assert np.all(np.abs(rim / middle - 1) < 0.15)
    assert np.ptp(middle) < 0.05 * abs(middle.mean())  # the same share in every channel
    d_middle, d_rim = contrast["detail"]
    assert np.all(d_middle / d_rim > 1.3)  # detail: the same spot reads a third fainter
    assert np.ptp(d_middle) > 0.3 * abs(d_middle.mean())  # ... and in proportion to the channel


@pytest.mark.parametrize("colour", ["centred", "rgb+centred", "rgb+detail", "ratio", "rgb+ratio"])
def test_onnx_runtime_serves_what_torch_trained_on(tmp_path: Path, colour: str) -> None:
    trainer = trained(tmp_path, colour)
    predictor = served(tmp_path, trainer)
    crops = fruit(np.random.default_rng(9), 6, spotted=True)
    net = trainer.exportable().eval()
    with torch.no_grad():
        p_torch = torch.softmax(net(torch.from_numpy(to_nchw(crops))), 1)[:, 1].mean()
    assert abs(predictor.predict(crops).p_remove - float(p_torch)) < 1e-5


def test_the_key_changes_what_the_served_model_sees(tmp_path: Path) -> None:
    """Centred, an object's overall colour does not reach the net: the same fruit in two colours
    gets the same p_remove from the served model. With rgb, and with the default (both), it
    does not: a task told by colour alone (unripe among ripe) stays learnable."""
    rng = np.random.default_rng(4)
    crops = fruit(rng, 4, colour=(90, 120, 150), spotted=True)
    body = crops.max(axis=3, keepdims=True) > 0
    recoloured = np.where(body, crops.astype(np.int16) + np.array([40, -30, 20]), 0).astype(
        np.uint8)
    assert recoloured.min() >= 0 and int(crops[body[..., 0]].min()) > 30  # no clipping above
    p = {}
    for colour in ("rgb", "centred", "rgb+centred", "rgb+detail", "rgb+ratio"):
        predictor = served(tmp_path / colour, trained(tmp_path / colour, colour))
        p[colour] = (predictor.predict(crops).p_remove, predictor.predict(recoloured).p_remove)
    assert abs(p["centred"][0] - p["centred"][1]) < 1e-5
    assert abs(p["rgb"][0] - p["rgb"][1]) > 1e-3
    assert abs(p["rgb+centred"][0] - p["rgb+centred"][1]) > 1e-3
    assert abs(p["rgb+detail"][0] - p["rgb+detail"][1]) > 1e-3
    assert abs(p["rgb+ratio"][0] - p["rgb+ratio"][1]) > 1e-3
    assert LearnConfig().input_colour == "rgb+detail"


def test_a_checkpoint_for_another_colour_input_is_refused(tmp_path: Path) -> None:
    trainer = trained(tmp_path, "rgb", steps=2)
    trainer.save_checkpoint()
    other = Trainer(replace(trainer.cfg, input_colour="centred"), tmp_path)
    with pytest.raises(CheckpointError, match="input_colour"):
        other.load_checkpoint()
    assert Trainer(trainer.cfg, tmp_path).load_checkpoint()  # rgb, as before the key existed


def test_a_checkpoint_of_the_old_default_is_refused_and_set_aside_live(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """A checkpoint written under the previous default (rgb+centred) is another net's under the
    new one (rgb+detail): `replay --resume` refuses it (CheckpointError, exit 65), `vegbot run`'s
    learner sets it aside and starts afresh, and under its own colour input it still resumes."""
    import logging

    from daemon.learn.process import LearnerProcess

    old = trained(tmp_path, "rgb+centred", steps=2)
    old.save_checkpoint()
    written = (tmp_path / "checkpoint.pt").read_bytes()
    new_default = replace(old.cfg, input_colour=LearnConfig().input_colour)
    with pytest.raises(CheckpointError, match="input_colour"):
        Trainer(new_default, tmp_path).load_checkpoint()
    assert (tmp_path / "checkpoint.pt").read_bytes() == written  # refused, left untouched
    assert Trainer(old.cfg, tmp_path).load_checkpoint()
    with caplog.at_level(logging.ERROR, logger="vegbot.learn"):
        LearnerProcess(new_default, tmp_path, 30.0, resume=True, deterministic=False).close()
    aside = list(tmp_path.glob("checkpoint.pt.bad-*"))
    assert len(aside) == 1 and aside[0].read_bytes() == written
    assert any("learning starts afresh" in r.getMessage() for r in caplog.records)


def test_a_bad_value_exits_78_naming_the_key(tmp_path: Path) -> None:
    if not VEGBOT.exists():
        pytest.skip("no vegbot console script in this venv")
    cfg = tmp_path / "vegbot.toml"
    cfg.write_text('[belt]\nspeed_cm_s = 50.0\n[cameras]\nfps = 30.0\ndistance_cm = 90.0\n'
                   'px_per_cm = 12.0\n[cameras.anterior]\nsource = "a.mp4"\n'
                   '[cameras.posterior]\nsource = "p.mp4"\n[learn]\ninput_colour = "hsv"\n')
    r = subprocess.run([str(VEGBOT), "check-config", str(cfg)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 78, r.stderr
    assert r.stderr.strip().count("\n") == 0 and "learn.input_colour" in r.stderr
    assert "hsv" in r.stderr


def test_the_detail_span_is_the_blurs_and_a_checkpoint_for_another_is_refused(
        tmp_path: Path) -> None:
    """[learn] detail_span sets the local mean's sigma (side / span); it changes no tensor's
    shape, so the checkpoint's shape must tell the nets apart. The old span's checkpoints keep
    their old shape and load."""
    crops = fruit(np.random.default_rng(2), 2, spotted=True)
    x = torch.from_numpy(to_nchw(crops))
    with torch.no_grad():
        wide, narrow = (ColourInput("detail", SIZE, span)(x) for span in (8.0, 16.0))
    assert float((wide - narrow).abs().max()) > 0.05
    trainer = trained(tmp_path, "rgb+detail", steps=2)
    trainer.save_checkpoint()
    assert len(trainer._shape()) == 7  # the shape as it was before the key existed
    with pytest.raises(CheckpointError, match="shape"):
        Trainer(replace(trainer.cfg, detail_span=12.0), tmp_path).load_checkpoint()
    assert Trainer(replace(trainer.cfg), tmp_path).load_checkpoint()


def test_a_ratio_checkpoint_is_refused_under_detail_and_under_another_span(
        tmp_path: Path) -> None:
    """Ratio and detail have the same tensors; the colour input's index (and the span, which
    ratio's local mean uses too) in the checkpoint's shape is what tells them apart."""
    trainer = trained(tmp_path, "rgb+ratio", steps=2)
    trainer.save_checkpoint()
    with pytest.raises(CheckpointError, match="shape"):
        Trainer(replace(trainer.cfg, input_colour="rgb+detail"), tmp_path).load_checkpoint()
    with pytest.raises(CheckpointError, match="shape"):
        Trainer(replace(trainer.cfg, detail_span=12.0), tmp_path).load_checkpoint()
    assert Trainer(replace(trainer.cfg), tmp_path).load_checkpoint()
