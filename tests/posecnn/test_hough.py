"""Hough voting on ideal inputs (directions and depths from ground-truth masks and centres): centres within
1 px, Tz within 1 mm, every instance of a repeated class, occluded centres and centres off the mask; and its
search, batched over a frame's classes, pinned bit for bit against the straightforward computation
(hough_reference) on random frames with several instances per class."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from posecnn.hough import (HoughConfig, HoughDetections, _flat_maps, hough_voting, hough_voting_batch,
                           instance_masks, translation_from_center, vote_accumulator)
from ycbvideo.errors import BadInputError
from ycbvideo.geometry import backproject, project

from .hough_reference import straightforward_hough, walked_votes

N_CLASSES = 22
K = np.array([[260.0, 0.0, 80.4], [0.0, 262.0, 59.7], [0.0, 0.0, 1.0]])
H, W = 120, 160


def ideal_maps(objects, height=H, width=W):
    """label (H, W) and centre map (3n, H, W) for [(class, mask, T (3,))]: directions to the projected
    origin, depth T_z; later objects occlude earlier ones."""
    label = np.zeros((height, width), np.int64)
    center = np.zeros((3 * N_CLASSES, height, width), np.float32)
    vv, uu = np.mgrid[0:height, 0:width]
    for c, mask, T in objects:
        cu, cv = project(K, np.asarray(T, float)[None])[0]
        d = np.stack([cu - uu, cv - vv])
        d = d / np.maximum(np.linalg.norm(d, axis=0), 1e-12)
        label[mask] = c
        center[3 * c: 3 * c + 2, mask] = d[:, mask]
        center[3 * c + 2, mask] = T[2]
    return torch.from_numpy(label), torch.from_numpy(center)


def disc(cu, cv, r, height=H, width=W):
    vv, uu = np.mgrid[0:height, 0:width]
    return (uu - cu) ** 2 + (vv - cv) ** 2 <= r * r


def box(u1, v1, u2, v2, height=H, width=W):
    vv, uu = np.mgrid[0:height, 0:width]
    return (uu >= u1) & (uu <= u2) & (vv >= v1) & (vv <= v2)


def T_at(u, v, z):
    """Translation whose origin projects to (u, v) at depth z."""
    return backproject(K, np.array([[u, v]]), np.array([z]))[0]


def check_found(det, truth, px=1.0, mm=1.0):
    """Every true (class, T) has exactly one detection within px of its centre and mm of its Tz."""
    assert len(det) == len(truth)
    centres = det.centers.numpy()
    for c, T in truth:
        uv = project(K, np.asarray(T)[None])[0]
        d = np.linalg.norm(centres - uv, axis=1)
        d[det.class_ids.numpy() != c] = np.inf
        k = int(np.argmin(d))
        assert d[k] < px, (c, uv, centres)
        assert abs(float(det.depths[k]) - T[2]) < mm * 1e-3
        assert np.allclose(det.translations[k].numpy(), T, atol=2e-3)


def test_ideal_inputs_occluded_centres_repeated_class():
    T_ring = T_at(40.3, 50.6, 0.81)   # a ring: its centre pixel is not on the object (occluded)
    T_twin = T_at(121.7, 40.2, 1.23)  # the same class again
    T_cut = T_at(100.2, 99.4, 0.64)   # its centre lies below the visible strip (off the mask)
    T_third = T_at(20.5, 100.5, 0.95) # and a third instance of the ring's class
    ring = disc(40, 50, 22) & ~disc(40, 50, 9)
    objects = [
        (3, ring, T_ring),
        (3, box(110, 28, 133, 53), T_twin),
        (7, box(90, 103, 140, 116), T_cut),
        (3, disc(20, 100, 9), T_third),
        (12, disc(70, 85, 10), T_at(70.0, 85.0, 0.7)),
    ]
    label, center = ideal_maps(objects)
    det = hough_voting(label, center, K)
    check_found(det, [(c, T) for c, _, T in objects])
    # boxes bound the inlier pixels: here each instance's whole mask
    k = int(np.flatnonzero(det.class_ids.numpy() == 7)[0])
    assert det.boxes[k].tolist() == [90.0, 103.0, 140.0, 116.0]
    assert int(det.inliers[k]) == int(box(90, 103, 140, 116).sum())


def test_two_touching_instances_are_split_by_their_rays():
    left, right = T_at(50.0, 60.0, 0.9), T_at(78.5, 61.5, 1.1)
    objects = [(4, box(36, 45, 64, 75), left), (4, box(65, 45, 93, 78), right)]
    label, center = ideal_maps(objects)
    det = hough_voting(label, center, K)
    check_found(det, [(4, left), (4, right)])
    # every pixel is an inlier of its own instance, except the one at (50, 60), which sits on the left
    # centre and has no direction
    left_first = det.centers[:, 0].argsort()
    assert det.inliers[left_first].tolist() == [int(box(36, 45, 64, 75).sum()) - 1, int(box(65, 45, 93, 78).sum())]


def test_centre_outside_the_image():
    T = T_at(-12.0, 60.0, 0.7)  # truncated by the image border
    label, center = ideal_maps([(2, box(0, 40, 25, 80), T)])
    # the accumulator peaks in the border cell; the ray intersection carries the centre out to -12
    check_found(hough_voting(label, center, K), [(2, T)])
    # without refinement the centre stays a cell centre inside the image, unless a margin lets it out
    coarse = hough_voting(label, center, K, HoughConfig(refine_iterations=0))
    assert float(coarse.centers[0, 0]) == 1.5
    coarse = hough_voting(label, center, K, HoughConfig(refine_iterations=0, margin=32))
    # the 4-px cell holding (-12, 60) spans u -12.5 .. -8.5 and v 59.5 .. 63.5
    assert float(coarse.centers[0, 0]) == -10.5 and float(coarse.centers[0, 1]) == 61.5


def test_noisy_directions_and_outliers():
    rng = np.random.default_rng(0)
    T1, T2 = T_at(60.4, 55.3, 0.8), T_at(118.0, 80.0, 1.0)
    objects = [(5, disc(62, 58, 20), T1), (9, box(100, 62, 140, 100), T2)]
    label, center = ideal_maps(objects)
    c = center.numpy().copy()
    for cls in (5, 9):
        m = label.numpy() == cls
        ang = np.arctan2(c[3 * cls + 1, m], c[3 * cls, m]) + np.radians(rng.normal(0, 2.0, m.sum()))
        wild = rng.random(m.sum()) < 0.15  # 15 % of the pixels point anywhere
        ang[wild] = rng.uniform(-np.pi, np.pi, wild.sum())
        c[3 * cls, m], c[3 * cls + 1, m] = np.cos(ang), np.sin(ang)
        c[3 * cls + 2, m] += rng.normal(0, 0.005, m.sum()).astype(np.float32)
    det = hough_voting(label, torch.from_numpy(c), K)
    check_found(det, [(5, T1), (9, T2)], px=1.5, mm=2.0)


def test_vote_accumulator_hand_worked():
    # one pixel at (0, 0) looking along +u; cells of 4 px: the ray visits u = 2, 6, 10, 14 -> cells 0..3
    acc = vote_accumulator(torch.tensor([[0.0, 0.0]]), torch.tensor([[1.0, 0.0]]), 4, 16, 4)
    assert acc.tolist() == [[1.0, 1.0, 1.0, 1.0]]
    # looking along -u it leaves the grid at once
    assert vote_accumulator(torch.tensor([[0.0, 0.0]]), torch.tensor([[-1.0, 0.0]]), 4, 16, 4).sum() == 0
    # two rays crossing at (10, 10): the cell holding it collects both
    acc = vote_accumulator(torch.tensor([[0.0, 10.0], [10.0, 0.0]]), torch.tensor([[1.0, 0.0], [0.0, 1.0]]), 20, 20, 4)
    assert acc[2, 2] == 2 and acc.max() == 2


@pytest.mark.parametrize("skew", [0.0, 2.5])
def test_translation_from_center_matches_backprojection(skew):
    """The voted centre and depth give the point that projects back onto the centre, skewed camera too."""
    K_ = K.copy()
    K_[0, 1] = skew
    uv = np.array([[10.0, 20.0], [150.5, 3.25], [300.0, 230.0]])
    z = np.array([0.5, 1.7, 0.9])
    T = translation_from_center(torch.tensor(uv, dtype=torch.float64), torch.tensor(z), torch.tensor(K_))
    assert np.allclose(T.numpy(), backproject(K_, uv, z), atol=1e-12)
    assert np.allclose(project(K_, T.numpy()), uv, atol=1e-9)
    assert np.allclose(T.numpy()[:, 2], z)


def test_no_gradient_batch_and_bad_input():
    label, center = ideal_maps([(6, disc(80, 60, 15), T_at(80.0, 60.0, 1.0))])
    center = center.clone().requires_grad_(True)
    det = hough_voting_batch(torch.stack([label, torch.zeros_like(label), label]), torch.stack([center] * 3),
                             np.stack([K] * 3))
    assert det.batch_index.tolist() == [0, 2]
    assert not det.depths.requires_grad and not det.translations.requires_grad
    with pytest.raises(BadInputError, match="center"):
        hough_voting(label, center[:5], K)
    assert len(hough_voting(torch.zeros_like(label), center, K)) == 0


def test_noise_makes_no_instance_and_two_of_one_class_make_two():
    """Pixels of a class whose rays point anywhere (a mislabelled patch) give no detection, however many
    they are; beside them, two separate instances of one class give two detections with their own
    inliers, and each instance's mask (``instance_masks``) holds its own pixels only."""
    rng = np.random.default_rng(3)
    a, b = T_at(35.0, 40.0, 0.9), T_at(120.0, 45.0, 1.05)
    objects = [(8, disc(35, 40, 14), a), (8, box(105, 30, 135, 60), b)]
    label, center = ideal_maps(objects)
    noise = box(20, 75, 140, 115)  # 4,961 pixels labelled 8 with random directions: ~2.5 % point at any one cell
    lab = label.numpy().copy()
    c = center.numpy().copy()
    lab[noise] = 8
    ang = rng.uniform(-np.pi, np.pi, int(noise.sum()))
    c[24, noise], c[25, noise] = np.cos(ang), np.sin(ang)
    c[26, noise] = rng.uniform(0.5, 1.5, int(noise.sum()))
    det = hough_voting(torch.from_numpy(lab), torch.from_numpy(c), K)
    check_found(det, [(8, a), (8, b)])
    # every pixel of each is its inlier but the one on its centre (no direction there); no stray noise pixel
    assert sorted(det.inliers.tolist()) == sorted([int(disc(35, 40, 14).sum()) - 1, int(box(105, 30, 135, 60).sum()) - 1])
    # the noise alone: nothing (without the agreement test it would be several instances)
    only = np.where(noise, 8, 0)
    assert len(hough_voting(torch.from_numpy(only), torch.from_numpy(c), K)) == 0
    loose = hough_voting(torch.from_numpy(only), torch.from_numpy(c), K, HoughConfig(min_agreement=0.0))
    assert len(loose) >= 1
    # per-instance masks: each detection's own pixels, the noise's stray pointers excepted
    masks = instance_masks(torch.from_numpy(lab), torch.from_numpy(c), det).numpy()
    for k in range(len(det)):
        own = disc(35, 40, 14) if float(det.centers[k, 0]) < 80 else box(105, 30, 135, 60)
        assert (masks[own] == k).all()
        assert ((masks == k) & ~own & ~noise).sum() == 0
    assert set(np.unique(masks[lab == 0])) == {-1}


def test_classes_restricts_the_classes_voted_for():
    objects = [(2, disc(40, 60, 12), T_at(40.0, 60.0, 0.8)), (6, disc(110, 60, 12), T_at(110.0, 60.0, 0.9))]
    label, center = ideal_maps(objects)
    assert hough_voting(label, center, K, classes=[6]).class_ids.tolist() == [6]
    both = hough_voting_batch(label[None], center[None], K, classes=[2, 6])
    assert both.class_ids.tolist() == [2, 6]


def random_frame(seed: int, width: int = 160):
    """label and centre map: 3-5 classes with 2-3 instances each (discs and boxes, centres up to 15 px
    off the image, 2 degrees of direction noise), one noise patch, and one class whose directions are a
    smooth random field."""
    rng = np.random.default_rng(seed)
    objects = []
    for c in rng.choice(np.arange(1, N_CLASSES - 1), size=rng.integers(3, 6), replace=False):
        for _ in range(rng.integers(2, 4)):
            cu, cv = rng.uniform(-15, width + 15), rng.uniform(-15, H + 15)
            size = rng.uniform(6, 22)
            mask = (disc(cu, cv, size, width=width) if rng.random() < 0.5 else
                    box(cu - size, cv - size * 0.7, cu + size, cv + size * 0.7, width=width))
            if mask.sum() > 0:
                objects.append((int(c), mask, T_at(cu, cv, rng.uniform(0.5, 1.5))))
    label, center = ideal_maps(objects, width=width)
    lab, cen = label.numpy().copy(), center.numpy().copy()
    for c in np.unique(lab[lab > 0]):
        m = lab == c
        ang = np.arctan2(cen[3 * c + 1, m], cen[3 * c, m]) + np.radians(rng.normal(0, 2.0, m.sum()))
        cen[3 * c, m], cen[3 * c + 1, m] = np.cos(ang), np.sin(ang)
    u1, v1 = rng.integers(0, width - 40), rng.integers(0, H - 30)
    patch = box(u1, v1, u1 + 40, v1 + 30, width=width)
    c = int(rng.integers(1, N_CLASSES))
    lab[patch] = c
    ang = rng.uniform(-np.pi, np.pi, int(patch.sum()))
    cen[3 * c, patch], cen[3 * c + 1, patch], cen[3 * c + 2, patch] = np.cos(ang), np.sin(ang), 1.0
    # a smooth random field over a band of the image: rays of a random conv net's kind, with sinks
    vv, uu = np.mgrid[0:H, 0:width]
    c = int(rng.integers(1, N_CLASSES))
    band = (vv > rng.integers(0, H // 2)) & (vv < rng.integers(H // 2, H)) & (rng.random((H, width)) < 0.8)
    phase = rng.uniform(0, 2 * np.pi, 4)
    fx = np.sin(uu / 17.0 + phase[0]) + np.cos(vv / 13.0 + phase[1])
    fy = np.cos(uu / 11.0 + phase[2]) + np.sin(vv / 19.0 + phase[3])
    lab[band] = c
    cen[3 * c, band], cen[3 * c + 1, band], cen[3 * c + 2, band] = fx[band], fy[band], 0.9
    return torch.from_numpy(lab), torch.from_numpy(cen)


CONFIGS = {
    "default": HoughConfig(),
    "margin, one refinement, short rays": HoughConfig(margin=16, refine_iterations=1, max_ray_length=90.0),
    "no agreement test, few instances": HoughConfig(min_agreement=0.0, max_instances=2, max_rejections=2),
    "wide window, coarse cells": HoughConfig(agreement_window=7, cell=8, min_inliers=10, nms_radius=1),
}


def same_detections(a: HoughDetections, b: HoughDetections) -> None:
    for f in HoughDetections.__dataclass_fields__:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and torch.equal(x.to(y.dtype), y), (f, x, y)


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("seed", (4, 8, 17, 19))  # frames where the rarer branches change the result
def test_batched_search_matches_the_straightforward_computation(seed, name):
    label, center = random_frame(seed)
    cfg = CONFIGS[name]
    det = hough_voting(label, center, K, cfg)
    same_detections(det, straightforward_hough(label, center, K, cfg))
    # the frames make what the search must get right: classes with several instances, and rejected peaks
    assert len(det) >= 3 and int(torch.unique_consecutive(det.class_ids, return_counts=True)[1].max()) >= 2


def test_a_channels_last_centre_map_gives_the_same_detections():
    """The network's inference layout (channels last: a view of an (H, W, 3n) tensor) is read in place,
    the same values as the channel-after-channel map's; a strided map that is neither is read too."""
    label, center = random_frame(8)
    det = hough_voting(label, center, K)
    assert len(det) >= 3
    pixel_major = center.permute(1, 2, 0).contiguous().permute(2, 0, 1)  # same values, channels last
    assert not pixel_major.is_contiguous()
    maps, k_step, i_step = _flat_maps(pixel_major)
    assert maps.data_ptr() == pixel_major.data_ptr() and (k_step, i_step) == (1, center.shape[0])  # no copy
    assert maps[5 * k_step + (7 * center.shape[2] + 9) * i_step] == center[5, 7, 9]
    same_detections(hough_voting(label, pixel_major, K), det)
    batch = center[None].contiguous(memory_format=torch.channels_last)
    same_detections(hough_voting_batch(label[None], batch, K), det)
    wider = torch.zeros(center.shape[0], H, center.shape[2] + 3)
    wider[:, :, 3:] = center
    same_detections(hough_voting(label, wider[:, :, 3:], K), det)  # neither layout: copied


@pytest.mark.parametrize("compiled", [True, False])
def test_a_map_of_some_classes_channels_gives_their_detections(monkeypatch, compiled):
    """``center_ids``: a map holding only some classes' channels (inference's, in any order, either layout)
    gives the full map's detections of those classes bit for bit, on the compiled and the torch path; the
    other labelled classes are not searched; instance masks read the same channels; bad ids are refused."""
    import posecnn.hough as hough

    if not compiled:
        monkeypatch.setattr(hough, "_kernels", lambda device: None)
    elif hough._kernels(torch.device("cpu")) is None:
        pytest.skip("numba is not installed")
    label, center = random_frame(17)
    full = hough_voting(label, center, K)
    found = sorted(set(full.class_ids.tolist()))
    assert len(found) >= 3
    ids = [found[2], found[0]]  # not ascending
    part = center[[3 * c + j for c in ids for j in range(3)]]
    expected = hough_voting(label, center, K, classes=ids)
    for layout in (part, part.permute(1, 2, 0).contiguous().permute(2, 0, 1)):
        det = hough_voting(label, layout, K, center_ids=ids)
        assert sorted(set(det.class_ids.tolist())) == sorted(ids)
        same_detections(det, expected)
        same_detections(hough_voting_batch(label[None], layout[None], K, center_ids=ids), expected)
        masks = instance_masks(label, layout, det, center_ids=ids)
        assert torch.equal(masks, instance_masks(label, center, det))
    with pytest.raises(BadInputError, match="center_ids"):
        hough_voting(label, part, K, center_ids=ids[:1])  # 6 channels, one id
    with pytest.raises(BadInputError, match="center_ids"):
        hough_voting(label, part, K, center_ids=[ids[0], ids[0]])
    with pytest.raises(BadInputError, match="center_ids"):
        hough_voting(label, part, K, center_ids=[0, ids[0]])


def test_the_callers_thread_setting_is_restored(monkeypatch):
    """Hough voting runs its small operations on one thread and gives the caller's setting back, also
    where it raises inside; the detections are those it gives on one thread."""
    import posecnn.hough as hough

    label, center = random_frame(4)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        alone = hough_voting(label, center, K)
        torch.set_num_threads(2)
        same_detections(hough_voting(label, center, K), alone)
        assert torch.get_num_threads() == 2

        def inside(*args):
            assert torch.get_num_threads() == 1
            raise RuntimeError("stop")

        monkeypatch.setattr(hough, "_search", inside)
        with pytest.raises(RuntimeError, match="stop"):
            hough_voting(label, center, K)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_several_instances_and_one_off_the_image():
    """An ideal frame whose search takes several rounds: three instances of one class (one centred off
    the image) beside a class with one; found exactly as class after class does."""
    objects = [(4, disc(30, 40, 12), T_at(30.0, 40.0, 0.8)), (4, box(0, 70, 20, 110), T_at(-9.0, 90.0, 0.9)),
               (4, box(100, 20, 130, 50), T_at(115.0, 35.0, 1.1)), (9, disc(80, 90, 15), T_at(80.0, 90.0, 1.0))]
    label, center = ideal_maps(objects)
    det = hough_voting(label, center, K)
    assert det.class_ids.tolist() == [4, 4, 4, 9]
    assert float(det.centers[:, 0].min()) == pytest.approx(-9.0, abs=0.5)
    same_detections(det, straightforward_hough(label, center, K, HoughConfig()))


def test_vote_accumulator_walks_only_the_steps_inside():
    """The accumulator walks each ray only as far as the grid (rays sorted by length, in chunks): the
    same votes as walking every ray to the end, rays from the border and with a margin included."""
    g = torch.Generator().manual_seed(5)
    pixels = (torch.rand(3000, 2, generator=g) * torch.tensor([160.0, 120.0])).floor()
    pixels[:50, 0] = 0.0  # on the border, some looking out
    directions = torch.nn.functional.normalize(torch.randn(3000, 2, generator=g), dim=1)
    for margin, length in ((0, None), (12, None), (0, 60.0)):
        assert torch.equal(vote_accumulator(pixels, directions, 120, 160, 4, margin, length),
                           walked_votes(pixels, directions, 120, 160, 4, margin, length))


@pytest.mark.parametrize("most", [25, 1100])  # counted in a histogram; sorted (too many values to count)
def test_lower_medians_are_torch_medians(most):
    """The agreement's medians and least shares of many candidates at once: torch.median's value (the
    lower of the two middle ones) and the minimum of each group's float32 shares part / whole, groups of
    even and odd sizes, ties and shares of 0 and 1 included."""
    from posecnn.hough import _lower_medians

    g = torch.Generator().manual_seed(2)
    group = torch.sort(torch.randint(0, 9, (400,), generator=g)).values
    whole = torch.randint(1, 26, (400,), generator=g)
    whole[:40] = torch.randint(most - 3, most + 1, (40,), generator=g)
    part = (torch.rand(400, generator=g) * (whole + 1)).long().clamp_max(whole)
    part[-30:] = whole[-30:]
    values = part.float() / whole.float()
    medians, least = _lower_medians(part, whole, most, group, 9)
    assert medians == [float(values[group == k].median()) for k in range(9)]
    assert least == [float(values[group == k].min()) for k in range(9)]
    assert set(torch.bincount(group).remainder(2).tolist()) == {0, 1}  # groups of even and of odd sizes
    assert float(values.min()) == 0.0 and float(values.max()) == 1.0


def test_rounded_root_is_the_double_root_rounded():
    """The directions' lengths: float32 roots correctly rounded, as the double root rounded to float32
    (torch's own float32 root on the CPU differs from it in about 1 of 6 of these)."""
    from posecnn.hough import _rounded_root

    g = torch.Generator().manual_seed(4)
    n = torch.randn(100_000, 2, generator=g)
    x = n[:, 0] * n[:, 0] + n[:, 1] * n[:, 1]
    assert torch.equal(_rounded_root(x), torch.sqrt(x.double()).float())


@pytest.mark.parametrize("name", list(CONFIGS))
def test_the_compiled_path_gives_the_torch_paths_detections(monkeypatch, name):
    """With numba (the ``fast`` extra) the loops over pixels x centres run compiled; without, in torch:
    the detections are the same bit for bit (frames with several instances per class, strays and
    rejected peaks), so the pinned tests above hold on either path."""
    pytest.importorskip("numba")
    import posecnn.hough as hough

    assert hough._kernels(torch.device("cpu")) is not None
    for seed in (4, 17):
        label, center = random_frame(seed)
        compiled = hough_voting(label, center, K, CONFIGS[name])
        with monkeypatch.context() as m:
            m.setattr(hough, "_kernels", lambda device: None)
            in_torch = hough_voting(label, center, K, CONFIGS[name])
        assert len(compiled) >= 3
        same_detections(compiled, in_torch)
    some = [int(c) for c in torch.unique(compiled.class_ids)][:2] + [N_CLASSES + 3]  # and one without a map
    narrow = label.to(torch.uint8)  # labels as PNGs hold them
    compiled = hough_voting(narrow, center, K, CONFIGS[name], classes=some)
    monkeypatch.setattr(hough, "_kernels", lambda device: None)
    assert len(compiled) >= 1
    same_detections(compiled, hough_voting(narrow, center, K, CONFIGS[name], classes=some))


def test_the_compiled_ray_intersection_is_torchs_bit_for_bit():
    """The kernels move the centres with the float32 operations of the torch path's solve, also where the
    determinant lies at its threshold (1e-3 n^2) and where a centre has no rays (kept)."""
    pytest.importorskip("numba")
    from posecnn import _hough_kernels
    from posecnn.hough import _solved_lines

    g = torch.Generator().manual_seed(0)
    k = 50_000
    n = torch.randint(0, 3000, (k,), generator=g)
    S = torch.randn(k, 5, generator=g) * n[:, None].float().clamp_min(1) * torch.rand(k, 1, generator=g) * 3
    S[:, 0] = S[:, 0].abs() + 1
    at = slice(k // 2, None)  # half of them with a d near (1e-3 n^2 + b^2) / a
    S[at, 2] = (S[at, 1] ** 2 + 1e-3 * n[at].float().clamp_min(1) ** 2) / S[at, 0]
    c = torch.randn(k, 2, generator=g) * 100
    which = torch.rand(k, generator=g) < 0.9
    cx, cy = (x.contiguous().numpy().copy() for x in c.T)
    _hough_kernels.solve_lines(S.numpy(), n.numpy(), cx, cy, which.numpy(), np.float32(1e-3))
    moved = torch.stack([torch.from_numpy(cx), torch.from_numpy(cy)], dim=1)
    expected = torch.where(which[:, None], _solved_lines(S, n, c), c)
    assert torch.equal(moved, expected)
    kept = (expected == c).all(1)
    assert 0.2 < float(kept[which].float().mean()) < 0.8  # both branches, many times


def test_the_compiled_peaks_tops_and_bounds_are_torchs():
    """The search's small steps, compiled: a cell is a peak where it is the largest of its window (torch:
    ``acc >= max_pool2d(acc)``, with -inf padding at the borders), ties included; each row's top, a place
    of it and its ties; each group's least and largest coordinate."""
    pytest.importorskip("numba")
    from posecnn import _hough_kernels as kernels

    g = torch.Generator().manual_seed(3)
    acc = torch.randint(0, 6, (4, 13, 17), generator=g).float()  # few values: many ties, peaks at the borders
    acc[2] = 0
    least = np.array([0.0, 3.0, 1.0, 5.0], dtype=np.float32)
    for r in (0, 1, 2, 4):
        pooled = torch.nn.functional.max_pool2d(acc[:, None], 2 * r + 1, stride=1, padding=r)[:, 0]
        expected = (acc >= pooled) & (acc > 0) & (acc >= torch.from_numpy(least)[:, None, None])
        got = torch.from_numpy(kernels.window_peaks(acc.numpy(), r, least))
        assert torch.equal(got, expected) and 0 < int(got.sum()) < int((acc > 0).sum())
    rows = acc.view(4, -1)
    top, at, ties = kernels.row_tops(rows.numpy())
    assert torch.equal(torch.from_numpy(top), rows.max(dim=1).values)
    assert torch.equal(torch.from_numpy(ties), (rows == rows.max(dim=1).values[:, None]).sum(1))
    assert all(rows[i, at[i]] == top[i] for i in range(4))
    group = torch.randint(0, 5, (1000,), generator=g)
    group[group == 3] = 4  # group 3 empty
    for x, big in ((torch.randn(1000, generator=g), float("inf")), (torch.randint(-50, 50, (1000,), generator=g), 1 << 40)):
        lo, hi = kernels.group_bounds(group.numpy(), x.numpy(), 5, big)
        for k in range(5):
            part = x[group == k]
            assert (lo[k], hi[k]) == ((part.min(), part.max()) if part.numel() else (big, -big))


def test_the_compiled_votes_are_the_torch_walks():
    """The vote walk set up in one compiled pass (start, exit, steps) gives the torch path's grids, for a
    subset of the rays, in float32 and float64, with a margin and rays leaving at every side."""
    pytest.importorskip("numba")
    import posecnn.hough as hough

    g = torch.Generator().manual_seed(5)
    n = 3000
    ang = torch.rand(n, generator=g) * 2 * np.pi
    ang[:8] = torch.tensor([0, np.pi / 2, np.pi, 3 * np.pi / 2] * 2)  # axis-aligned: a direction's zero part
    rays = hough._Rays(torch.rand(n, generator=g) * (W - 1), torch.rand(n, generator=g) * (H - 1), torch.cos(ang),
                       torch.sin(ang))
    group = torch.randint(0, 3, (n,), generator=g)
    sel = torch.sort(torch.randperm(n, generator=g)[: n // 2]).values
    for dtype in (torch.float32, torch.float64):
        r = hough._Rays(*(x.to(dtype) for x in (rays.u, rays.v, rays.nx, rays.ny)))
        for margin, length in ((0, None), (8, 40.0)):
            compiled = hough._vote_grids(r, sel, group, 3, H, W, 4, margin, length)
            with pytest.MonkeyPatch.context() as m:
                m.setattr(hough, "_kernels", lambda device: None)
                torch_path = hough._vote_grids(r, sel, group, 3, H, W, 4, margin, length)
            assert torch.equal(compiled, torch_path) and float(compiled.sum()) > n


@pytest.mark.parametrize("window", (5, 7, 33))
def test_the_compiled_agreements_are_the_torch_medians(monkeypatch, window):
    """Each candidate's lower median and least share of agreeing pixels, compiled (the window counts, and a
    histogram of the shares' pairs or, for a large window, a sort) and in torch (box sums and
    ``_lower_medians``), on a frame's classes with half their pixels inliers and some pixels claimed already:
    the same values."""
    pytest.importorskip("numba")
    import posecnn.hough as hough

    label, center = random_frame(8)
    cfg = HoughConfig(agreement_window=window)
    found = hough._labelled_classes(label, center, None, cfg)
    st = hough._start_search(found, hough._window_counts(found.canvas, None), H, W, cfg)
    g = torch.Generator().manual_seed(window)
    C = len(found.ids)
    st.free_counts -= torch.randint(0, 3, st.free_counts.shape, generator=g)  # as after claims
    st.free_counts.clamp_(min=1)
    idx = torch.arange(found.slot.numel())
    owner = torch.where(torch.rand(idx.numel(), generator=g) < 0.5, found.slot, -1)
    ask = [s for s in range(C) if s % 3 != 1 and int((owner == s).sum())]
    compiled = hough._agreements(st, idx, owner, ask)
    monkeypatch.setattr(hough, "_kernels", lambda device: None)
    assert compiled == hough._agreements(st, idx, owner, ask) and len(ask) >= 3
