"""The simulator's camera draws at sub-pixel belt travel, as a sensor integrating light would."""

from dataclasses import replace

import numpy as np

from daemon.sim import scenario
from daemon.sim.render import CameraRenderer, Scene
from daemon.sim.scenario import SimOptions, plan
from daemon.sim.surface import BeltStrip

OPTS = SimOptions(minutes=0.5, seed=3, width=320, height=240, px_per_cm=6.0)


def _renderers(objects: list, noise: bool = True
               ) -> tuple[CameraRenderer, CameraRenderer, scenario._Plan]:
    """One camera drawing the objects, one the same belt empty (same seed: same noise draws)."""
    p = plan(OPTS)
    style = OPTS.look()
    if not noise:
        style = replace(style, camera=replace(style.camera, noise_sigma=0.0))
    out = []
    for objs in (objects, []):
        belt = BeltStrip(p.geometry, scenario._rng(OPTS.seed, scenario._BELT), style.belt)
        scene = Scene(p.geometry, objs, p.outcomes, belt, style.shading, style.max_radius_cm())
        out.append(CameraRenderer("anterior", scene,
                                  scenario._rng(OPTS.seed, scenario._CAMERA["anterior"]), style))
    return out[0], out[1], p


def test_an_object_moves_by_the_fraction_of_a_pixel_the_belt_moved():
    p = plan(OPTS)
    o = p.objects[0]
    drawn, empty, _ = _renderers([o])
    g = p.geometry
    # Travel that puts the object mid-view (whole pixels: the object keeps its own fraction of
    # u_px; the test looks only at how far it moves per step of travel).
    base = float(np.floor(o.u_px + g.view_offset_px("anterior") + g.along_px / 2))
    centroids, truth = [], []
    for f in (0.0, 0.25, 0.5, 0.75, 1.0):
        image, seen = drawn.render(base + f, 1.0)
        belt, _ = empty.render(base + f, 1.0)
        diff = np.abs(image.astype(np.float64) - belt.astype(np.float64)).sum(axis=2)
        xs = np.arange(diff.shape[1])
        centroids.append(float((diff.sum(axis=0) * xs).sum() / diff.sum()))
        truth.append(seen[0].cx)
    steps = np.diff(centroids)
    # The object's light moves a quarter pixel each step (whole-pixel drawing: 0, 0, 0, 1 or so).
    assert np.all(np.abs(steps - 0.25) < 0.04), steps
    # The image is the canvas turned (geometry.to_image): the truth moves with it, exactly.
    assert np.allclose(np.abs(np.diff(truth)), 0.25, atol=1e-9), truth


def test_the_belt_surface_moves_by_sub_pixel_travel_too():
    _, empty, _ = _renderers([], noise=False)
    # Whole-pixel travel T and T + 1, and T + 0.5 between: the texture's half-way mix.
    # (render hands back its own buffer: copied before the next frame overwrites it)
    a, b, half = (empty.render(t, 1.0)[0].astype(np.float64) for t in (400.0, 401.0, 400.5))
    mix = (a + b) / 2
    # Within the two roundings (the blend's and the camera's), where the neighbours differ.
    assert np.abs(half - mix).max() <= 1.5
    assert np.abs(a - mix).mean() > 0.5


def test_produce_lands_off_the_pixel_grid():
    p = plan(OPTS)
    fractions = np.asarray([o.u_px % 1.0 for o in p.objects])
    assert len(fractions) > 20
    assert 0.2 < float(np.mean(fractions)) < 0.8 and float(np.std(fractions)) > 0.2
