"""Every example script runs as a user would run it, and writes its figure."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCRIPTS = sorted(EXAMPLES.glob("*.py"))


def test_examples_exist():
    assert SCRIPTS, "no example scripts found"


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_example_runs(script, tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(script), "--out", str(tmp_path)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    pngs = list(tmp_path.glob("*.png"))
    assert pngs and all(p.stat().st_size > 10_000 for p in pngs)


NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))


def _tree(folder: Path) -> dict:
    """``{relative path: (size, mtime_ns)}`` of every file under ``folder`` (hidden ones too)."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(notebook):
    """Run from examples/ as a user would (so a relative write would land there): no error,
    figures inline (``image/png`` outputs), and examples/ unchanged afterwards."""
    import nbformat
    from nbclient import NotebookClient

    before = _tree(EXAMPLES)
    nb = nbformat.read(notebook, as_version=4)
    env_backend = os.environ.pop("MPLBACKEND", None)       # the notebook chooses inline itself
    try:
        NotebookClient(nb, timeout=300, kernel_name="python3",
                       resources={"metadata": {"path": str(EXAMPLES)}}).execute()
    finally:
        if env_backend is not None:
            os.environ["MPLBACKEND"] = env_backend
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors, errors[0].get("evalue") if errors else None
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    figure_cells = [c for c in nb.cells if c.cell_type == "code" and "plt.show()" in c.source]
    assert figure_cells and len(images) >= len(figure_cells), (len(images), len(figure_cells))
    assert not any("Agg" in c.source for c in nb.cells if c.cell_type == "code")
    after = _tree(EXAMPLES)
    assert after == before, {k: v for k, v in after.items() if before.get(k) != v}
