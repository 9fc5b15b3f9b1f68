"""The house's import directions, read from the source (no imports executed): cli -> {annotate, synth,
posecnn} -> ycbvideo; annotate, synth and posecnn never import each other; ycbvideo imports none of
them; ``import ycbvideo`` stays light (torch, pyrender and open3d only inside functions)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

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
HEAVY = ("torch", "pyrender", "open3d", "OpenGL")


def imports(path: Path, own: str) -> list[tuple[str, int, bool]]:
    """(top-level module imported, line, at module level) for every import statement of a file of the
    package ``own``; relative imports resolve to ``own``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    out = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = top and not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.If, ast.Try))
            if isinstance(child, ast.Import):
                out.extend((a.name.split(".")[0], child.lineno, top) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                name = own if child.level else (child.module or "").split(".")[0]
                out.append((name, child.lineno, top))
            visit(child, inner if not isinstance(child, ast.ClassDef) else top)

    visit(tree, True)
    return out


def sources(package: str) -> list[Path]:
    return sorted((REPO / package).rglob("*.py"))


@pytest.mark.parametrize("package", PACKAGES)
def test_imports_point_down_only(package):
    bad = [f"{p.relative_to(REPO)}:{line} imports {name}"
           for p in sources(package) for name, line, _ in imports(p, package)
           if name in PACKAGES and name not in ALLOWED[package]]
    assert not bad, "imports against the house's directions:\n" + "\n".join(bad)


def test_importing_ycbvideo_stays_light():
    """The format, the object set, the metrics, evaluation, BOP and the renderer's module import without
    torch, pyrender, open3d or OpenGL (they load inside the functions that need them)."""
    code = ("import sys, ycbvideo, ycbvideo.objects, ycbvideo.ycbv_format, ycbvideo.metrics, ycbvideo.evaluation, "
            "ycbvideo.bop, ycbvideo.datasets, ycbvideo.render, ycbvideo.model_import; "
            f"print(','.join(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"heavy modules loaded by importing ycbvideo: {r.stdout.strip()}"


def test_the_checker_sees_a_violation(tmp_path):
    """The direction test can fail: a file of annotate importing synth (at module level) and posecnn (in a
    function) is caught."""
    probe = tmp_path / "probe.py"
    probe.write_text("from synth.scene import SceneConfig\nfrom . import video\n\n\ndef f():\n    import posecnn.hough\n")
    found = [(n, top) for n, _, top in imports(probe, "annotate")]
    assert ("synth", True) in found and ("posecnn", False) in found and ("annotate", True) in found
    assert {n for n, _ in found if n in PACKAGES and n not in ALLOWED["annotate"]} == {"synth", "posecnn"}
