"""Evaluation: predictions read and written (``predictions``), matching them to ground truth
(``matching``), ADD / ADD-S and their AUC as the YCB-Video toolbox computes them (``metrics``), and whole
evaluations with their tables and curves (``evaluate``). Overlays of poses on frames: ``ycbvideo.vis``."""
