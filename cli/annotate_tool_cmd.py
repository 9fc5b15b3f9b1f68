"""``ycbv annotate-tool VIDEO``: the interactive first-frame pose tool, served on localhost."""

import click


@click.command("annotate-tool")
@click.argument("video", type=click.Path(path_type=str))
@click.option("--models", required=True, type=click.Path(path_type=str),
              help="Models folder (any object set: objects.json, models_info.json or <name>/ folders with a mesh).")
@click.option("--objects", default="", help="Comma-separated objects to annotate, name#k for the k-th further copy "
              "of one object (e.g. my_cup,my_cup#1) [default: VIDEO/objects.txt; the objects of an existing --init are added].")
@click.option("--init", "init_path", type=click.Path(path_type=str), default=None,
              help="init.json to start from (where it exists) and to save to [default: VIDEO/init.json].")
@click.option("--frame", type=click.IntRange(min=0), default=1, show_default=True, help="Frame number to annotate.")
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True, help="Port (0: any free one).")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on; keep the default and use an SSH tunnel on remote machines.")
@click.option("--camera", type=click.Path(path_type=str), default=None,
              help="Camera file (JSON, BOP camera.json, ROS camera_info YAML, OpenCV calibration) "
                   "[default: VIDEO/camera.json, else the frame's meta.mat].")
@click.option("--factor-depth", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Depth PNG units per metre [default: the frame's meta.mat, else 10000].")
@click.option("--sdf-cache", type=click.Path(path_type=str), default=None,
              help="Folder to cache the SDF grids of the refinement in [default: none].")
@click.option("--style", type=click.Choice(["edges", "silhouette"]), default="edges", show_default=True,
              help="How the models are drawn over the frame.")
@click.option("--verbose", is_flag=True, help="Log every request.")
def annotate_tool(video, models, objects, init_path, frame, port, host, camera, factor_depth, sdf_cache, style,
                  verbose) -> None:
    """Serve a page on HOST:PORT in which a person clicks matching points on the first frame of VIDEO
    and on views of each model (3+ pairs fit the pose), nudges the poses with keys, runs SDF
    refinement, and saves init.json. Prints the URL and the ssh -L command for remote machines."""
    from pathlib import Path

    from annotate.webtool import ToolConfig, serve_pose_tool

    names = [n.strip() for n in objects.split(",") if n.strip()]
    config = ToolConfig(sdf_cache=Path(sdf_cache) if sdf_cache else None, overlay_style=style)
    serve_pose_tool(announce=click.echo, video=video, models_dir=models, objects=names, init_path=init_path,
                    config=config, frame=frame, camera=camera, factor_depth=factor_depth, host=host, port=port,
                    verbose=verbose)
