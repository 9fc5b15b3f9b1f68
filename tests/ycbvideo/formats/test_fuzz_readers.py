"""Fuzz the file readers: a few hundred mutated files (truncated, bytes flipped, bytes inserted, values of
the wrong type) made from the real sample frame (where ../shared/data is present) and from small files
written here. Every reader must either read the file or raise one of ycbvideo.errors' documented errors
(YcbvError subclasses, which the CLI prints as one line): never another exception, never a hang."""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from annotate.correspondences import read_init_json
from annotate.video import png_header
from ycbvideo.errors import YcbvError
from ycbvideo.eval.predictions import read_predictions
from ycbvideo.formats.camera_files import load_camera
from ycbvideo.formats.native import read_color, read_depth, read_label, read_meta
from tests.conftest import SHARED_DATA

SAMPLE = SHARED_DATA / "ycbv_sample" / "data" / "0000" / "000001"
CASES_PER_KIND = 24  # 15 kinds (+4 from the sample) x 24 = 456 cases


def _write_bases(d: Path) -> dict[str, tuple[Path, Callable[[Path], Any]]]:
    """Small valid files of every kind, each with its reader."""
    import scipy.io

    from ycbvideo.formats.native import write_color, write_depth, write_label

    rng = np.random.default_rng(0)
    write_color(d / "c-color.png", rng.integers(0, 255, (12, 16, 3), dtype=np.uint8))
    write_depth(d / "c-depth.png", rng.uniform(0.5, 1.5, (12, 16)).astype(np.float32))
    label = np.zeros((12, 16), np.uint8)
    label[3:6, 4:9] = 5
    write_label(d / "c-label.png", label)
    scipy.io.savemat(d / "c-meta.mat", META_FIELDS, do_compression=True)
    (d / "init.json").write_text(json.dumps({"format": "ycbv-init", "version": 1, "frame": "000001", "objects": [
        {"name": "025_mug", "T_cam_from_obj": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.7], [0, 0, 0, 1]]},
        {"name": "025_mug", "instance": 1, "quaternion_wxyz": [1, 0, 0, 0], "translation_m": [0.1, 0, 0.8]},
        {"name": "061_foam_brick", "correspondences": {"model_points_m": [[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]],
                                                       "frame_points_m": [[0, 0, 1], [0.05, 0, 1], [0, 0.05, 1]]}}]}))
    (d / "cam.json").write_text(json.dumps({"fx": 500.0, "fy": 500.0, "cx": 320, "cy": 240, "width": 640,
                                            "height": 480, "factor_depth": 1000, "distortion_coefficients": [0, 0, 0, 0]}))
    (d / "cam_k.json").write_text(json.dumps({"K": [[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]], "width": 640,
                                              "height": 480, "depth_scale": 1.0}))
    (d / "cam.yaml").write_text("image_width: 640\nimage_height: 480\ncamera_name: cam\ncamera_matrix:\n  rows: 3\n"
                                "  cols: 3\n  data: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0]\n"
                                "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.0, 0.0, 0.0, 0.0, 0.0]\n")
    (d / "p.jsonl").write_text(
        json.dumps({"key": "0048/000001", "objects": [{"class": "025_mug", "score": 0.9, "pose": [1, 0, 0, 0, 0, 0, 0.8],
                                                       "box": [1, 2, 30, 40]},
                                                      {"class": 14, "pose": [1, 0, 0, 0, 0.1, 0, 0.8]}]}) + "\n"
        + json.dumps({"key": "0048/000002", "objects": []}) + "\n")
    (d / "p.csv").write_text("key,class,score,qw,qx,qy,qz,tx,ty,tz,x1,y1,x2,y2\n"
                             "0048/000001,025_mug,0.9,1,0,0,0,0,0,0.8,1,2,30,40\n"
                             "0048/000001,025_mug,0.8,1,0,0,0,0.1,0,0.8,,,,\n")
    (d / "bop.csv").write_text("scene_id,im_id,obj_id,score,R,t,time\n"
                               "48,1,14,0.9,1 0 0 0 1 0 0 0 1,0 0 800,0.1\n"
                               "48,1,14,0.8,1 0 0 0 1 0 0 0 1,100 0 800,0.1\n")
    return {
        "color": (d / "c-color.png", read_color),
        "png_header": (d / "c-color.png", png_header),
        "depth": (d / "c-depth.png", read_depth),
        "label": (d / "c-label.png", read_label),
        "meta": (d / "c-meta.mat", read_meta),
        "meta_no_vertmap": (d / "c-meta.mat", lambda p: read_meta(p, vertmap=False)),
        "init": (d / "init.json", read_init_json),
        "camera_json": (d / "cam.json", load_camera),
        "camera_K": (d / "cam_k.json", load_camera),
        "camera_yaml": (d / "cam.yaml", load_camera),
        "jsonl": (d / "p.jsonl", read_predictions),
        "csv": (d / "p.csv", read_predictions),
        "bop_csv": (d / "bop.csv", read_predictions),
        "init_as_camera": (d / "init.json", load_camera),
    }


def _sample_bases() -> dict[str, tuple[Path, Callable[[Path], Any]]]:
    if not SAMPLE.parent.is_dir():
        return {}
    f = lambda s: SAMPLE.with_name(f"{SAMPLE.name}-{s}")  # noqa: E731
    return {"sample_color": (f("color.png"), read_color), "sample_depth": (f("depth.png"), read_depth),
            "sample_label": (f("label.png"), read_label),
            "sample_meta": (f("meta.mat"), lambda p: read_meta(p, vertmap=False))}


META_FIELDS = {"poses": np.hstack([np.eye(3), [[0.0], [0.1], [0.8]]]), "cls_indexes": np.array([[5]], np.uint8),
               "center": np.array([[8.0, 6.0]]), "factor_depth": np.array([[10000]], np.uint16),
               "intrinsic_matrix": np.array([[20.0, 0, 8], [0, 20.0, 6], [0, 0, 1]]),
               "rotation_translation_matrix": np.hstack([np.eye(3), np.zeros((3, 1))]),
               "vertmap": np.zeros((12, 16, 3), np.float32)}
WRONG_MAT_VALUES = [np.zeros((0, 0)), "text", np.array([[np.nan]]), np.zeros((2, 2)), np.array([1, "a"], dtype=object),
                    np.array([[-1]]), np.ones((3, 4, 5)), np.array([[1e300]]), np.array([[2.5]]), {"a": 1}]


def _meta_with_a_wrong_field(case: int, path: Path) -> None:
    """A meta.mat whose one field (chosen by ``case``) holds a value of a wrong type or shape."""
    import scipy.io

    rng = random.Random(f"meta_fields:{case}")
    fields = dict(META_FIELDS)
    fields[rng.choice(sorted(fields))] = rng.choice(WRONG_MAT_VALUES)
    scipy.io.savemat(path, fields, do_compression=True)


KINDS = ["meta_fields", "color", "png_header", "depth", "label", "meta", "meta_no_vertmap", "init", "camera_json", "camera_K",
         "camera_yaml", "jsonl", "csv", "bop_csv", "init_as_camera", "sample_color", "sample_depth", "sample_label",
         "sample_meta"]
WRONG_VALUES = [None, "x", "", -1, 0, 1e308, -1e308, [], {}, True, [1, 2], [[1, 2], [3]], "nan", {"data": "x"}, 2**70]


def _mutate_json(data: Any, rng: random.Random) -> Any:
    """``data`` with one randomly chosen value (at any depth) replaced by a value of a wrong type."""
    nodes: list[tuple[Any, Any]] = []

    def walk(x: Any) -> None:
        items = x.items() if isinstance(x, dict) else enumerate(x) if isinstance(x, list) else ()
        for k, v in items:
            nodes.append((x, k))
            walk(v)

    walk(data)
    if not nodes:
        return rng.choice(WRONG_VALUES)
    parent, k = rng.choice(nodes)
    parent[k] = rng.choice(WRONG_VALUES)
    return data


def _mutate_text_cells(text: str, rng: random.Random) -> str:
    """CSV / YAML text with one comma- or space-separated token replaced by a wrong one."""
    tokens = text.replace(",", " , ").split(" ")
    i = rng.randrange(len(tokens))
    tokens[i] = rng.choice(["nan", "", "1e999", "abc", "-1", "0048/000001", "\u00e9", "[", "{", ":", "0 0", "1,2"])
    return " ".join(tokens).replace(" , ", ",")


def mutated(data: bytes, case: int, kind: str) -> bytes:
    """Mutation ``case`` of a file's bytes (seeded by kind and case)."""
    rng = random.Random(f"{kind}:{case}")
    how = case % 4
    if how == 0:  # truncation
        return data[: rng.randrange(0, max(len(data), 1))]
    if how == 1:  # byte flips
        out = bytearray(data)
        for _ in range(rng.randint(1, 8)):
            if out:
                out[rng.randrange(len(out))] ^= rng.randint(1, 255)
        return bytes(out)
    if how == 2:  # inserted bytes
        at = rng.randrange(len(data) + 1)
        return data[:at] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 16))) + data[at:]
    try:  # wrong types / wrong values in a text file
        text = data.decode("utf-8")
    except UnicodeDecodeError:  # binary: flip the bytes of a header-sized prefix instead
        out = bytearray(data)
        for _ in range(4):
            out[rng.randrange(min(len(out), 64))] ^= rng.randint(1, 255)
        return bytes(out)
    if kind in ("jsonl",):
        lines = text.splitlines()
        i = rng.randrange(len(lines))
        lines[i] = json.dumps(_mutate_json(json.loads(lines[i]), rng))
        return ("\n".join(lines) + "\n").encode()
    if text.lstrip().startswith("{"):
        return json.dumps(_mutate_json(json.loads(text), rng)).encode()
    return _mutate_text_cells(text, rng).encode()


@pytest.fixture(scope="module")
def bases(tmp_path_factory) -> dict[str, tuple[Path, Callable[[Path], Any]]]:
    return {**_write_bases(tmp_path_factory.mktemp("fuzz_bases")), **_sample_bases()}


def test_the_unmutated_files_read(bases):
    """The fuzzing starts from files the readers accept (else every case would be an error trivially)."""
    for kind, (path, reader) in bases.items():
        if kind == "init_as_camera":
            with pytest.raises(YcbvError, match="not a camera file"):
                reader(path)
            continue
        reader(path)


@pytest.mark.timeout(20)
@pytest.mark.parametrize("case", range(CASES_PER_KIND))
@pytest.mark.parametrize("kind", KINDS)
def test_mutated_file_reads_or_fails_with_a_documented_error(bases, tmp_path, kind, case):
    if kind == "meta_fields":
        target, reader = tmp_path / "c-meta.mat", read_meta
        _meta_with_a_wrong_field(case, target)
    elif kind not in bases:
        pytest.skip("the real sample (../shared/data/ycbv_sample) is absent")
    else:
        path, reader = bases[kind]
        target = tmp_path / path.name  # same name and suffix: the readers choose the format by it
        target.write_bytes(mutated(path.read_bytes(), case, kind))
    try:
        reader(target)
    except YcbvError as e:
        line = str(e)
        assert line and "\n" not in line, f"{kind} case {case}: not one line: {line!r}"
        assert str(target) in line or target.name in line, f"{kind} case {case}: the error does not name the file: {line}"
    except Exception as e:  # noqa: BLE001 - the point of the test
        pytest.fail(f"{kind} case {case}: {type(e).__name__} escaped the reader: {e}")


def _mat_variable_ends(data: bytes) -> list[int]:
    """Byte offsets where the variables of a (little-endian, compressed) MAT v5 file end."""
    import struct

    ends, pos = [], 128
    while pos + 8 <= len(data):
        _, nbytes = struct.unpack("<II", data[pos:pos + 8])
        pos += 8 + nbytes
        ends.append(pos)
    return ends


@pytest.mark.parametrize("vertmap", [True, False])
def test_a_meta_mat_cut_anywhere_inside_a_variable_is_an_error(bases, tmp_path, vertmap):
    """Truncation inside any variable (the vertmap included, which read_meta(vertmap=False) skips) is a
    BadInputError naming the file, never a meta read without the lost fields (issue 24)."""
    kinds = [k for k in ("meta", "sample_meta") if k in bases]
    for kind in kinds:
        data = bases[kind][0].read_bytes()
        ends = _mat_variable_ends(data)
        assert ends[-1] == len(data)
        rng = random.Random(kind)
        cuts = sorted({len(data) // 2, len(data) - 1, *(rng.randrange(129, len(data)) for _ in range(12))} - set(ends))
        for cut in cuts:
            target = tmp_path / f"{cut}-meta.mat"
            target.write_bytes(data[:cut])
            with pytest.raises(YcbvError) as e:
                read_meta(target, vertmap=vertmap)
            assert str(target) in str(e.value) and "\n" not in str(e.value), (kind, cut, str(e.value))


@pytest.mark.parametrize("field, index", [("poses", (2, 3)), ("poses", (0, 0)), ("center", (0, 1)),
                                          ("intrinsic_matrix", (0, 2)), ("rotation_translation_matrix", (1, 3)),
                                          ("factor_depth", (0, 0))])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_meta_values_are_refused_naming_file_and_field(tmp_path, field, index, value):
    import scipy.io

    fields = {k: np.array(v, dtype=np.float64) if k != "cls_indexes" else v for k, v in META_FIELDS.items()}
    fields[field][index] = value
    path = tmp_path / "x-meta.mat"
    scipy.io.savemat(path, fields, do_compression=True)
    for vertmap in (True, False):
        with pytest.raises(YcbvError) as e:
            read_meta(path, vertmap=vertmap)
        assert f"{path}: {field}" in str(e.value), str(e.value)


@pytest.mark.parametrize("K", [[[0.0] * 3] * 3, [[500.0, 0, np.nan], [0, 500, 240], [0, 0, 1]],
                               [[-500.0, 0, 320], [0, 500, 240], [0, 0, 1]]])
def test_camera_files_with_a_zero_or_non_finite_K_are_refused(tmp_path, K):
    path = tmp_path / "camera_info.yaml"
    flat = ", ".join("nan" if np.isnan(v) else str(v) for row in K for v in row)
    path.write_text(f"image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{flat}]\n")
    with pytest.raises(YcbvError) as e:
        load_camera(path)
    assert str(path) in str(e.value) and "camera_matrix" in str(e.value)
    if not np.any(K):
        assert "all zeros" in str(e.value)
