"""The notebooks: committed without outputs, and each runs to the end in its shortened form
(GEODEX_NOTEBOOK_SHORT=1) on the "python3" kernel, which is the interpreter running pytest
(jupyter_client runs a kernel spec whose command is "python" with sys.executable); notebook
02's output embeds its Meshcat recording."""

import html
import re
import sys
from pathlib import Path

import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = ["01_geometry.ipynb", "02_grasp_in_meshcat.ipynb", "03_socp_vs_geometric.ipynb",
             "04_saturation.ipynb"]
CELL_TIMEOUT = 300  # [s]

pytestmark = pytest.mark.notebook


def _jupyter():
    try:
        import nbclient
        import nbformat
        from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
    except ImportError as error:
        pytest.fail(f"the notebook tests need nbclient, nbformat and ipykernel ({error}): "
                    f"pip install -e '.[test]'")
    return nbclient, nbformat, KernelSpecManager, NoSuchKernel


def _read(name):
    _, nbformat, _, _ = _jupyter()
    return nbformat.read(NOTEBOOK_DIR / name, as_version=4)


def test_the_notebooks_are_the_four_listed():
    assert sorted(path.name for path in NOTEBOOK_DIR.glob("*.ipynb")) == NOTEBOOKS


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_is_committed_without_outputs(name):
    notebook = _read(name)
    _, nbformat, _, _ = _jupyter()
    nbformat.validate(notebook)
    assert notebook.cells[0].cell_type == "markdown", f"{name} must open with a markdown cell"
    for index, cell in enumerate(notebook.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [], f"{name} cell {index} has outputs: clear them"
            assert cell.execution_count is None, f"{name} cell {index} has an execution count"
    assert set(notebook.metadata) <= {"kernelspec", "language_info"}, notebook.metadata
    assert notebook.metadata.kernelspec.name == "python3"


def test_python3_kernel_runs_this_interpreter():
    """The "python3" kernel spec that nbclient will start is this environment's (ipykernel,
    pip-installed, ships it in <prefix>/share/jupyter/kernels) or the native one."""
    _, _, KernelSpecManager, NoSuchKernel = _jupyter()
    try:
        spec = KernelSpecManager().get_kernel_spec("python3")
    except NoSuchKernel:
        pytest.fail("no 'python3' kernel spec: pip install ipykernel (or python -m ipykernel "
                    "install --sys-prefix)")
    command = spec.argv[0]
    assert command in {"python", "python3", f"python3.{sys.version_info.minor}"} \
        or Path(command).resolve() == Path(sys.executable).resolve(), \
        f"the 'python3' kernel runs {command!r} ({spec.resource_dir}), not {sys.executable}"


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """Every notebook run to the end in its shortened form, each in its own kernel and
    folder, the kernels at the same time (each spends seconds starting and importing):
    {name: the executed notebook, or the error its run raised}."""
    import asyncio
    import os

    nbclient, _, _, _ = _jupyter()
    notebooks = {name: _read(name) for name in NOTEBOOKS}
    clients = [nbclient.NotebookClient(
        notebook, timeout=CELL_TIMEOUT, kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path_factory.mktemp(name.split(".")[0]))}})
        for name, notebook in notebooks.items()]

    async def run_all():
        return await asyncio.gather(*(client.async_execute() for client in clients),
                                    return_exceptions=True)

    saved = os.environ.get("GEODEX_NOTEBOOK_SHORT")
    os.environ["GEODEX_NOTEBOOK_SHORT"] = "1"  # the kernels inherit the environment
    try:
        outcomes = asyncio.run(run_all())
    finally:
        if saved is None:
            del os.environ["GEODEX_NOTEBOOK_SHORT"]
        else:
            os.environ["GEODEX_NOTEBOOK_SHORT"] = saved
    return {name: notebooks[name] if outcome is None or not isinstance(outcome, BaseException)
            else outcome for name, outcome in zip(notebooks, outcomes)}


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs_shortened(name, executed):
    notebook = executed[name]
    if isinstance(notebook, BaseException):
        raise notebook  # CellExecutionError, naming the cell, on an error
    warned = [output.text for cell in notebook.cells for output in cell.get("outputs", [])
              if output.output_type == "stream" and output.name == "stderr"
              and re.search(r"\w+Warning: ", output.text)]
    assert not warned, f"{name} printed Python warnings: {warned}"
    if name == "02_grasp_in_meshcat.ipynb":
        _assert_embeds_the_recording(notebook)


def _assert_embeds_the_recording(notebook):
    """The executed notebook's output holds the Meshcat page itself, in an iframe's srcdoc
    (no file, no server: it is there once the kernel has stopped), with the recording."""
    pages = [output.data["text/html"] for cell in notebook.cells
             for output in cell.get("outputs", []) if "text/html" in output.get("data", {})]
    frames = [match for page in pages for match in re.findall(r'<iframe srcdoc="([^"]*)"', page)]
    assert len(frames) == 1, f"{len(frames)} iframes with a srcdoc in the outputs"
    page = html.unescape(frames[0])
    assert page.lstrip().startswith("<!DOCTYPE html>") and "<title>Drake MeshCat</title>" in page
    assert "set_animation" in page  # the run's recording, not only the last frame
    assert len(page) > 500_000, len(page)  # the viewer's script is inlined
