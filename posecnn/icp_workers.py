"""ICP refinements of many objects at once, in worker processes (``ycbv predict --refine icp``).

Each spawned worker builds the objects' ray-casting scenes once (the pool's initializer) and refines the
jobs it is sent with :func:`posecnn.icp.refine_pose`. A job carries its own random seed for the perturbed
starts, so every result is the one the same job gives refined in this process, whichever worker takes it
and in whatever order. Workers die with their parent (:mod:`ycbvideo.workers`).
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import numpy as np

from ycbvideo.errors import ResourceError
from ycbvideo.workers import Tether, tether_for, tie_to_parent

from .icp import ICPConfig, ICPResult, MeshRaycaster, refine_pose

#: a mesh as arrays: (V, 3) float vertices (metres, model frame) and (F, 3) int faces
Mesh = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class RefineJob:
    """One object to refine: its class (whose mesh it is matched to), the frame's depth (h, w) metres and
    the object's mask (h, w) bool inside a crop of the frame whose top-left pixel is ``origin`` (u0, v0)
    (so that a job sent to a worker carries the object's region only), K 3x3, the 4x4 initial pose
    T_cam_from_obj and the seed of its starts' generator."""

    class_id: int
    depth: np.ndarray
    mask: np.ndarray
    K: np.ndarray
    T_init: np.ndarray
    seed: int
    origin: tuple[int, int] = (0, 0)


def refine_job(job: RefineJob, raycasters: dict[int, MeshRaycaster], config: ICPConfig) -> ICPResult:
    """``refine_pose`` of one job with its class's raycaster."""
    return refine_pose(job.depth, job.mask, job.K, raycasters[job.class_id], job.T_init, config,
                       rng=np.random.default_rng(job.seed), origin=job.origin)


# Per-process state of a pool worker, set by _init_worker in each spawned worker process (never in the
# main process): {"raycasters": class id -> MeshRaycaster, "config": ICPConfig}.
_WORKER: dict = {}


def _init_worker(meshes: dict[int, Mesh], config: ICPConfig, tether: Tether) -> None:
    tie_to_parent(tether)
    _WORKER["raycasters"] = {c: MeshRaycaster(v, f) for c, (v, f) in meshes.items()}
    _WORKER["config"] = config


def _refine_in_worker(job: RefineJob) -> ICPResult:
    return refine_job(job, _WORKER["raycasters"], _WORKER["config"])


def _ready() -> bool:
    return True


class ICPWorkers:
    """A pool of ``workers`` processes refining :class:`RefineJob` lists; use as a context manager.

    The processes start at once (each imports the ICP code and builds every mesh's scene, a few seconds),
    so that this overlaps whatever the caller does before its first :meth:`refine`.
    """

    def __init__(self, meshes: dict[int, Mesh], config: ICPConfig, workers: int) -> None:
        self.workers = max(int(workers), 1)
        self.classes = frozenset(meshes)
        self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                                         initargs=(meshes, config, tether_for(None)))
        for _ in range(self.workers):  # the processes start now, not at the first refine
            self._pool.submit(_ready)

    def refine(self, jobs: list[RefineJob]) -> list[ICPResult]:
        """The jobs' results, in the jobs' order. ResourceError where a worker died (killed, out of memory)."""
        try:
            return list(self._pool.map(_refine_in_worker, jobs))
        except BrokenProcessPool:
            raise ResourceError("an ICP worker died (killed, or out of memory); rerun the prediction") from None

    def close(self) -> None:
        self._pool.shutdown(cancel_futures=True)

    def __enter__(self) -> "ICPWorkers":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
