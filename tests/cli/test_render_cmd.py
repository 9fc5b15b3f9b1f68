"""``ycbv render DIR``: overlays of the real sample frame (silhouettes and edges), data_syn folders,
--every, and clear errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image
from scipy.ndimage import binary_dilation, binary_erosion

from cli.main import main
from ycbvideo.vis.overlay import PALETTE, class_color

SAMPLE_FILES = ("color.png", "depth.png", "label.png", "meta.mat", "box.txt")


def write_mesh_models(models: Path, meshes: dict[str, trimesh.Trimesh]) -> None:
    for name, mesh in meshes.items():
        (models / name).mkdir(parents=True, exist_ok=True)
        trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(models / name / "textured.obj")


@pytest.fixture(scope="module")
def real_root(tmp_path_factory, real_frame_prefix, real_models) -> Path:
    """A YCB-Video root with video 0000 holding the real frame twice (000001, 000002) and models/ with the
    sample meshes shifted into the model frame."""
    root = tmp_path_factory.mktemp("ycbv")
    video = root / "data" / "0000"
    video.mkdir(parents=True)
    for frame in ("000001", "000002"):
        for suffix in SAMPLE_FILES:
            shutil.copy(f"{real_frame_prefix}-{suffix}", video / f"{frame}-{suffix}")
    write_mesh_models(root / "models", {m.name: m.mesh for m in real_models})
    return root


def name_tag_zone(region: np.ndarray) -> np.ndarray:
    """Where a class name may be written: a band just above the top-left corner of the object's box (the
    documented placement), generous in size."""
    v, u = np.nonzero(region)
    zone = np.zeros_like(region)
    zone[max(v.min() - 20, 0) : v.min() + 3, max(u.min() - 2, 0) : u.min() + 160] = True
    return zone


def read_png(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"))


def test_palette_has_21_distinct_colours():
    assert len(PALETTE) == 21 and len(set(PALETTE)) == 21
    assert class_color(14) == PALETTE[13]


def test_overlay_functions_blend_outline_and_name():
    from ycbvideo.vis.overlay import annotation_overlay, overlay_silhouettes

    rgb = np.full((40, 60, 3), 100, dtype=np.uint8)
    masks = np.zeros((2, 40, 60), dtype=bool)
    masks[0, 20:30, 5:25] = True
    masks[1, 10:35, 30:50] = True
    out = overlay_silhouettes(rgb, masks, np.array([1, 21]), alpha=0.25)
    np.testing.assert_array_equal(out[25, 10], np.rint(0.75 * 100 + 0.25 * np.array(PALETTE[0])))
    np.testing.assert_array_equal(out[20, 40], np.rint(0.75 * 100 + 0.25 * np.array(PALETTE[20])))
    np.testing.assert_array_equal(out[5, 5], [100, 100, 100])
    edges = annotation_overlay(rgb, masks, np.array([1, 21]), "edges", names=False)
    np.testing.assert_array_equal(edges[20, 10], PALETTE[0])  # top edge of object 0
    np.testing.assert_array_equal(edges[25, 15], [100, 100, 100])  # its interior
    named = annotation_overlay(rgb, masks, np.array([1, 21]), "edges", names=True)
    assert np.any(named[:20] != edges[:20])  # the names go above the objects


def test_silhouette_overlays_of_the_real_frame(real_root, tmp_path, capsys):
    out = tmp_path / "out"
    main(["render", str(real_root / "data" / "0000"), "--out", str(out)])
    assert "wrote 2 overlays" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["000001-overlay.png", "000002-overlay.png"]
    img = read_png(out / "000001-overlay.png")
    rgb = read_png(real_root / "data" / "0000" / "000001-color.png")
    label = np.asarray(Image.open(real_root / "data" / "0000" / "000001-label.png"))
    assert img.shape == rgb.shape == (480, 640, 3)
    for cid in (8, 14, 21):  # 009_gelatin_box, 025_mug, 061_foam_brick
        inner = binary_erosion(label == cid, iterations=3)
        blended = np.rint(0.5 * rgb[inner] + 0.5 * np.array(class_color(cid)))
        ok = np.all(np.abs(img[inner].astype(int) - blended) <= 1, axis=1)
        assert inner.sum() > 1000 and ok.mean() > 0.9, cid  # the rest: name tags of objects in front
    tags = np.any([name_tag_zone(label == cid) for cid in (8, 14, 21)], axis=0)
    far = ~binary_dilation(label > 0, iterations=3) & ~tags  # away from the objects and their name tags
    assert np.all(img[far] == rgb[far])


def test_edge_overlays_follow_the_object_outlines(real_root, tmp_path):
    main(["render", str(real_root / "data" / "0000"), "--out", str(tmp_path), "--style", "edges", "--every", "2"])
    assert [p.name for p in tmp_path.iterdir()] == ["000001-overlay.png"]
    img = read_png(tmp_path / "000001-overlay.png")
    rgb = read_png(real_root / "data" / "0000" / "000001-color.png")
    label = np.asarray(Image.open(real_root / "data" / "0000" / "000001-label.png"))
    for cid in (8, 14, 21):
        region = label == cid
        outline = binary_dilation(region, iterations=3) & ~binary_erosion(region, iterations=3)
        drawn = np.all(img == np.array(class_color(cid)), axis=-1)
        assert drawn.sum() > 200, cid
        # drawn in this class's colour: on its outline, or in its name tag above the object (the rest: where
        # the rendered and the dataset's silhouettes differ by more than 3 px, at sharp corners)
        assert (drawn & ~(outline | name_tag_zone(region))).sum() <= 0.005 * drawn.sum(), cid
    tags = np.any([name_tag_zone(label == cid) for cid in (8, 14, 21)], axis=0)
    for cid in (8, 14, 21):  # inside each object (off its outline and the name tags) the image is untouched
        interior = binary_erosion(label == cid, iterations=4) & ~tags
        assert np.mean(np.all(img[interior] == rgb[interior], axis=1)) > 0.99, cid


def test_data_syn_folder(sample_root, tmp_path):
    root = tmp_path / "root"
    (root / "data_syn").mkdir(parents=True)
    for suffix in ("color.png", "depth.png", "label.png", "meta.mat"):
        shutil.copy(sample_root / "data_syn" / f"000000-{suffix}", root / "data_syn" / f"000000-{suffix}")
    names = ["052_extra_large_clamp", "007_tuna_fish_can", "003_cracker_box", "036_wood_block",
             "009_gelatin_box", "005_tomato_soup_can"]
    write_mesh_models(tmp_path / "boxes", {n: trimesh.creation.box((0.05, 0.05, 0.05)) for n in names})
    main(["render", str(root / "data_syn"), "--out", str(tmp_path / "out"), "--models", str(tmp_path / "boxes")])
    img = read_png(tmp_path / "out" / "000000-overlay.png")
    rgb = read_png(root / "data_syn" / "000000-color.png")
    changed = np.any(img != rgb, axis=-1)
    assert 500 < changed.sum() < 0.5 * changed.size


def test_errors_are_one_clear_line(real_root, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["render", str(real_root / "data")])
    assert e.value.code == 2 and "not a YCB-Video video folder" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["render", str(real_root / "data" / "0000"), "--models", str(tmp_path / "nowhere"), "--out", str(tmp_path)])
    assert e.value.code == 3 and "nowhere" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["render", str(real_root / "data" / "0000"), "--every", "0"])
    assert e.value.code == 2


def test_render_of_a_pack_equals_the_png_root(real_root, tmp_path, capsys):
    """``ycbv render`` takes a pack (``ycbv pack`` output) like the root it was packed from: the same pixels."""
    from ycbvideo.formats.packed.writer import PackConfig, pack_dataset

    pack_dataset(PackConfig(real_root, tmp_path / "pack", models="copy"), progress=False)
    main(["render", str(real_root / "data" / "0000"), "--out", str(tmp_path / "png")])
    main(["render", str(tmp_path / "pack"), "--out", str(tmp_path / "packed")])
    assert "wrote 2 overlays" in capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "packed").iterdir()) == ["000001-overlay.png", "000002-overlay.png"]
    for name in ("000001-overlay.png", "000002-overlay.png"):
        np.testing.assert_array_equal(read_png(tmp_path / "packed" / name), read_png(tmp_path / "png" / name))


def test_ground_truth_only_frames_are_skipped_and_counted(real_root, tmp_path, capsys):
    """A video with frames of ground truth only (a BOP split imported without images): the frames with colour
    are drawn, the others skipped and counted; a video of ground truth only is one clear error."""
    root = tmp_path / "root"
    shutil.copytree(real_root, root)
    video = root / "data" / "0000"
    for suffix in ("meta.mat", "box.txt"):  # frame 3: ground truth only
        shutil.copy(video / f"000001-{suffix}", video / f"000003-{suffix}")
    main(["render", str(video), "--out", str(tmp_path / "out")])
    said = capsys.readouterr().out
    assert "wrote 2 overlays" in said and "skipped 1 ground-truth-only frames without a colour image (first: 0000/000003)" in said
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["000001-overlay.png", "000002-overlay.png"]
    for frame in ("000001", "000002"):
        (video / f"{frame}-color.png").unlink()
    with pytest.raises(SystemExit) as e:
        main(["render", str(video), "--out", str(tmp_path / "none")])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("ycbv: error")]
    assert e.value.code == 2 and len(errors) == 1 and "none of its 3 frames has a colour image" in errors[0]
