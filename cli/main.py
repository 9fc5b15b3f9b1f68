"""``ycbv``: the command group, and the one place where errors become exit codes and one clear line.

Each command lives in its own module under cli/ and is registered in ``COMMANDS`` below.
"""

from __future__ import annotations

import importlib
import sys

import click

from ycbvideo import __version__
from ycbvideo.errors import ResourceError, YcbvError, error_from_os_error
from ycbvideo.progress import configure_logging

# (module under cli/, attribute): each attribute is a click command or group.
COMMANDS: tuple[tuple[str, str], ...] = (
    ("cli.models_cmd", "models"),
    ("cli.info_cmd", "info"),
    ("cli.render_cmd", "render"),
    ("cli.bop_cmd", "bop"),
    ("cli.synth_cmd", "synth"),
    ("cli.synth_video_cmd", "synth_video"),
    ("cli.annotate_cmd", "annotate"),
    ("cli.annotate_tool_cmd", "annotate_tool"),
    ("cli.import_recording_cmd", "import_recording_cmd"),
    ("cli.demo_cmd", "demo"),
    ("cli.eval_cmd", "eval_cmd"),
    ("cli.export_keyframes_cmd", "export_keyframes_cmd"),
    ("cli.pack_cmd", "pack"),
    ("cli.train_cmd", "train"),
    ("cli.predict_cmd", "predict"),
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ycbv")
def ycbv() -> None:
    """ycbv: YCB-Video style 6D object-pose data: annotate, synth, the dataset, PoseCNN."""


def _register() -> None:
    for module, attr in COMMANDS:
        ycbv.add_command(getattr(importlib.import_module(module), attr))


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the CLI; a YcbvError prints one line ``ycbv: error: ...`` and exits with its code; an
    OSError (a path that is a file, read-only, missing; a full disk) is mapped by ``error_from_os_error``."""
    _register()
    configure_logging()  # warnings: one line each on stderr, Python warnings of the libraries too
    try:
        ycbv.main(args=argv, prog_name="ycbv", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("ycbv: aborted", err=True)
        sys.exit(130)
    except click.ClickException as e:
        e.show()
        sys.exit(e.exit_code)
    except YcbvError as e:
        click.echo(f"ycbv: error: {e}", err=True)
        sys.exit(e.exit_code)
    except OSError as e:  # a path the library did not check: one line naming it, the code of its kind
        err = error_from_os_error(e)
        click.echo(f"ycbv: error: {err}", err=True)
        sys.exit(err.exit_code)
    except ModuleNotFoundError as e:  # an optional dependency of a core-only install: say which extra
        from cli.extras import extra_hint

        hint = extra_hint(e)
        if hint is None:
            raise
        click.echo(f"ycbv: error: {hint}", err=True)
        sys.exit(ResourceError.exit_code)
    except KeyboardInterrupt:
        click.echo("ycbv: interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
