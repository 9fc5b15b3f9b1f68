"""Dataset formats, each read and written at the edge so the rest of the code sees metres and 4x4 poses:
the in-memory frame (``frame``), the YCB-Video native files (``native``), image sets (``image_sets``), a
root's index (``index``), packed HDF5 shards (``packed``), one ``open_dataset`` for roots and packs
(``open``), BOP (``bop``), keyframe export (``keyframes``), mesh import into a models folder
(``model_import``), a root's own models and classes (``root``) and summaries (``describe``).

A new format goes here as one module (or a sub-package) with a reader returning ``Frame`` records.
"""
