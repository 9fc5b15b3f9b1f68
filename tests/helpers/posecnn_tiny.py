"""The posecnn tests' tiny data: small roots written with write_frame (YCB-Video classes or a set of six
objects of our own), and a tiny network configuration. A module of its own (not conftest) so that test
modules import it by a name no other test folder shares."""

TINY_K = [[60.0, 0.0, 31.5], [0.0, 60.0, 23.5], [0.0, 0.0, 1.0]]
TINY_CLASSES = ("005_tomato_soup_can", "010_potted_meat_can")
#: A set of six objects that are not YCB-Video classes, ids with gaps (1, 2, 3, 5, 7, 9: 10 class outputs);
#: ``ring`` and ``tube`` are ADD-S objects.
OWN_IDS = {"ring": 1, "plate_b": 2, "tube": 3, "wedge": 5, "peg": 7, "bolt": 9}
OWN_SYMMETRIC = ("ring", "tube")
#: what each frame of the own-set root shows: two instances of "wedge" and one "tube", one 32 px column each
OWN_SLOTS = ("wedge", "tube", "wedge")


def own_objects():
    """The ObjectSet of OWN_IDS."""
    from ycbvideo.models.objects import ObjectInfo, ObjectSet

    return ObjectSet([ObjectInfo(i, n, symmetric=n in OWN_SYMMETRIC) for n, i in OWN_IDS.items()], source="own")


def write_tiny_root(root, n_frames: int = 8, slots=TINY_CLASSES, objects=None):
    """A YCB-Video root of n 48 x (32 x len(slots)) data_syn frames: the objects ``slots`` names (a name
    twice: two instances) drawn as coloured planar rectangles, one per 32 px column in random order, with
    exact depth, vertmap, instance mask and poses; models with random points. ``objects``: the set
    (written as models/objects.json) whose ids the frames use; None: the YCB-Video set (no file)."""
    import numpy as np

    from ycbvideo.formats.frame import Frame, ObjectAnnotation
    from ycbvideo.formats.native import write_frame
    from ycbvideo.geometry import axis_angle_to_matrix, backproject, inverse, make_pose
    from ycbvideo.models.classes import class_id
    from ycbvideo.models.model_set import write_points_xyz

    H, W = 48, 32 * len(slots)
    K = np.array(TINY_K)
    K[0, 2] = (W - 1) / 2
    palette = [(200, 40, 40), (40, 60, 210), (40, 190, 60), (220, 200, 30)]
    names = list(dict.fromkeys(slots))
    colours = {n: palette[k % len(palette)] for k, n in enumerate(names)}
    ids = {n: (class_id(n) if objects is None else objects.id_of(n)) for n in names}
    for i in range(n_frames):
        rng = np.random.default_rng(i)
        rgb = rng.integers(90, 140, (H, W, 3)).astype(np.uint8)
        label = np.zeros((H, W), np.uint8)
        instance = np.zeros((H, W), np.uint8)
        depth = np.zeros((H, W), np.float32)
        vertmap = np.zeros((H, W, 3), np.float32)
        objs = []
        order = list(slots) if rng.random() < 0.5 else list(slots[::-1])
        for col, name in enumerate(order):
            w, h = rng.integers(12, 20), rng.integers(12, 22)
            u0 = int(rng.integers(2, 30 - w)) + 32 * col
            v0 = int(rng.integers(2, H - 2 - h))
            z = float(rng.uniform(0.8, 1.2))
            centre = backproject(K, np.array([[u0 + w / 2, v0 + h / 2]]), np.array([z]))[0]
            T = make_pose(axis_angle_to_matrix(rng.normal(size=3)), centre)
            vv, uu = np.mgrid[v0:v0 + h, u0:u0 + w]
            pts = backproject(K, np.stack([uu.ravel(), vv.ravel()], 1).astype(float), np.full(uu.size, z))
            Ti = inverse(T)
            vertmap[vv, uu] = (pts @ Ti[:3, :3].T + Ti[:3, 3]).reshape(h, w, 3)
            depth[vv, uu] = z
            label[vv, uu] = ids[name]
            instance[vv, uu] = col + 1
            rgb[vv, uu] = np.clip(np.array(colours[name]) + rng.integers(-20, 20, (h, w, 3)), 0, 255)
            objs.append(ObjectAnnotation(name, T, class_id=ids[name]))
        write_frame(root / "data_syn" / f"{i:06d}", Frame(rgb=rgb, depth=depth, label=label, K=K, objects=objs,
                                                         vertmap=vertmap, key=f"data_syn/{i:06d}",
                                                         instance_label=instance if objects is not None else None))
    for k, name in enumerate(names if objects is None else objects.names):
        (root / "models" / name).mkdir(parents=True, exist_ok=True)
        pts = np.random.default_rng(100 + k).uniform(-0.02, 0.02, (200, 3)) * np.array([1.0, 1.5, 0.7])
        write_points_xyz(root / "models" / name / "points.xyz", pts)
    if objects is not None:
        objects.save(root / "models" / "objects.json")
    return root


TINY_NET = dict(input_width=64, input_height=48, width_multiplier=1 / 16, semantic_channels=4,
                center_channels=6, fc_width=16)


def tiny_root_fixture(tmp_path_factory):
    """A tiny root of YCB-Video classes (session-wide as a fixture: ``pytest.fixture(scope=...)(this)``)."""
    return write_tiny_root(tmp_path_factory.mktemp("tiny_ycbv"))


def own_root_fixture(tmp_path_factory):
    """A tiny root of the six-object OWN set (ids with gaps): two "wedge" instances and a "tube" a frame."""
    return write_tiny_root(tmp_path_factory.mktemp("tiny_own"), 8, OWN_SLOTS, own_objects())
