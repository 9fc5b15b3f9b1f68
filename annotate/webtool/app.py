"""Starting the pose tool on a video folder: read the frame, the models and any init.json, open the
session in the server's rendering thread, serve."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

from annotate.correspondences import read_init_json
from ycbvideo.errors import BadInputError

from .first_frame import read_object_list, read_rgbd_frame
from .server import IDLE_TIMEOUT, ToolServer, tunnel_hint
from .session import ToolConfig, ToolSession


def open_pose_tool(
    video: str | Path,
    models_dir: str | Path,
    objects: Sequence[str] = (),
    *,
    init_path: str | Path | None = None,
    config: ToolConfig = ToolConfig(),
    frame: int = 1,
    camera: str | Path | None = None,
    factor_depth: float | None = None,
    host: str = "127.0.0.1",
    port: int = 8765,
    verbose: bool = False,
    idle_timeout: float = IDLE_TIMEOUT,
) -> ToolServer:
    """A ToolServer (not yet serving) for frame ``frame`` of ``video``.

    Args:
        video: folder of ``FFFFFF-color.png`` / ``-depth.png`` frames (see first_frame.read_rgbd_frame).
        models_dir: a models folder (``<class>/textured.obj``).
        objects: objects to annotate, as instance keys ("my_cup", "my_cup#1" for a second copy) of the
            models folder's object set; default the folder's objects.txt. Objects of an existing init.json
            are added.
        init_path: init.json to start from where it exists, and where Save writes it; default
            ``video/init.json``.
        config: session settings.
        frame, camera, factor_depth: which frame, and where its intrinsics / depth factor come from.
        host, port: where to listen (port 0: any free port).
        verbose: log every request.
        idle_timeout: seconds before an idle connection is closed.
    """
    from ycbvideo.models.model_set import ModelSet

    video = Path(video)
    rgbd = read_rgbd_frame(video, frame, camera, factor_depth)
    init_path = Path(init_path) if init_path is not None else video / "init.json"
    from ycbvideo.formats.frame import instance_model_name
    from ycbvideo.models.objects import load_models_folder_set

    object_set = load_models_folder_set(models_dir)
    init = read_init_json(init_path, object_set) if init_path.is_file() else None
    names = list(objects) or read_object_list(video)
    names = list(dict.fromkeys([*names, *(init.keys if init else [])]))  # instance keys: "my_cup", "my_cup#1"
    if not names:
        raise BadInputError("--objects", f"no objects given, and neither {video / 'objects.txt'} nor {init_path} exists")
    models = ModelSet.load(models_dir, names=list(dict.fromkeys(instance_model_name(n) for n in names)), objects=object_set)
    return ToolServer(lambda: ToolSession.open(rgbd, models, names, init_path, config, init), host, port, verbose,
                      idle_timeout)


def serve_pose_tool(announce: Callable[[str], None] = print, **kwargs) -> None:
    """Open the tool (``open_pose_tool(**kwargs)``), print its URL and the SSH tunnel hint, and serve
    until interrupted (Ctrl-C)."""
    server = open_pose_tool(**kwargs)
    try:
        announce(tunnel_hint(server.port, server.host, server.token))
        announce(f"saving to {server.session.init_path}; Ctrl-C stops the tool")
        server.serve_forever()
    except KeyboardInterrupt:
        announce("pose tool stopped")
    finally:
        server.close()
