"""The house's import directions, read from the source (no imports executed), as docs/architecture.md draws
them: cli -> {annotate, synth, posecnn} -> ycbvideo; annotate, synth and posecnn never import each other;
ycbvideo imports none of them; inside ycbvideo the wings import downwards only (base <- geometry <- models
<- render <- formats <- eval <- vis); no code of ours imports a former flat path; ``import ycbvideo`` stays light
(torch, pyrender and open3d only inside functions)."""

from __future__ import annotations

import ast
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from ycbvideo._legacy import MOVED, new_home

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("ycbvideo", "annotate", "synth", "posecnn", "cli")
#: which project packages each package may import
ALLOWED = {
    "ycbvideo": {"ycbvideo"},
    "annotate": {"annotate", "ycbvideo"},
    "synth": {"synth", "ycbvideo"},
    "posecnn": {"posecnn", "ycbvideo"},
    "cli": set(PACKAGES),
}
#: ycbvideo's wings, lowest first: a module may import its own wing and the wings before it. "base" is the
#: top-level modules (errors, atomic, validate, provenance, progress, resume, ray_session).
WINGS = ("base", "geometry", "models", "render", "formats", "eval", "vis")
HEAVY = ("torch", "pyrender", "open3d", "OpenGL")


def module_name(path: Path) -> str:
    """Dotted module name of a source file under REPO (a package's ``__init__`` is the package)."""
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, own: str) -> list[tuple[str, int, bool]]:
    """(module imported, dotted and absolute; line; at module level) for every import statement of the file
    ``path`` whose dotted module name is ``own``; relative imports are resolved against ``own``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = own if path.name == "__init__.py" else own.rpartition(".")[0] or own
    out = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = top and not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.If, ast.Try))
            if isinstance(child, ast.Import):
                out.extend((a.name, child.lineno, top) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - (child.level - 1)]
                    name = ".".join(base + ([child.module] if child.module else []))
                else:
                    name = child.module or ""
                out.append((name, child.lineno, top))
                out.extend((f"{name}.{a.name}", child.lineno, top) for a in child.names)  # `from pkg import mod`
            visit(child, inner if not isinstance(child, ast.ClassDef) else top)

    visit(tree, True)
    return out


def wing(module: str) -> str | None:
    """The ycbvideo wing of a dotted module name, None outside ycbvideo."""
    parts = module.split(".")
    if parts[0] != "ycbvideo":
        return None
    return parts[1] if len(parts) > 1 and parts[1] in WINGS else "base"


def sources(package: str) -> list[Path]:
    return sorted((REPO / package).rglob("*.py"))


@pytest.mark.parametrize("package", PACKAGES)
def test_imports_point_down_only(package):
    bad = [f"{p.relative_to(REPO)}:{line} imports {name}"
           for p in sources(package) for name, line, _ in imports(p, module_name(p))
           if name.split(".")[0] in PACKAGES and name.split(".")[0] not in ALLOWED[package]]
    assert not bad, "imports against the house's directions:\n" + "\n".join(bad)


def wing_violations(path: Path, own: str) -> list[str]:
    here = WINGS.index(wing(own))
    return [f"{path.name}:{line} ({wing(own)}) imports {name} ({wing(name)})"
            for name, line, _ in imports(path, own) if wing(name) and WINGS.index(wing(name)) > here]


def test_ycbvideo_wings_import_downwards_only():
    bad = [v for p in sources("ycbvideo") for v in wing_violations(p, module_name(p))]
    assert not bad, "ycbvideo wings importing upwards:\n" + "\n".join(bad)


def test_no_code_of_ours_imports_a_former_path():
    """The flat paths of 0.1 are for users' code only; ours, tests and benchmarks included, uses the wings."""
    roots = [*PACKAGES, "tests", "benchmarks", "scripts"]
    bad = [f"{p.relative_to(REPO)}:{line} imports {name} (now {new_home(name)})"
           for r in roots for p in sources(r) for name, line, _ in imports(p, module_name(p))
           if new_home(name) and p.name != "test_architecture.py"]
    assert not bad, "former module paths in use:\n" + "\n".join(bad)


def test_former_paths_import_the_moved_module_with_a_warning():
    """``ycbvideo.ycbv_format`` etc. are the moved modules themselves (one object, so a monkeypatch through
    either name is seen by both), with a DeprecationWarning naming the new home."""
    import importlib

    for old, new in MOVED.items():
        sys.modules.pop(f"ycbvideo.{old}", None)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            module = importlib.import_module(f"ycbvideo.{old}")
        assert module is importlib.import_module(f"ycbvideo.{new}"), old
        assert any(issubclass(w.category, DeprecationWarning) and f"ycbvideo.{new}" in str(w.message) for w in caught), old
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import ycbvideo.models.proxies.build as now
        import ycbvideo.proxies.build as then  # a former package's submodule: the same module too
    assert then is now
    from ycbvideo.geometry import project  # former modules that are packages now re-export their names
    from ycbvideo.models import ModelSet
    assert callable(project) and ModelSet.__module__ == "ycbvideo.models.model_set"


def test_importing_ycbvideo_stays_light():
    """Every wing's modules import without torch, pyrender, open3d or OpenGL (they load inside the functions
    that need them)."""
    mods = [module_name(p) for p in sources("ycbvideo") if not p.name.startswith("_gl")]
    code = (f"import sys, importlib\nfor m in {mods!r}: importlib.import_module(m)\n"
            f"print(','.join(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"heavy modules loaded by importing ycbvideo: {r.stdout.strip()}"


def test_the_checkers_see_a_violation(tmp_path):
    """The direction tests can fail: a file of annotate importing synth (at module level) and posecnn (in a
    function) is caught, and so is a geometry module importing the formats wing or a former path."""
    probe = tmp_path / "probe.py"
    probe.write_text("from synth.scene import SceneConfig\nfrom . import video\n\n\ndef f():\n    import posecnn.hough\n")
    found = [(n.split(".")[0], top) for n, _, top in imports(probe, "annotate.probe")]
    assert ("synth", True) in found and ("posecnn", False) in found and ("annotate", True) in found
    assert {n for n, _ in found if n in PACKAGES and n not in ALLOWED["annotate"]} == {"synth", "posecnn"}
    probe.write_text("from ycbvideo.errors import BadInputError\n\n\ndef f():\n"
                     "    from ..formats.native import read_meta\n    import ycbvideo.ycbv_format\n")
    assert [v.split(" imports ")[1] for v in wing_violations(probe, "ycbvideo.geometry.probe")] == [
        "ycbvideo.formats.native (formats)", "ycbvideo.formats.native.read_meta (formats)"]
    assert [n for n, _, _ in imports(probe, "ycbvideo.geometry.probe") if new_home(n)] == ["ycbvideo.ycbv_format"]
