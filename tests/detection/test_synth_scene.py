"""render_scene draws beetles exactly where and as large as asked; make_image is untouched."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from vinescout.detection.errors import OptionError
from vinescout.detection.synth import SceneObject, make_image, outline_scale, render_scene

MAKE_IMAGE_SHA256 = "915cfd4227ac2fa60ceb557dc3bdc0840530187e3fba2559948798a56133429e"
"""make_image(np.random.default_rng(0)) before render_scene was added: the shipped model and
the dataset tests depend on the generator staying bit-identical."""
MAKE_IMAGE_0_7_SHA256 = "79caeddbdae98be3df94262cb8cd6d58ed2a68efbf688fd1a6bba39c6a08cd01"
"""Pixels and objects of make_image for seeds 0-7 (all three classes among them), same origin."""


def test_make_image_is_unchanged():
    img, objects = make_image(np.random.default_rng(0))
    assert hashlib.sha256(img.tobytes()).hexdigest() == MAKE_IMAGE_SHA256
    assert objects == [([55.0, 60.0, 203.0, 207.0], 2)]
    h = hashlib.sha256()
    for seed in range(8):
        img, objects = make_image(np.random.default_rng(seed))
        h.update(img.tobytes())
        h.update(repr(objects).encode())
    assert h.hexdigest() == MAKE_IMAGE_0_7_SHA256


def test_render_scene_is_deterministic():
    objs = [SceneObject("popillia_japonica", 100.5, 80.25, 30, 20), SceneObject("cetonia_aurata", 220, 150, 45, -70)]
    a, ta = render_scene(np.random.default_rng(5), objs, light=(0.9, 1.1, 1.0), blur=0.8)
    b, tb = render_scene(np.random.default_rng(5), objs, light=(0.9, 1.1, 1.0), blur=0.8)
    c, _ = render_scene(np.random.default_rng(6), objs, light=(0.9, 1.1, 1.0), blur=0.8)
    assert np.array_equal(np.asarray(a), np.asarray(b)) and ta == tb
    assert not np.array_equal(np.asarray(a), np.asarray(c))
    assert a.size == (320, 240) and a.mode == "RGB"
    assert [cls for _, cls in ta] == [0, 1]


@pytest.mark.parametrize("cls", ["popillia_japonica", "cetonia_aurata", "phyllopertha_horticola"])
@pytest.mark.parametrize("length", [6.0, 17.3, 40.0, 80.0])
def test_box_matches_the_requested_length_and_centre(cls, length):
    u, v = 150.3, 110.7
    _, truth = render_scene(np.random.default_rng(1), [SceneObject(cls, u, v, length)])
    (box, k), = truth
    assert abs((box[0] + box[2]) / 2 - u) < 1 and abs((box[1] + box[3]) / 2 - v) < 1
    assert abs((box[3] - box[1]) - outline_scale(cls) * length) < 1  # head up: the long side is vertical
    assert 1.0 < outline_scale(cls) < 1.2  # legs and antennae reach a little past the body


def test_turning_a_beetle_swaps_its_box_sides():
    _, up = render_scene(np.random.default_rng(1), [SceneObject("popillia_japonica", 160, 120, 60, 0)])
    _, side = render_scene(np.random.default_rng(1), [SceneObject("popillia_japonica", 160, 120, 60, 90)])
    (b0, _), (b1, _) = up[0], side[0]
    assert b0[3] - b0[1] == pytest.approx(b1[2] - b1[0], abs=0.5)
    assert b0[2] - b0[0] == pytest.approx(b1[3] - b1[1], abs=0.5)



def test_angle_turns_the_head_counter_clockwise():
    """At +90 deg the head (green fore-body) is on the left, the coppery elytra on the right."""
    img, truth = render_scene(np.random.default_rng(4), [SceneObject("popillia_japonica", 160, 120, 80, 90)])
    (box, _), = truth
    a = np.asarray(img, float)[int(box[1]):int(box[3]), int(box[0]):int(box[2])]
    greenness = a[..., 1] - a[..., 0]
    half = a.shape[1] // 2
    assert greenness[:, :half].mean() > greenness[:, half:].mean() + 20


def test_light_and_blur_change_the_frame():
    objs = [SceneObject("popillia_japonica", 160, 120, 40)]
    plain, _ = render_scene(np.random.default_rng(7), objs)
    bright, _ = render_scene(np.random.default_rng(7), objs, light=(1.3, 1.0, 1.0))
    blurred, _ = render_scene(np.random.default_rng(7), objs, blur=2.0)
    assert np.asarray(bright, float).mean() > np.asarray(plain, float).mean() + 10
    assert np.abs(np.diff(np.asarray(blurred, float), axis=1)).mean() < np.abs(np.diff(np.asarray(plain, float), axis=1)).mean()

def test_beetle_pixels_sit_inside_its_box():
    rng_state = 3
    bare, _ = render_scene(np.random.default_rng(rng_state), [])
    img, truth = render_scene(np.random.default_rng(rng_state), [SceneObject("popillia_japonica", 90.4, 140.6, 24, 33)])
    diff = np.abs(np.asarray(img, float) - np.asarray(bare, float)).sum(axis=2) > 30
    ys, xs = np.nonzero(diff)
    (box, _), = truth
    assert diff.sum() > 50
    # the shadow reaches ~1/30 of the size past the box; nothing else changed
    assert xs.min() >= box[0] - 1 and ys.min() >= box[1] - 1
    assert xs.max() <= box[2] + 2 and ys.max() <= box[3] + 2


def test_a_three_pixel_beetle_is_drawn():
    bare, _ = render_scene(np.random.default_rng(2), [])
    img, truth = render_scene(np.random.default_rng(2), [SceneObject("popillia_japonica", 200.5, 60.5, 3.0)])
    (box, _), = truth
    assert 2.8 < box[3] - box[1] < 3.8 and 2.8 < box[2] - box[0] < 3.8  # not clamped up to 4 px
    diff = np.abs(np.asarray(img, float) - np.asarray(bare, float)).sum(axis=2)
    assert diff[59:62, 199:202].max() > 60  # the smudge is there, at its place
    x0, y0, x1, y1 = int(np.floor(box[0])), int(np.floor(box[1])), int(np.ceil(box[2])), int(np.ceil(box[3]))
    diff[y0:y1 + 1, x0:x1 + 1] = 0  # its box, and the shadow's tenth of a pixel past it
    assert diff.max() < 1  # and nowhere else


def test_partly_outside_is_clipped_wholly_outside_is_refused():
    _, truth = render_scene(np.random.default_rng(0), [SceneObject("cetonia_aurata", 5, 120, 50)])
    (box, _), = truth
    assert box[0] == 0.0 and box[2] > 20
    with pytest.raises(OptionError, match="wholly outside"):
        render_scene(np.random.default_rng(0), [SceneObject("cetonia_aurata", -80, 120, 50)])
    with pytest.raises(OptionError, match="wholly outside"):
        render_scene(np.random.default_rng(0), [SceneObject("popillia_japonica", 160, 245, 6)])


@pytest.mark.parametrize("kwargs, field", [
    (dict(cls="ladybird", u=1, v=1, length_px=5), "SceneObject.cls"),
    (dict(cls="popillia_japonica", u=float("nan"), v=1, length_px=5), "SceneObject.u"),
    (dict(cls="popillia_japonica", u=1, v=1, length_px=0), "SceneObject.length_px"),
    (dict(cls="popillia_japonica", u=1, v=1, length_px=5, angle_deg=float("inf")), "SceneObject.angle_deg"),
])
def test_scene_object_refuses_bad_values(kwargs, field):
    with pytest.raises(OptionError, match=field):
        SceneObject(**kwargs)


def test_outline_scale_refuses_an_unknown_class():
    with pytest.raises(OptionError, match="cls"):
        outline_scale("ladybird")


def test_render_scene_refuses_bad_options():
    rng = np.random.default_rng(0)
    with pytest.raises(OptionError, match="width"):
        render_scene(rng, [], width=4)
    with pytest.raises(OptionError, match="blur"):
        render_scene(rng, [], blur=-1)
    with pytest.raises(OptionError, match="light"):
        render_scene(rng, [], light=(1.0, 0.0, 1.0))
