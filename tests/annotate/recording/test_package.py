"""annotate/recording/ as docs/architecture.md draws it: the face keeps the names the former module
annotate/recording.py exported, and each module imports only the modules before it in the table (read
from the source, nothing executed)."""

from __future__ import annotations

import annotate.recording as face
from tests.test_architecture import REPO, imports, module_name

#: the modules in the order of docs/architecture.md's table (and the package docstring)
ORDER = ("config", "reader", "bag_messages", "rgbd_sync", "streams", "scan", "calibration", "frames", "importer")
#: what ``annotate.recording`` (the former module) exported: the CLI, the tests and users import these
FORMER_NAMES = ("IMAGE_TYPES", "INFO_TYPE", "REALSENSE_IMAGE", "RECORD_FILE", "TF_TYPES", "RecordingConfig",
                "RecordingImport", "Streams", "find_streams", "import_recording", "stream_base", "pair_by_time",
                "read_extrinsic", "register_depth")


def test_the_face_keeps_the_former_names():
    missing = [n for n in FORMER_NAMES if not hasattr(face, n)]
    assert not missing
    assert set(face.__all__) >= set(FORMER_NAMES) and all(hasattr(face, n) for n in face.__all__)
    assert face.RECORD_FILE == "import_recording.json" and face.stream_base("/c/image_raw/compressed", "compressed") == "/c/image_raw"


def test_each_module_imports_only_those_before_it():
    folder = REPO / "annotate" / "recording"
    assert sorted(p.stem for p in folder.glob("*.py") if p.stem != "__init__") == sorted(ORDER)
    wrong: set[str] = set()
    for k, name in enumerate(ORDER):
        path = folder / f"{name}.py"
        for imported, line, _ in imports(path, module_name(path)):
            parts = imported.split(".")
            if parts[:2] == ["annotate", "recording"] and len(parts) > 2 and parts[2] in ORDER:
                if ORDER.index(parts[2]) >= k:
                    wrong.add(f"{name}.py:{line} imports {parts[2]}")
            elif parts[0] == "annotate" and parts[:2] != ["annotate", "recording"]:
                wrong.add(f"{name}.py:{line} imports {imported} (outside the recording wing)")
    assert not wrong, sorted(wrong)
