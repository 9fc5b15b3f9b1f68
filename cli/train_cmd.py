"""``ycbv train``: train PoseCNN on a YCB-Video root (real videos and/or data_syn) or a pack, its outputs
sized by the data's object set; under ``torchrun --nproc_per_node N`` one rank of a data-parallel run
(posecnn.train)."""

import click


@click.command("train")
@click.option("--data", required=True, type=click.Path(path_type=str),
              help="YCB-Video root (data/, data_syn/, models/) or a packed dataset; its object set sizes the network.")
@click.option("--out", required=True, type=click.Path(path_type=str), help="Run folder: checkpoints, logs, config.json.")
@click.option("--config", "config_path", type=click.Path(path_type=str),
              help="JSON file of training settings (posecnn.train.TrainConfig fields); options below override it.")
@click.option("--network", type=click.Choice(["cpu", "paper"]), help="Network size (default cpu).")
@click.option("--steps", type=click.IntRange(min=0), help="Total optimisation steps (default 1000).")
@click.option("--batch-size", type=click.IntRange(min=1), help="Images per step (default 2).")
@click.option("--lr", type=click.FloatRange(min=0, min_open=True), help="Base learning rate, SGD with momentum (default 0.001).")
@click.option("--checkpoint-every", type=click.IntRange(min=1), help="Steps between checkpoints, each updates latest.pt (default 100).")
@click.option("--keep-checkpoints", "keep_checkpoints", metavar="all|last|N",
              help="Which checkpoints stay: last (latest.pt and best.pt, the best validation's; the default), "
                   "all (every step_NNNNNNN.pt as well), or N (the newest N step checkpoints as well).")
@click.option("--val-every", type=click.IntRange(min=0), help="Steps between validations (0: only at the start and the end).")
@click.option("--val-frames", type=click.IntRange(min=0), help="Held-out frames for validation.")
@click.option("--synthetic-ratio", type=click.FloatRange(0, 1), help="Fraction of training samples from data_syn.")
@click.option("--vgg-weights", type=click.Path(path_type=str), help="Local ImageNet VGG16 weights (torchvision naming).")
@click.option("--symmetric", type=click.Choice(["ycbv", "bop"]),
              help="For YCB-Video data: which published convention marks the ADD-S objects (ShapeMatch-Loss; "
                   "default ycbv). Other object sets carry their own.")
@click.option("--seed", type=int, help="Seed of everything random.")
@click.option("--device", help="torch device, e.g. cpu or cuda.")
@click.option("--workers", "num_workers", type=click.IntRange(min=0), help="DataLoader worker processes.")
@click.option("--resume", is_flag=True, help="Continue the run in --out from checkpoints/latest.pt.")
@click.option("--resume-from", type=click.Path(path_type=str), help="Continue from this checkpoint.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def train(data, out, config_path, network, steps, batch_size, lr, checkpoint_every, keep_checkpoints, val_every,
          val_frames, synthetic_ratio, vgg_weights, symmetric, seed, device, num_workers, resume, resume_from,
          quiet) -> None:
    """Train PoseCNN: SGD, checkpoints every K steps, a log of every loss, periodic validation.

    Several GPUs: torchrun --nproc_per_node N -m cli.main train ... (each process one slice of every batch).
    """
    import logging

    from posecnn.losses import LossConfig
    from posecnn.objectsets import describe
    from posecnn.train import TrainConfig, load_train_config
    from posecnn.train import train as run_train
    from ycbvideo.validate import read_json_file

    logging.basicConfig(format="ycbv: %(message)s", level=logging.WARNING)

    overrides = dict(data=data, out=out, network=network, steps=steps, batch_size=batch_size, lr=lr,
                     checkpoint_every=checkpoint_every, keep_checkpoints=parse_keep(keep_checkpoints),
                     val_every=val_every, val_frames=val_frames,
                     synthetic_ratio=synthetic_ratio, vgg_weights=vgg_weights, seed=seed, device=device,
                     num_workers=num_workers)
    if config_path:
        cfg = load_train_config(config_path, **overrides)
    else:
        cfg = TrainConfig(**{k: v for k, v in overrides.items() if v is not None})
    if symmetric is not None:
        cfg = TrainConfig.from_dict({**cfg.to_dict(), "loss": LossConfig(**{**cfg.loss.__dict__, "symmetry": symmetric})})
    given = {k: v for k, v in overrides.items() if v is not None}
    if config_path:
        given = {**read_json_file(config_path, "training config file"), **given}
    if symmetric is not None:
        given["symmetry"] = symmetric
    result = run_train(cfg, resume=resume_from or resume, progress=not quiet, given=given)
    if result.rank != 0:  # one report from a run of several processes
        return
    last = result.losses[-1] if result.losses else {}
    if result.objects is not None:
        click.echo(f"object set: {describe(result.objects)}; {result.objects.num_classes} class outputs")
    click.echo(f"step {result.step}: total loss {last.get('total', float('nan')):.4f} "
               f"(semantic {last.get('semantic', float('nan')):.4f}, centre {last.get('center', float('nan')):.4f}, "
               f"rotation {last.get('rotation', float('nan')):.5f})")
    for v in result.validations[-1:]:
        click.echo(f"validation at step {v['step']}: segmentation IoU {v['seg_iou']:.1f}, "
                   f"ADD-S AUC {v.get('adds_auc', float('nan')):.1f} on {v['frames']} frames")
    click.echo(f"run folder {result.out}" + (f" ({result.world} processes)" if result.world > 1 else ""))


def parse_keep(value: str | None) -> int | None:
    """``--keep-checkpoints``: "last" -> -1 (latest.pt and best.pt only), "all" -> 0, "N" -> N (> 0)."""
    from ycbvideo.errors import BadInputError

    if value is None:
        return None
    words = {"last": -1, "all": 0}
    if value.strip().lower() in words:
        return words[value.strip().lower()]
    if value.strip().isdigit() and int(value) > 0:
        return int(value)
    raise BadInputError("--keep-checkpoints", f"expected all, last or a number N >= 1, got {value!r}")
