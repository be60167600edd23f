"""A command's figures drawn together in forked workers are the figures drawn one by one here."""
import numpy as np

from scara_hil.analysis.drawing import Drawing


def _figures(folder, workers, monkeypatch):
    monkeypatch.setattr("os.cpu_count", lambda: workers)
    t = np.arange(400) * 0.0025
    drawing = Drawing()
    for k in range(3):
        error = np.stack([np.sin(t * (k + 1)), np.cos(t * (k + 2))], axis=1) * 1e-3
        drawing.add("plot_trial", folder / f"trial_{k}.png", t, error, error * 1e4, f"trial {k}")
    drawing.draw()
    assert not drawing.jobs                       # drawn once: a second draw() writes nothing again
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_figures_drawn_by_forked_workers_equal_those_drawn_in_this_process(tmp_path, monkeypatch):
    (tmp_path / "forked").mkdir()
    (tmp_path / "here").mkdir()
    forked = _figures(tmp_path / "forked", 2, monkeypatch)
    here = _figures(tmp_path / "here", 1, monkeypatch)
    assert sorted(forked) == ["trial_0.png", "trial_1.png", "trial_2.png"]
    assert all(data.startswith(b"\x89PNG") for data in forked.values())
    assert forked == here
