"""``ycbv synth``: N synthetic frames in the YCB-Video data_syn layout, in parallel, resumable.

Output root (a YCB-Video root): ``data_syn/NNNNNN-{color,depth,label}.png``, ``-box.txt``, ``-meta.mat``;
``models/`` (the procedural proxies where no models were given); ``synth_config.json`` (the resolved
config, the base seed, the versions); ``seeds.csv`` (index, seed of every frame).

Each frame's seed is ``frame_seed(seed, index)``, so ``--only INDEX`` regenerates exactly that frame.
A frame is complete once its meta.mat exists (written last, each file through a temporary name), so a
run killed at any moment loses at most the frames in flight, and a rerun makes only the missing ones
(the killed run's temporary files are removed first). The root's ``.ycbv-inputs.json`` records what the
frames were made from (:func:`input_digests`): a rerun whose config, models, backgrounds or distractors
differ is refused, or with ``force`` makes the set again. One run per root at a time (``.ycbv.lock``).
"""

from __future__ import annotations

import errno
import json
import multiprocessing as mp
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from ycbvideo.atomic import write_text_atomic
from ycbvideo.errors import BadInputError, ResourceError, YcbvError, format_bytes
from ycbvideo.formats.root import attach_object_set
from ycbvideo.models.model_set import ModelSet
from ycbvideo.provenance import to_jsonable, write_provenance
from ycbvideo.workers import Tether, tether_for, tie_to_parent

from .compose import FrameConfig, SceneRenderer, distractor_models, frame_seed, warm_caches

# Measured bytes per pixel of the written files (640 x 480 frames of this synthesiser; see
# benchmarks/RESULTS.md "synth"), with a margin applied in estimate_bytes.
BYTES_PER_PIXEL = {"color": 2.0, "depth": 0.5, "label": 0.03, "vertmap": 3.0}
META_BYTES = 4096


@dataclass
class SynthConfig:
    """A synthetic set.

    Attributes:
        n: number of frames (indices 0..n-1).
        out: the output root.
        models: models folder; None makes the procedural proxies in ``out/models``.
        seed: base seed; frame i uses frame_seed(seed, i).
        workers: parallel worker processes, each with its own renderer.
        frame: what each frame looks like.
    """

    n: int
    out: str
    frame: FrameConfig
    models: str | None = None
    seed: int = 0
    workers: int = 2


def cache_dir(out: str | Path) -> Path:
    """Where a set's collision grids and stable poses are cached (shared by its workers)."""
    return Path(out) / ".cache"


def syn_dir(out: str | Path) -> Path:
    return Path(out) / "data_syn"


def frame_prefix(out: str | Path, index: int) -> Path:
    return syn_dir(out) / f"{index:06d}"


def done_indices(out: str | Path) -> set[int]:
    """Indices of the complete frames (meta.mat present)."""
    d = syn_dir(out)
    if not d.is_dir():
        return set()
    return {int(p.name[:6]) for p in d.glob("[0-9][0-9][0-9][0-9][0-9][0-9]-meta.mat")}


def estimate_bytes(cfg: SynthConfig, n_frames: int) -> int:
    """Disk the frames will need (bytes), with a 25% margin."""
    px = cfg.frame.camera.width * cfg.frame.camera.height
    per_px = sum(v for k, v in BYTES_PER_PIXEL.items() if k != "vertmap" or cfg.frame.vertmap)
    return int(1.25 * n_frames * (per_px * px + META_BYTES))


def check_disk(cfg: SynthConfig, n_frames: int) -> None:
    """ResourceError where the remaining frames will not fit on the output's disk."""
    need = estimate_bytes(cfg, n_frames)
    probe = Path(cfg.out)
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if need > free:
        raise ResourceError(
            f"{cfg.out}: {n_frames} frames need about {format_bytes(need)}, but only {format_bytes(free)} are free"
            + (" (--vertmap adds about 0.9 MB a frame)" if cfg.frame.vertmap else ""))


def _config_record(cfg: SynthConfig) -> dict:
    """The parts of the config that define the frames (n and workers may change between runs)."""
    return _frames_record(to_jsonable(cfg))


def _frames_record(rec: dict) -> dict:
    """A config record (synth_config.json's "config") without what does not change the frames: n, workers,
    out, and with pbr shading the phong-only options (so a new phong default leaves pbr sets valid)."""
    rec = {k: v for k, v in rec.items() if k not in ("n", "workers", "out")}
    frame = rec.get("frame")
    if isinstance(frame, dict) and frame.get("shading") != "phong":
        rec["frame"] = {k: v for k, v in frame.items() if k not in FrameConfig.PHONG_ONLY}
    return rec


def _stored_record(out: Path) -> dict | None:
    """The frames record of OUT/synth_config.json, None where there is none."""
    prov = out / "synth_config.json"
    if not prov.is_file():
        return None
    try:
        return _frames_record(json.loads(prov.read_text())["config"])
    except (json.JSONDecodeError, KeyError, TypeError):
        raise BadInputError(prov, "unreadable synth_config.json; use a new output folder") from None


def prepare_output(cfg: SynthConfig) -> Path:
    """Create the root, the models (proxies where none given), classes.txt and the provenance; refuse a
    root made with a different config."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    old = _stored_record(out)
    if old is not None and old != _config_record(cfg):
        raise BadInputError(out, "was made with a different synth config; resume with the same options, rerun with "
                                 "--force to redo every frame, or use a new folder")
    if cfg.models is None:
        from ycbvideo.models.proxies import ensure_proxies

        models_dir = ensure_proxies(out / "models")
    else:
        models_dir = Path(cfg.models)
    targets = ModelSet.load(models_dir)  # clear error for a missing or unreadable models folder now
    distractor_models(cfg.frame.distractor_models, targets)  # and for distractors that are targets
    objects = targets.objects
    attach_object_set(out, models_dir, objects)  # classes.txt and models/ of the set; refuses another set's root
    write_provenance(out / "synth_config.json", cfg, seed=cfg.seed, seed_rule="frame_seed(seed, index) = SeedSequence([seed, index]).generate_state(1)[0]",
                     object_set=objects.to_json())
    return models_dir


def _write_seeds(cfg: SynthConfig) -> None:
    lines = ["index,seed\n"] + [f"{i},{frame_seed(cfg.seed, i)}\n" for i in range(cfg.n)]
    write_text_atomic(Path(cfg.out) / "seeds.csv", "".join(lines))


def make_one(renderer: SceneRenderer, cfg: SynthConfig, index: int) -> None:
    """Synthesize and write frame ``index``."""
    write_one(cfg, index, renderer.make_frame(frame_seed(cfg.seed, index)))


def write_one(cfg: SynthConfig, index: int, frame) -> int:
    """Write frame ``index`` (meta.mat last); a full disk becomes a ResourceError. Returns ``index``."""
    from ycbvideo.formats.native import write_frame

    try:
        write_frame(frame_prefix(cfg.out, index), frame)
    except OSError as e:
        if e.errno == errno.ENOSPC:
            raise ResourceError(f"{cfg.out}: disk full while writing frame {index}") from None
        raise
    return index


# Per-process state of a pool worker, set by _init_worker in each spawned worker process (never in the
# main process): {"cfg": SynthConfig, "renderer": SceneRenderer} or {"cfg": ..., "error": the exception}.
_WORKER: dict = {}


def one_thread_each() -> None:
    """The libraries' threads of a worker where every core has one (call before the renderer opens): one
    llvmpipe raster thread (10-20% less CPU per frame than one per core each, measured on 2 cores; a GPU
    driver ignores the variable) and one open3d (TBB) thread for the exact collision checks (scene sampling
    12.4 against 17.0 ms of CPU a scene, the same wall time and the same scenes: a second thread mostly
    waited)."""
    import open3d as o3d

    os.environ.setdefault("LP_NUM_THREADS", "1")
    if hasattr(o3d.utility, "set_max_threads"):  # open3d >= 0.20
        o3d.utility.set_max_threads(1)


def _init_worker(models_dir: str, cfg: SynthConfig, tether: Tether) -> None:
    """Pool initializer: tie this worker to the parent (it dies with it, holding OUT's lock until then:
    ycbvideo.workers), then open its renderer once. A failure is kept and raised by the worker's first
    frame, so that it reaches the caller as itself (an initializer's exception only breaks the pool)."""
    tie_to_parent(tether)
    _WORKER["cfg"] = cfg
    if cfg.workers >= (os.cpu_count() or 1):
        one_thread_each()
    try:
        renderer = SceneRenderer(ModelSet.load(models_dir), cfg.frame, cache_dir=str(cache_dir(cfg.out)))
        _WORKER["renderer"] = renderer
        renderer.warm_up()  # 0.1 s with Mesa's shader cache on disk, 1-2 s without
    except Exception as e:
        _WORKER["error"] = e


def make_and_write(renderer: SceneRenderer, cfg: SynthConfig, indices: list[int]) -> list[int]:
    """Make frames ``indices`` in turn, each written by a writer thread while the next one is made (PNG
    encoding and file writes release the GIL, so the writing hides behind the sampling and rendering);
    returns ``indices`` once every frame is written. At most one frame waits to be written: a frame's
    write finishes before the one after it is handed over. An error (making or writing a frame) is raised
    with the frame's index as its ``frame_index`` attribute, after the write in progress has finished."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1, thread_name_prefix="synth-writer") as writer:
        pending = None  # (index, future) of the frame being written
        try:
            for index in indices:
                try:
                    frame = renderer.make_frame(frame_seed(cfg.seed, index))
                except Exception as e:
                    e.frame_index = index
                    raise
                if pending is not None:
                    _written(*pending)
                pending = index, writer.submit(write_one, cfg, index, frame)
            if pending is not None:
                _written(*pending)
                pending = None
        finally:
            if pending is not None:  # an error above: let the frame in writing finish (or fail) quietly
                pending[1].exception()
    return list(indices)


def _written(index: int, future) -> None:
    """Wait for frame ``index``'s write (``future``); its error carries ``frame_index``."""
    try:
        future.result()
    except Exception as e:
        e.frame_index = index
        raise


def _span(chunk: list[int]) -> str:
    """' 7' for one frame, 's 4-7' for a run of them (what a message names)."""
    return f" {chunk[0]}" if len(chunk) == 1 else f"s {chunk[0]}-{chunk[-1]}"


def _make_in_worker(indices: list[int]) -> list[int]:
    """Pool task: make and write frames ``indices`` with this worker's renderer (make_and_write)."""
    if "error" in _WORKER:
        _WORKER["error"].frame_index = indices[0]
        raise _WORKER["error"]
    return make_and_write(_WORKER["renderer"], _WORKER["cfg"], indices)


def _chunks(todo: list[int], workers: int, most: int = 4) -> list[list[int]]:
    """``todo`` in runs of consecutive tasks for the pool: up to ``most`` frames each (the writer thread
    overlaps all but a run's last write), fewer where the frames would not keep every worker busy."""
    size = max(1, min(most, len(todo) // (2 * workers)))
    return [todo[a: a + size] for a in range(0, len(todo), size)]


def _in_frame(e: BaseException, out: str, index: int) -> BaseException:
    """A worker's error, of the same class (so the same exit code), its message naming the output and the
    frame; errors that are not ycbv's (bugs) are returned as they are, with their remote traceback."""
    where = f"{out} (frame {index})"
    if isinstance(e, BadInputError):
        err = type(e).__new__(type(e))
        BadInputError.__init__(err, e.where, f"{e.problem} [{where}]")
        return err
    if isinstance(e, YcbvError):
        return type(e)(f"{where}: {e}")
    return e


def _run_pool(cfg: SynthConfig, todo: list[int], models_dir: Path, progress: bool) -> list[int]:
    """Make frames ``todo`` in ``cfg.workers`` spawned processes, each with one renderer (opened by the
    pool's initializer) and a writer thread per task (runs of up to 4 frames: ``_chunks``); at most two
    runs per worker are queued at a time. The first failure stops the
    run and is raised here as its own class; a worker that dies (killed, out of memory) is a ResourceError."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from ycbvideo.progress import progress_bar

    n_workers = min(cfg.workers, len(todo))
    queue = list(reversed(_chunks(todo, n_workers)))
    made: list[int] = []
    ctx = mp.get_context("spawn")  # never fork a process that may hold an EGL context
    with progress_bar(total=len(todo), desc="synth", unit="frame", disable=not progress, smoothing=0.05) as bar, \
            ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_init_worker,
                                initargs=(str(models_dir), cfg, tether_for(cfg.out))) as pool:
        in_flight = {}
        try:
            while queue or in_flight:
                while queue and len(in_flight) < 2 * n_workers:
                    chunk = queue.pop()
                    in_flight[pool.submit(_make_in_worker, chunk)] = chunk
                finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for f in finished:
                    chunk = in_flight.pop(f)
                    try:
                        made.extend(f.result())
                    except BrokenProcessPool:
                        raise ResourceError(
                            f"{cfg.out}: a synth worker died while making frame{_span(chunk)} (killed, or out of memory); "
                            "rerun the same command to make the missing frames") from None
                    except Exception as e:
                        raise _in_frame(e, cfg.out, getattr(e, "frame_index", chunk[0])) from None
                    bar.update(len(chunk))
        finally:
            for f in in_flight:
                f.cancel()
    return made


def _run_ray(cfg: SynthConfig, todo: list[int], models_dir: Path, address: str, progress: bool) -> list[int]:
    from ycbvideo.progress import progress_bar

    from .ray_backend import ray_map_frames

    made: list[int] = []
    cache = str(cache_dir(cfg.out))
    with progress_bar(total=len(todo), desc="synth (ray)", unit="frame", disable=not progress) as bar:
        def done(index: int) -> None:
            made.append(index)
            bar.update(1)

        ray_map_frames(address, cfg.workers, todo,
                       lambda: SceneRenderer(ModelSet.load(str(models_dir)), cfg.frame, cache_dir=cache),
                       lambda renderer, index: make_one(renderer, cfg, index), done)
    return made


def input_digests(cfg: SynthConfig) -> dict[str, str]:
    """What a set's frames are made from, as ycbvideo.resume digests: the config (camera, scene, shading,
    seed, ...), and the files of the models, backgrounds and distractor folders given."""
    from ycbvideo.resume import digest, tree_stamp

    out = {"config": digest(_config_record(cfg))}
    for name, folder in (("models", cfg.models), ("backgrounds", cfg.frame.backgrounds),
                         ("distractors", cfg.frame.distractor_models)):
        if folder is not None:
            out[name] = tree_stamp([folder])
    return out


def discard_frames(out: str | Path) -> None:
    """Remove what a set's frames were made from and of (``--force``): data_syn/, the shape cache, the
    seeds and the provenance (the models folder stays)."""
    out = Path(out)
    for d in (syn_dir(out), cache_dir(out)):
        if d.is_dir():
            shutil.rmtree(d)
    for name in ("seeds.csv", "synth_config.json"):
        (out / name).unlink(missing_ok=True)


def run_synth(cfg: SynthConfig, only: int | None = None, progress: bool = True, ray_address: str | None = None,
              force: bool = False) -> list[int]:
    """Make the missing frames of the set (or exactly frame ``only``); returns the indices made.

    ``ray_address``: run the frames as Ray actors instead of local processes ("local" starts a local
    Ray instance); the output folder must then be on a file system every node sees.
    ``force``: where the inputs changed since the kept frames were made (:func:`input_digests`), discard
    them and make the set again; without it such a rerun is refused (BadInputError naming what changed).
    Where no frame was kept (a first run that stopped on a bad input), changed inputs are simply recorded.
    One run per output folder at a time: a second stops at once (ResourceError naming the first's PID).
    """
    from ycbvideo.resume import changed_inputs, output_lock, record_inputs, refuse_changed, remove_temporaries

    if cfg.n < 1:
        raise BadInputError("--n", f"must be at least 1, got {cfg.n}")
    if cfg.workers < 1:
        raise BadInputError("--workers", f"must be at least 1, got {cfg.workers}")
    if only is not None and not 0 <= only < cfg.n:
        raise BadInputError("--only", f"frame index {only} is not in 0..{cfg.n - 1}")
    done = set() if force else {i for i in done_indices(cfg.out) if i < cfg.n}
    check_disk(cfg, 1 if only is not None else cfg.n - len(done))  # before anything is written
    with output_lock(cfg.out, "ycbv synth"):
        remove_temporaries(cfg.out)
        digests = input_digests(cfg)
        changed = changed_inputs(cfg.out, digests)
        if "config" in changed and not force and _stored_record(Path(cfg.out)) == _config_record(cfg):
            changed.remove("config")  # digested by an older version with options that do not change the frames
        if changed and not force and done_indices(cfg.out):  # only kept frames can be lost: a failed
            raise refuse_changed(cfg.out, changed, "every frame")  # first run's record refuses nothing
        if changed or force:
            discard_frames(cfg.out)
        done = {i for i in done_indices(cfg.out) if i < cfg.n}
        todo = [only] if only is not None else [i for i in range(cfg.n) if i not in done]
        models_dir = prepare_output(cfg)
        record_inputs(cfg.out, digests)
        _write_seeds(cfg)
        if not todo:
            return []
        syn_dir(cfg.out).mkdir(parents=True, exist_ok=True)
        # once here rather than in every worker: each would otherwise compute the same grids and stable poses
        warm_caches(ModelSet.load(models_dir), cfg.frame, str(cache_dir(cfg.out)))
        if ray_address is not None:
            return _run_ray(cfg, todo, models_dir, ray_address, progress)
        return _run_pool(cfg, todo, models_dir, progress)
