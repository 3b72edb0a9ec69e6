"""A 3-D view of the platform for ``render_mode`` ``rgb_array`` and ``human``.

Draws the three cylinders (base to rod end), the actual plate plane through the rod ends
(solid) and the demanded one (dashed). matplotlib is imported only when rendering.
``human`` shows the frames in a matplotlib window; without a display (a non-interactive
backend such as Agg) it warns once and draws nothing.
"""

from __future__ import annotations

import gymnasium as gym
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
        self._no_display = False

    def draw(self, legs: np.ndarray, demand: np.ndarray, title: str = "") -> np.ndarray | None:
        """Draw the platform.

        Parameters
        ----------
        legs, demand : array_like, shape (3,)
            Leg positions and leg demands, m.
        title : str

        Returns
        -------
        ndarray, shape (H, W, 3), uint8, or None
            The frame (``rgb_array``); None in ``human`` mode (shown in a window, or,
            without a display, nothing but a warning the first time).
        """
        if self.mode == "human" and not self._window_possible():
            return None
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

    def _window_possible(self) -> bool:
        """Whether ``human`` frames can be shown; warns once when not."""
        if self._no_display:
            return False
        if self._window is None and not interactive_backend():
            import matplotlib

            gym.logger.warn(
                f"render_mode='human' needs a display, but matplotlib's backend is "
                f"{matplotlib.get_backend()!r} (non-interactive): nothing is shown. Use "
                "render_mode='rgb_array' to get the frames, or an interactive backend.")
            self._no_display = True
            return False
        return True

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


def interactive_backend() -> bool:
    """Whether matplotlib's backend can show windows (False for Agg and other file
    backends, which matplotlib picks without a display)."""
    import matplotlib

    backend = str(matplotlib.get_backend())
    if backend.startswith("module://"):  # e.g. the Jupyter inline backend
        return True
    try:
        from matplotlib.backends import BackendFilter, backend_registry
    except ImportError:  # matplotlib < 3.9
        from matplotlib import rcsetup

        interactive = list(rcsetup.interactive_bk)
    else:
        interactive = backend_registry.list_builtin(BackendFilter.INTERACTIVE)
    return backend.lower() in {b.lower() for b in interactive}
