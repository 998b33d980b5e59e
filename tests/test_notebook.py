"""examples/notebook.ipynb runs top to bottom (nbclient) and shows the HTML summaries."""

from __future__ import annotations

from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.slow
def test_notebook_runs_and_shows_summaries(monkeypatch):
    # The kernel inherits the environment: CI's MPLBACKEND=Agg would replace the notebook's
    # inline backend, and no figure would be shown.
    monkeypatch.delenv("MPLBACKEND", raising=False)
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    notebook = nbformat.read(EXAMPLES / "notebook.ipynb", as_version=4)
    client = nbclient.NotebookClient(notebook, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(EXAMPLES)}})
    client.execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code"
               for o in cell.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    html = [o["data"]["text/html"] for o in outputs
            if o.output_type in ("execute_result", "display_data") and "text/html" in o["data"]]
    assert len(html) == 2  # the scenario and the result
    assert "Scenario urban-1km" in html[0] and "1 MHz" in html[0] and "data:image/png" in html[0]
    assert "Result of nlp" in html[1] and "Gbit" in html[1] and "Mbit/s" in html[1]
    images = [o for o in outputs if "data" in o and "image/png" in o["data"]]
    assert images, "the rates figure should be inline"
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "throughput 9.997 Gbit" in text and "throughput loss" in text
