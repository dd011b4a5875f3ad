"""``render_mode="rgb_array"``: a frame of the live run, drawn by the animation's own picture
(:mod:`atnp_sumo.output.animation`: the population and road backdrop drawn once, the taxis and
the encounters of the last 30 s blitted over it)."""

from __future__ import annotations

import numpy as np

from atnp_sumo.output.airstates import taxi_states
from atnp_sumo.output.fcd import sumo_angle_deg

_NONE_YET = {"time_s": [], "kind": [], "x_m": [], "y_m": []}


class _LiveFleet:
    """What the picture reads of a playback (ids, x, y, angle, state), from the live world."""

    def __init__(self, ids: list[str]):
        self.ids = ids

    def update(self, air_run, held: np.ndarray) -> None:
        f = air_run.world.fleet
        self.x, self.y = f.x, f.y
        self.angle = sumo_angle_deg(f.heading)
        self.state = taxi_states(f.flying, f.passenger, held)


class FrameRenderer:
    """One figure for the whole episode; :meth:`frame` returns ``(h, w, 3)`` uint8 RGB."""

    def __init__(self, scenario, table, dpi: int = 72):
        from atnp_sumo.experiments.plot import VIEW_PAD_M, region_backdrop
        from atnp_sumo.output import animation
        from atnp_sumo.output.plots import _pyplot

        backdrop = region_backdrop(scenario)
        region = backdrop.region
        view = []
        for values, extent in ((table.x, region.width_m), (table.y, region.height_m)):
            lo, hi = float(values.min()), float(values.max())
            view += [max(0.0, lo - VIEW_PAD_M), min(extent, hi + VIEW_PAD_M)]
        scene = animation.Scene(
            backdrop=backdrop, title=f"{scenario.name}: the air fleet (atnp_sumo.env)",
            view_m=tuple(view), vertiport_x=table.x, vertiport_y=table.y,
            vertiport_ids=list(table.ids), encounters=_NONE_YET)
        self._plt = _pyplot()
        self.fig = self._plt.figure(figsize=animation.figure_size(scene.view_m), dpi=dpi,
                                    layout="constrained")
        self.picture = animation._Picture(self.fig, scene, agents=scenario["air.agents"],
                                          flash_s=animation.FLASH_S)
        self.fleet = _LiveFleet([f"air{a}" for a in range(scenario["air.agents"])])
        self._shown = 0

    def frame(self, air_run, encounters: list, held: np.ndarray) -> np.ndarray:
        if len(encounters) != self._shown:
            t, kind, x, y = zip(*encounters, strict=True)
            self.picture.set_encounters({"time_s": t, "kind": kind, "x_m": x, "y_m": y})
            self._shown = len(encounters)
        self.fleet.update(air_run, held)
        rgba = self.picture.render(air_run.t, self.fleet)
        return np.array(rgba[:, :, :3])  # a copy: the canvas's buffer changes with the next

    def close(self) -> None:
        self._plt.close(self.fig)
