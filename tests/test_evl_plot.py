"""``twin evl-plot``: the Fig. 5 picture from recorded episodes, through the real CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from cli.main import main
from twin.recording import episode_filename, write_episode

EXTENT = [[-0.25, 0.25], [-0.25, 0.25]]
META = {"board": "open", "board_extent": EXTENT, "control_timestep": 0.05}


def record(folder: Path, episodes: int = 3, meta: dict | None = None) -> Path:
    rng = np.random.default_rng(0)
    meta = META if meta is None else meta
    for k in range(episodes):
        walk = np.cumsum(rng.normal(0.0, 0.005, (200, 2)), axis=0) + (-0.1, 0.05)
        positions = np.clip(walk, -0.25, 0.25)
        series = {"t": 0.05 * np.arange(200), "ball_position": positions}
        write_episode(folder / episode_filename(k), series, meta)
    return folder


@pytest.mark.parametrize("method", ["evl", "bayes"])
@pytest.mark.slow
def test_evl_plot_draws_a_non_trivial_png(tmp_path, capsys, method):
    folder = record(tmp_path / "recording")
    out = tmp_path / "fig5.png"
    argv = ["evl-plot", str(folder), "--out", str(out), "--method", method, "--grid", "24"]
    assert main(argv) == 0
    image = imread(out)
    assert image.shape[0] > 200 and image.shape[1] > 200
    assert image[..., :3].std() > 0.05
    assert "3 episodes" in capsys.readouterr().out


def test_evl_plot_of_a_folder_without_episodes_fails_in_one_line(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["evl-plot", str(tmp_path / "empty"), "--out", str(tmp_path / "x.png")]) == 2
    error = capsys.readouterr().err
    assert "no episode_*.npz files" in error and len(error.strip().splitlines()) == 1


def test_evl_plot_needs_the_board_extent_in_the_meta(tmp_path, capsys):
    without_extent = {k: v for k, v in META.items() if k != "board_extent"}
    folder = record(tmp_path / "recording", episodes=1, meta=without_extent)
    assert main(["evl-plot", str(folder), "--out", str(tmp_path / "x.png")]) == 2
    assert "board_extent" in capsys.readouterr().err


def test_evl_plot_refuses_a_grid_of_size_zero(tmp_path, capsys):
    folder = record(tmp_path / "recording", episodes=1)
    with pytest.raises(SystemExit) as exit_info:
        main(["evl-plot", str(folder), "--out", str(tmp_path / "x.png"), "--grid", "0"])
    assert exit_info.value.code == 2
    assert "expected an integer in 2..512, got 0" in capsys.readouterr().err


def test_evl_plot_centres_the_prior_on_the_recording_s_ball_start_as_a_session_does(tmp_path):
    from cli.commands.evl_plot import reward_from_recordings

    folder = record(tmp_path / "recording", episodes=1, meta={**META, "ball_start": [0.15, -0.1]})
    reward, _ = reward_from_recordings(folder, "evl", (50, 50))
    i, j = np.unravel_index(np.argmax(reward.prior), reward.prior.shape)
    assert abs(reward.grid.x_centers[i] - 0.15) <= 0.01 and abs(reward.grid.y_centers[j] + 0.1) <= 0.01


@pytest.mark.slow
def test_evl_plot_s_reward_scale_fits_the_data_in_viridis_and_no_title_runs_into_a_colour_bar(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    import learning.study.update_figure

    saved = {}
    savefig = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda self, path, **kw: (saved.setdefault("fig", self), savefig(self, path, **kw)))
    folder = record(tmp_path / "recording", episodes=2, meta={**META, "ball_start": [0.0, 0.0]})
    assert main(["evl-plot", str(folder), "--out", str(tmp_path / "f.png"), "--grid", "24"]) == 0
    fig = saved["fig"]
    reward_images = [ax.images[0] for ax in fig.axes if ax.images and ax.get_title().startswith("V")]
    assert len(reward_images) == 2
    for image in reward_images:
        values = image.get_array()
        assert image.norm.vmin == pytest.approx(float(values.min()))
        assert image.norm.vmax == pytest.approx(float(values.max()))
        assert image.get_cmap().name == "viridis"
    learner = [ax.images[0] for ax in fig.axes if ax.images and ax.get_title().startswith("What the learner")]
    assert len(learner) == 1 and learner[0].get_cmap().name == "viridis"
    assert (learner[0].norm.vmin, learner[0].norm.vmax) == (0.0, 1.0)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)  # the constrained layout as saved
    titled = [ax for ax in fig.axes if ax.get_title()]
    colour_bars = [ax for ax in fig.axes if not ax.get_title() and ax.get_ylabel()]
    for ax in titled:
        box = ax.title.get_window_extent(renderer)
        for bar in colour_bars:
            assert not box.overlaps(bar.get_window_extent(renderer)), f"{ax.get_title()!r} runs into a colour bar"
    bars = [ax.get_ylabel() for ax in fig.axes if not ax.get_title() and ax.get_ylabel()]
    assert learning.study.update_figure.REWARD_LABEL in bars and learning.study.update_figure.PROBABILITY_LABEL in bars
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert legends and {t.get_text() for t in legends[0].get_texts()} >= {"last episode", "ball start (prior centre)"}
