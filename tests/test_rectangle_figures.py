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


def _backdrop():
    """The NYC region's frame with a made-up population and three roads: an arterial, a
    freeway and a bridge."""
    from types import SimpleNamespace

    import numpy as np

    from atnp_sumo.maps.regions import load_region
    from atnp_sumo.output.plots import Backdrop

    density = np.full((40, 40), 50.0)
    density[10:30, 10:30] = 5000.0
    population = SimpleNamespace(density_per_km2=lambda: density)
    road = np.array([[1000.0, 1000.0], [30_000.0, 1000.0]])
    return Backdrop(region=load_region("nyc"), population=population,
                    road_shapes=[road, road + 5000.0, road + 10_000.0],
                    road_types=np.array(["arterial", "freeway", "arterial"]),
                    crossing=np.array([False, False, True]))


def _drawn(monkeypatch):
    from atnp_sumo.output import plots

    drawn = {}
    monkeypatch.setattr(plots, "_save_atomic", lambda fig, path, **kw: drawn.setdefault("f", fig))
    return drawn


def test_the_track_figure_names_roads_and_crossings_in_its_legend(tmp_path, monkeypatch):
    import numpy as np

    from atnp_sumo.output import plots

    drawn = _drawn(monkeypatch)
    plots.plot_tracks(tmp_path / "t.png", _backdrop(), title="t", vertiport_x=[5000.0],
                      vertiport_y=[5000.0], vertiport_ids=["vp0"],
                      view_m=(0.0, 40_000.0, 0.0, 40_000.0), window_s=60.0,
                      window_xy=np.array([[9000.0], [9000.0]]),
                      now_xy=np.array([[9500.0], [9000.0]]), now_heading=np.array([0.0]),
                      landed_xy=np.zeros((2, 0)), landed_count=np.zeros(0), landed_label="x")
    legend = drawn["f"].axes[0].get_legend()
    labels = [text.get_text() for text in legend.get_texts()]
    assert {"arterial roads", "freeways", "bridges and tunnels", "vertiports"} <= set(labels)
    # a hairline road still shows a line in the legend
    roads = [h for h, label in zip(legend.legend_handles, labels, strict=True)
             if label == "arterial roads"]
    assert float(np.max(roads[0].get_linewidth())) >= 1.0


def test_the_door_map_colour_bar_leaves_the_latitude_labels_clear(tmp_path, monkeypatch):
    import numpy as np

    from atnp_sumo.output import plots

    drawn = _drawn(monkeypatch)
    plots.plot_door_map(tmp_path / "d.png", _backdrop(), title="t",
                        origin_x=np.array([5000.0, 20_000.0]),
                        origin_y=np.array([5000.0, 20_000.0]),
                        saved_s=np.array([-600.0, 300.0]), vertiport_x=[10_000.0],
                        vertiport_y=[10_000.0], vertiport_ids=["vp0"])
    fig = drawn["f"]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    latitudes = [label.get_window_extent(renderer)
                 for child in ax.child_axes for label in child.get_yticklabels()
                 if label.get_text().endswith("°")]
    assert latitudes  # the right edge carries latitude labels
    bars = [a.get_window_extent(renderer) for a in fig.axes if a.get_label() == "<colorbar>"]
    assert len(bars) == 2  # time saved, people per km²
    for bar in bars:
        for label in latitudes:
            assert not bar.overlaps(label), (bar, label)
