"""Training PoseCNN: SGD with momentum, a step learning-rate schedule, full-state checkpoints, resume,
a log of every loss, and periodic validation (segmentation IoU and ADD-S AUC on held-out frames).

Determinism: sample j of the run (step s holds samples s B .. s B + B - 1) is item ``j mod L`` of epoch
``j div L`` (L = training frames), whose key comes from ``mixed_keys(real, synthetic, ratio, L, seed,
epoch)`` and whose augmentation from ``default_rng([seed, epoch, item])``; box jitter of step s from
``default_rng([seed, s, 17])``; dropout from torch's generator, saved in every checkpoint. So a run
resumed from a checkpoint computes the same losses as one that was never interrupted (same device).

Several processes (``torchrun --nproc_per_node N``, one per GPU, or gloo processes on a CPU): the
environment's WORLD_SIZE, RANK and LOCAL_RANK start a process group (nccl for ``cuda``, each rank on
``cuda:LOCAL_RANK``; gloo for ``cpu``) and the model is wrapped in DistributedDataParallel. The global batch
of step s is the same B samples whatever the world size; rank r takes the disjoint slice
``s B + r B/N .. s B + (r + 1) B/N - 1`` (B must be a multiple of N). Each rank's loss is its share of the
global batch's loss (the means use the global denominators: pixels, centre weights, RoIs), and the box
jitter of step s is drawn for the global batch's RoIs, each rank taking its own rows; so the gradients are
those of a single process on the global batch (up to float summation order, where the network has no
dropout: dropout masks are each rank's own draws; with ``loss.balance_classes`` each rank balances its own
slice's classes). Rank 0 alone writes the logs, the checkpoints (the unwrapped model's state dict, so a
checkpoint loads in either kind of run; every rank's random state is saved, for an exact resume with the
same world size) and runs the validations, while the others wait.

Object set: the network's outputs (segmentation classes, 3 centre channels and 4 quaternion outputs per
class) are sized by the dataset's object set (``open_dataset(data).objects``; ids may leave gaps, n =
max id + 1), the RoIs of its ADD-S objects take ShapeMatch-Loss, and the set is stored in config.json
and every checkpoint; a resumed run refuses a dataset whose set numbers its objects differently.

Run folder (``out``): ``config.json`` (resolved config, network, object set, seed, split sizes, versions),
``losses.jsonl`` (one line per step), ``val.jsonl`` (one line per validation, step 0 = untrained),
``checkpoints/step_NNNNNNN.pt`` every ``checkpoint_every`` steps and ``checkpoints/latest.pt``.
Rotation training uses the ground-truth visible boxes of the objects (jittered); Hough voting has no
gradient and is used for validation and inference.

The package, each module importing only those above it:

- ``config``: ``TrainConfig``, ``load_train_config``, the learning-rate schedule ``lr_factor``;
- ``distributed``: the launch (``Distributed``, ``start_distributed``), each rank's share of the loss,
  the collectives;
- ``validation``: ``validate`` (segmentation IoU, ADD-S and ADD(-S) AUC), ``validation_score``;
- ``checkpoints``: ``save_checkpoint`` and the schedule of ``latest.pt``, ``step_NNNNNNN.pt``, ``best.pt``;
- ``run_state``: where a run starts (fresh, or a checkpoint resumed with the settings it may change);
- ``data``: the split, the sample stream, each rank's loader, a batch's RoIs;
- ``run_folder``: the run folder's files and logs;
- ``loop``: ``train`` and one optimisation step.

``posecnn.train`` is the face the CLI and the benchmarks import.
"""
