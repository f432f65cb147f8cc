"""Every notebook in `notebooks/` runs top to bottom: at the tiny size in the default run
(every cell runs, on the shortest horizons and smallest grids that exercise it) and at the
small size under `-m slow`.

Each notebook reads `JAXDRILL_NB_SIZE` ("tiny", "small" (its default, what a reader gets)
or "full") and `JAXDRILL_NB_OUT` (where it writes figures and results) in its first code
cell; the tests write into a temporary folder. A notebook that raises fails here with the
cell's error. The kernels inherit the test run's compilation cache (tests/conftest.py), so
what one notebook compiled, the next one reads back.
"""

import pathlib
import sys

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 6, [n.name for n in NOTEBOOKS]


SIZES = [pytest.param("tiny", id="tiny"), pytest.param("small", id="small", marks=pytest.mark.slow)]


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[n.stem for n in NOTEBOOKS])
def test_notebook_runs(path, size, tmp_path, monkeypatch):
    nb = nbformat.read(path, as_version=4)
    # Committed notebooks carry no outputs: what they show comes from running them.
    stored = [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and c.get("outputs")]
    assert not stored, f"{path.name}: cells {stored} have stored outputs (clear them before committing)"
    monkeypatch.setenv("JAXDRILL_NB_SIZE", size)
    monkeypatch.setenv("JAXDRILL_NB_OUT", str(tmp_path))
    # The kernel must run this interpreter (the environment with jaxdrill installed), not
    # some other "python3" kernel found on the machine: checked by a cell put first.
    guard = nbformat.v4.new_code_cell(f"import sys\nassert sys.prefix == {sys.prefix!r}, sys.prefix")
    nb.cells.insert(0, guard)
    client = nbclient.NotebookClient(nb, timeout=900, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError, with the cell and traceback, on failure
