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
    except click.exceptions.NoArgsIsHelpError as e:  # a group without a command: its help, as Click shows it
        e.show()
        sys.exit(e.exit_code)
    except click.ClickException as e:  # usage errors: one line naming the option, exit 2 (Click's own code)
        click.echo(f"ycbv: error: {click_error_line(e)}", err=True)
        sys.exit(e.exit_code)
    except YcbvError as e:
        click.echo(f"ycbv: error: {e}", err=True)
        sys.exit(e.exit_code)
    except OSError as e:  # a path the library did not check: one line naming it, the code of its kind
        err = error_from_os_error(e, output_of(argv))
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


def click_error_line(e: click.ClickException) -> str:
    """``<option>: <problem>`` for a Click usage error (a bad value, a missing or unknown option, an unknown
    command, an extra argument): the option or argument as the user spells it, Click's problem without its
    "Invalid value for ..." preamble and without the trailing full stop."""
    where, problem = None, e.format_message()
    if isinstance(e, click.MissingParameter) and e.param is not None:
        where = e.param.get_error_hint(e.ctx) if e.ctx is not None else e.param.name
        problem = f"missing {e.param_type or e.param.param_type_name}"
    elif isinstance(e, click.BadParameter):
        if e.param_hint is not None:
            where = e.param_hint if isinstance(e.param_hint, str) else " / ".join(e.param_hint)
        elif e.param is not None:
            where = e.param.get_error_hint(e.ctx) if e.ctx is not None else e.param.name
        problem = e.message
    elif isinstance(e, click.NoSuchOption):
        where, problem = e.option_name, "no such option"
        if e.possibilities:
            problem += f" (did you mean {', '.join(sorted(e.possibilities))}?)"
    elif isinstance(e, click.UsageError) and e.ctx is not None:
        where = e.ctx.command_path
    problem = problem.rstrip(".")
    problem = problem[:1].lower() + problem[1:]
    return problem if where is None else f"{str(where).strip(chr(39) + chr(34))}: {problem}"


def output_of(argv: list[str] | None) -> str | None:
    """The output (the ``out`` option or argument) of the command ``argv`` runs, or None: what an OSError
    without a file name (a write on a full disk) is blamed on."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        ctx = ycbv.make_context("ycbv", args, resilient_parsing=True)
        command: click.Command = ycbv
        while isinstance(command, click.Group):
            rest = [*_protected_args(ctx), *ctx.args]
            if not rest:
                return None
            name, sub, rest = command.resolve_command(ctx, rest)
            if sub is None:
                return None
            ctx, command = sub.make_context(name, rest, parent=ctx, resilient_parsing=True), sub
    except (click.ClickException, click.exceptions.Exit):
        return None
    out = ctx.params.get("out")
    return None if out is None else str(out)


def _protected_args(ctx: click.Context) -> list[str]:
    """A group context's command name and what follows it that Click kept apart from ``args`` (Click 8.2+
    keeps them in ``_protected_args`` and deprecates the public name)."""
    import warnings

    if hasattr(ctx, "_protected_args"):
        return list(ctx._protected_args)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return list(getattr(ctx, "protected_args", []))


if __name__ == "__main__":
    main()
