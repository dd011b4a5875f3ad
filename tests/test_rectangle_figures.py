"""Figures: a region that is not square (a user's own network) and the run's clock of day."""

from __future__ import annotations


def test_the_density_figure_draws_a_rectangular_region(tmp_path):
    # a 6 km wide, 12 km tall region: the land mask has twice as many rows as columns
    import numpy as np

    from atnp_sumo.experiments.plot import animation_view, track_view
    from atnp_sumo.output.plots import plot_density_panels

    mask = np.zeros((120, 60), bool)
    mask[:, :30] = True
    grid = np.zeros((2, 120, 60))
    grid[:, 60, 30] = 1.0
    path = tmp_path / "density.png"
    plot_density_panels(path, grid, extent_m=(0.0, 6000.0, 0.0, 12000.0),
                        panel_titles=["a", "b"], title="t", vertiport_x=[1000.0],
                        vertiport_y=[11000.0], agents_xy=np.array([[3000.0], [6000.0]]),
                        predicted_xy=[np.zeros((2, 0)), np.zeros((2, 0))], land_mask=mask,
                        region_side_m=6000.0)
    assert path.stat().st_size > 0

    class Ports:
        x, y = np.array([500.0]), np.array([11_500.0])

    class Record:
        x, y = np.array([5_000.0]), np.array([200.0])

    # the views reach the region's full height, not its width
    assert track_view(Ports, Record, 6000.0, 12_000.0)[3] == 12_000.0
    assert animation_view(Ports, Record.x, Record.y, 6000.0, 12_000.0)[3] >= 12_000.0


def test_pad_occupancy_shows_the_runs_clock_of_day(tmp_path, monkeypatch):
    import numpy as np

    from atnp_sumo.output import plots

    drawn = {}
    monkeypatch.setattr(plots, "_save_atomic", lambda fig, path, **kw: drawn.setdefault("f", fig))
    plots.plot_pad_occupancy(tmp_path / "p.png", title="t", times_s=np.array([0.0, 1800, 3600]),
                             occupancy=np.array([[0, 1, 0]]), vertiport_ids=["vp0"], pads=2,
                             start_hour=7.0)
    ax = drawn["f"].axes[0]
    assert abs(ax.dataLim.x0 - 7.0) < 1e-9 and abs(ax.dataLim.x1 - 8.0) < 1e-9
    assert "time of day" in ax.get_xlabel()
