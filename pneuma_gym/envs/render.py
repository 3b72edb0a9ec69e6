"""A 3-D view of the platform for ``render_mode`` ``rgb_array`` and ``human``.

Draws the three cylinders (base to rod end), the actual plate plane through the rod ends
(solid) and the demanded one (dashed). matplotlib is imported only when rendering.
"""

from __future__ import annotations

import numpy as np

from pneuma_gym.params import PlantParams


class PlatformRenderer:
    """Renders leg positions (3,) m and leg demands (3,) m as an RGB array (H, W, 3)."""

    def __init__(self, params: PlantParams, mode: str, size: tuple[int, int] = (480, 480)):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.mode = mode
        self.radius = params.geometry.radius
        self.half = params.cylinder.half_stroke
        angles = np.deg2rad([0.0, 120.0, 240.0])  # A1 (r, 0, 0), A2, A3 as Table 2
        self.base = np.stack([self.radius * np.cos(angles), self.radius * np.sin(angles)], 1)
        self.fig = Figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(111, projection="3d")
        self._window = None

    def draw(self, legs: np.ndarray, demand: np.ndarray, title: str = "") -> np.ndarray | None:
        ax = self.ax
        ax.cla()
        zero = -self.half - 0.02  # cylinder bodies start below the retracted end
        heights = np.asarray(legs, dtype=float)
        for i in range(3):
            bx, by = self.base[i]
            ax.plot([bx, bx], [by, by], [zero, heights[i]], color="tab:gray", lw=6,
                    solid_capstyle="butt")
            ax.plot([bx, bx], [by, by], [zero, -self.half], color="k", lw=8)
        tri = np.vstack([self.base, self.base[:1]])
        for z, style, colour, label in ((heights, "-", "tab:blue", "actual"),
                                        (np.asarray(demand, float), "--", "tab:orange",
                                         "demand")):
            zz = np.append(z, z[0])
            ax.plot(tri[:, 0], tri[:, 1], zz, style, color=colour, lw=2, label=label)
        lim = self.radius * 1.2
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_zlim(zero, self.half + 0.01)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.legend(loc="upper left")
        ax.set_title(title)
        self.canvas.draw()
        rgb = np.asarray(self.canvas.buffer_rgba())[..., :3].copy()
        if self.mode == "human":
            self._show(rgb)
            return None
        return rgb

    def _show(self, rgb: np.ndarray) -> None:
        import matplotlib.pyplot as plt

        if self._window is None:
            plt.ion()
            fig, ax = plt.subplots()
            ax.axis("off")
            self._window = (fig, ax.imshow(rgb))
        else:
            self._window[1].set_data(rgb)
        self._window[0].canvas.draw_idle()
        plt.pause(0.001)

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
