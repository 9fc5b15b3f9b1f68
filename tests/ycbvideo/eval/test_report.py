"""The report's errors.csv, written out by hand for a tiny evaluation."""

import numpy as np

from ycbvideo.eval.evaluate import GroundTruth, errors_csv
from ycbvideo.eval.metrics import InstanceErrors
from ycbvideo.models.classes import default_objects


def test_errors_csv_rows_are_every_instance_in_order_with_six_digits():
    """One row per instance in the ground truth's order (key, index in its frame, class name), each error to
    6 significant digits, inf for a miss, an error with columns (VSD's taus) one cell per column."""
    gt = GroundTruth(np.array(["0048/000001", "0048/000001", "0049/000007"]), np.array([0, 1, 0]), np.array([14, 2, 14]),
                     np.tile(np.eye(4), (3, 1, 1)))
    vsd = np.full((3, 10), 0.5)
    vsd[1] = np.inf
    vsd[2, 9] = 1 / 3
    errors = InstanceErrors(gt.class_ids, {"add": np.array([0.0123456789, np.inf, 2.0]), "adds": np.array([1e-7, np.inf, 0.25]),
                                           "add_or_adds": np.array([1e-7, np.inf, 2.0]), "rotation_deg": np.array([179.99999, np.inf, 0.0]),
                                           "translation_m": np.array([123456789.0, np.inf, 0.1]), "vsd": vsd})
    lines = errors_csv(gt, errors, default_objects()).splitlines()
    taus = ",".join(f"vsd_tau{t:.2f}" for t in np.arange(0.05, 0.51, 0.05))
    assert lines == [f"key,object_index,class,add_m,adds_m,add_or_adds_m,rotation_deg,translation_m,{taus}",
                     "0048/000001,0,025_mug,0.0123457,1e-07,1e-07,180,1.23457e+08," + ",".join(["0.5"] * 10),
                     "0048/000001,1,003_cracker_box,inf,inf,inf,inf,inf," + ",".join(["inf"] * 10),
                     "0049/000007,0,025_mug,2,0.25,2,0,0.1," + ",".join(["0.5"] * 9 + ["0.333333"])]
