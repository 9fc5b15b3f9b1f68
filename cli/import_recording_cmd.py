"""``ycbv import-recording REC OUT``: a ROS 1 / ROS 2 bag, an MCAP file or a RealSense .bag -> a video folder
that ``ycbv annotate`` reads."""

import click


def _n(count: int, word: str) -> str:
    return f"{count} {word}{'' if count == 1 else 's'}"


def _transport(name: str) -> str:
    return "" if name == "raw" else f" ({name})"


@click.command("import-recording")
@click.argument("recording", type=click.Path(path_type=str))
@click.argument("out", type=click.Path(path_type=str))
@click.option("--color-topic", default=None, help="Colour image topic, raw or compressed [default: the recording's one colour stream].")
@click.option("--depth-topic", default=None, help="Depth image topic (16UC1 mm, 32FC1 m, RealSense mono16; raw or compressedDepth) "
              "[default: the recording's one depth stream].")
@click.option("--tolerance-ms", type=click.FloatRange(min=0), default=15.0, show_default=True,
              help="Largest colour-depth time difference of a pair; frames without a partner are dropped.")
@click.option("--stamp", type=click.Choice(["header", "bag"]), default="header", show_default=True,
              help="Pair by the messages' header stamps (sensor time) or by the time they were recorded.")
@click.option("--factor-depth", type=click.FloatRange(min=0, min_open=True), default=10000.0, show_default=True,
              help="Depth PNG units per metre to write (10000: YCB-Video's 0.1 mm; 1000 keeps depth beyond 6.55 m).")
@click.option("--camera", type=click.Path(path_type=str), default=None,
              help="Colour camera file instead of the recording's camera_info.")
@click.option("--extrinsic", type=click.Path(path_type=str), default=None,
              help="JSON with T_color_from_depth (4x4, m) instead of the recording's tf.")
@click.option("--depth-aligned", is_flag=True, help="The depth is already in the colour camera: write it as it is.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def import_recording_cmd(recording, out, color_topic, depth_topic, tolerance_ms, stamp, factor_depth, camera, extrinsic,
                         depth_aligned, quiet) -> None:
    """Turn RECORDING (a ROS 1 .bag, a ROS 2 bag folder or .mcap file, a RealSense .bag) into the video
    folder OUT of ycbv annotate: FFFFFF-color.png, FFFFFF-depth.png (aligned to colour), camera.json and
    import_recording.json, colour and depth frames paired by time."""
    from annotate.recording import RecordingConfig, import_recording

    cfg = RecordingConfig(color_topic=color_topic, depth_topic=depth_topic, tolerance_s=tolerance_ms / 1000.0, stamp=stamp,
                          factor_depth=factor_depth, camera=camera, extrinsic=extrinsic, depth_aligned=depth_aligned)
    r = import_recording(recording, out, cfg, progress=not quiet)
    click.echo(f"imported {_n(r.frames, 'frame')} ({r.written} written now) -> {r.out}")
    st = r.streams
    click.echo(f"  {st.color}{_transport(st.color_transport)}: {_n(r.color_messages, 'message')}; "
               f"{st.depth}{_transport(st.depth_transport)}: {_n(r.depth_messages, 'message')}; "
               f"paired by {r.stamp_source}, largest difference {r.max_dt_ms:.1f} ms")
    click.echo(f"  dropped: {_n(r.unpaired_color, 'colour frame')} without a depth frame within {tolerance_ms:g} ms, "
               f"{_n(r.unpaired_depth, 'depth frame')} without a colour frame")
    click.echo(f"  depth: {r.alignment}")
    c = r.camera
    click.echo(f"  camera: {r.out / 'camera.json'} ({c.width}x{c.height}, fx {c.fx:.2f} fy {c.fy:.2f} "
               f"cx {c.cx:.2f} cy {c.cy:.2f}, factor_depth {c.factor_depth:g})")
    for note in r.notes:
        click.echo(f"  note: {note}")
