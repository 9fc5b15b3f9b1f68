"""BOP (Hodan et al.): scenes in and out (``dataset``), scene_gt_info from renders (``info``) and models
folders with models_info.json (``models``). Meshes in millimetres there, metres here."""
