"""A command's figures drawn together in forked workers are the figures drawn one by one here."""
import multiprocessing

import numpy as np
import pytest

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


def test_a_workers_exception_reaches_the_command_and_closing_leaves_no_process(tmp_path, monkeypatch):
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    drawing = Drawing().start()
    t = np.arange(40) * 0.0025
    drawing.add("plot_trial", tmp_path / "drawn.png", t, np.zeros((40, 2)), np.zeros((40, 2)), "drawn")
    drawing.add("no_such_plot", tmp_path / "never.png")
    with pytest.raises(AttributeError, match="no_such_plot"):
        drawing.draw()
    assert list(drawing.map(len, ["ab", "abc", "a"])) == [2, 3, 1]      # the workers go on after it
    server = drawing._pool._server
    drawing.close()
    assert server.exitcode == 0                 # it ended its pool itself: no worker is left behind
    assert not multiprocessing.active_children()
    assert (tmp_path / "drawn.png").read_bytes()[:4] == b"\x89PNG" and not (tmp_path / "never.png").exists()
