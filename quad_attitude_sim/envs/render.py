"""
The envs' ``rgb_array`` frames: the body's axes (solid) and the setpoint's (dashed).

Drawn with matplotlib's Agg canvas, imported only when a frame is first drawn.
"""

import math

import numpy as np

__all__ = ['Renderer', 'frame']


class Renderer:
    """Draws the body axes (solid) and the setpoint's axes (dashed) with matplotlib (Agg)."""

    def __init__(self, size_px=320):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        self.figure = Figure(figsize=(size_px / 80, size_px / 80), dpi=80)
        self.canvas = FigureCanvasAgg(self.figure)
        axes = self.figure.add_axes((0, 0, 1, 1))
        axes.set_xlim(-1.3, 1.3)
        axes.set_ylim(-1.3, 1.3)
        axes.set_aspect('equal')
        axes.axis('off')
        colours = ('tab:red', 'tab:green', 'tab:blue')
        self.body = [axes.plot([], [], color=c, lw=3)[0] for c in colours]
        self.target = [axes.plot([], [], color=c, lw=1.5, ls='--', alpha=0.6)[0]
                       for c in colours]
        self.text = axes.text(-1.25, -1.25, '', fontsize=8)

    @staticmethod
    def _project(points):
        # An isometric view of world x, y, z (z up) onto the image plane.
        x, y, z = points
        return (x - y) * math.sqrt(0.5), z - (x + y) * 0.4

    @staticmethod
    def _axes_of(q):
        x, y, z, w = q
        return np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)],
            [2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w)],
            [2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)]])

    def draw(self, orientation, setpoint, caption):
        for lines, q in ((self.body, orientation), (self.target, setpoint)):
            for line, axis in zip(lines, self._axes_of(q)):
                u, v = self._project(axis)
                line.set_data([0.0, u], [0.0, v])
        self.text.set_text(caption)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def frame(renderer, fleet, i, step_size):
    """Return the image of vehicle i of an env's fleet (H, W, 3 uint8), with t and its error."""
    q, r = fleet.orientation[:, i], fleet.setpoint[:, i]
    error = np.linalg.norm(fleet.obs[i, :3].astype(float))
    angle = 2.0 * math.asin(min(1.0, error / 2.0))
    return renderer.draw(q, r, f't = {fleet.steps[i] * step_size:.3f} s, '
                               f'error {math.degrees(angle):.1f} deg')
