"""
Plotting shared by the offline study and the live demo (matplotlib, Agg backend).

Every figure has axis labels with units, a legend, and a title whose second
line states the set-up that produced it. Nothing here computes physics: the
callers pass the numbers to plot.
"""

import os
import textwrap
from typing import NamedTuple

import matplotlib
matplotlib.use('Agg')  # noqa: E402 no display on a build machine or in CI
from matplotlib import pyplot as plt, ticker, transforms  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ['AXES', 'CLOSED_LOOP_FILES', 'ClosedLoop', 'closed_loop_figures', 'line_plot',
           'polytope_sections', 'rotor_layout', 'Timeseries', 'timeseries_figures',
           'TIMESERIES_FILES']

AXES = ('x', 'y', 'z')
# Matplotlib's first three default colours, so axis x, y, z look the same everywhere.
AXIS_COLOURS = ('tab:blue', 'tab:orange', 'tab:green')
DPI = 100

# File names of the study's Figs. 2-5, written by both the study and the demo.
TIMESERIES_FILES = {
    'angular_velocity': 'timeseries_angular_velocity.png',
    'torque': 'timeseries_torque.png',
    'angular_acceleration': 'timeseries_angular_acceleration.png',
    'kinetic_energy': 'timeseries_kinetic_energy.png',
}


# The log argument of line_plot: the axes drawn logarithmic.
_LOG_AXES = {None: (False, False), 'x': (True, False), 'y': (False, True), 'both': (True, True)}


def line_plot(path, series, labels, setup=None, shade=None, legend_loc='best', log=None,
              xticks=None):
    """
    Write one figure of line series to path (PNG) and return path.

    series: a list of dicts with ``x``, ``y``, ``label`` and optional
    matplotlib keyword arguments (``color``, ``linestyle``, ``marker``).
    labels: (xlabel, ylabel, title). setup: a line stating the set-up, shown under the
    title. shade: optional (x_from, x_to, label) span drawn in grey (e.g. a disturbance
    window). legend_loc 'below' puts the legend under the axes, clear of the curves.
    log: the logarithmic axes, 'x' (a frequency response in dB), 'y' or 'both' (None:
    linear). xticks: values to mark (and label) on the x axis instead of the defaults.
    """
    xlabel, ylabel, title = labels
    if log not in _LOG_AXES:
        raise ValueError(f"log must be None, 'x', 'y' or 'both', got {log!r}")
    logx, logy = _LOG_AXES[log]
    fig, ax = plt.subplots(figsize=(7.0, 4.8))
    try:
        for s in series:
            style = {k: v for k, v in s.items() if k not in ('x', 'y', 'label')}
            ax.plot(s['x'], s['y'], label=s['label'], **style)
        if shade is not None:
            ax.axvspan(shade[0], shade[1], color='grey', alpha=0.3, label=shade[2])
        if logx or logy:
            if logx:
                ax.set_xscale('log')
            if logy:
                ax.set_yscale('log')
            ax.grid(True, which='both')
        else:
            ax.grid(True)
        if xticks is not None:
            ax.set_xticks(list(xticks), labels=[f'{x:g}' for x in xticks])
            ax.xaxis.set_minor_formatter(ticker.NullFormatter())
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=11, loc='center', pad=8 + 12 * _lines(setup))
        if setup is not None:
            ax.text(0.5, 1.01, _wrap(setup), transform=ax.transAxes, ha='center', va='bottom',
                    fontsize=8.5)
        if legend_loc == 'below':
            legend = ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.13), ncol=3,
                               fontsize=9)
            fig.tight_layout()
            _below_the_xlabel(fig, ax, legend)
        else:
            ax.legend(loc=legend_loc)
        fig.tight_layout()
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        fig.savefig(path, dpi=DPI)
    finally:
        plt.close(fig)
    return path


def _below_the_xlabel(fig, ax, legend, gap_in=0.06):
    """Anchor legend gap_in inches under ax's x label, however tall the axes are."""
    renderer = fig.canvas.get_renderer()
    # The x axis's own box: its tick labels and its label, not the legend.
    below = ax.xaxis.get_tightbbox(renderer)
    drop = (ax.get_window_extent(renderer).y0 - below.y0) / fig.dpi + gap_in
    # Inches below the axes' bottom edge: the label's distance does not scale with the axes.
    legend.set_bbox_to_anchor((0.5, 0.0), transform=ax.transAxes + transforms.ScaledTranslation(
        0.0, -drop, fig.dpi_scale_trans))


def _wrap(text, width=95):
    return '\n'.join(textwrap.fill(line, width) for line in text.split('\n'))


def _lines(text):
    return 0 if text is None else _wrap(text).count('\n') + 1


def _axes_series(t, values, symbol, suffix='', **style):
    return [dict(x=t, y=values[:, i], label=f'${symbol}_{a}${suffix}', color=AXIS_COLOURS[i],
                 **style) for i, a in enumerate(AXES)]


class Timeseries(NamedTuple):
    """
    The data of the study's Figs. 2-5: each (t, values), t in s, or None (not plotted).

    values of shape (n, 3), kinetic_energy's of shape (n,).
    """

    angular_velocity: tuple = None      # rad/s (Fig. 2)
    torque: tuple = None                # the applied torque, N m (Fig. 3)
    torque_cmd: tuple = None            # the commanded torque as published, N m (Fig. 3)
    angular_acceleration: tuple = None  # rad/s^2 (Fig. 4)
    kinetic_energy: tuple = None        # J (Fig. 5)


def timeseries_figures(out_dir, setup, data, energy_note='', xlabel='Time (s)'):
    """
    Write the study's Figs. 2-5 into out_dir and return {name: path} of those written.

    data: a :class:`Timeseries`; Fig. 3 shows torque and torque_cmd (either or both). A
    figure with no data is not written. setup is the set-up line under each title;
    energy_note is added to Fig. 5's title; xlabel names the time axis.
    """
    angular_velocity, torque, torque_cmd, angular_acceleration, kinetic_energy = data
    written = {}
    path = {k: os.path.join(out_dir, v) for k, v in TIMESERIES_FILES.items()}
    if angular_velocity is not None:
        t, w = angular_velocity
        written['angular_velocity'] = line_plot(
            path['angular_velocity'], _axes_series(t, w, r'\omega'),
            (xlabel, 'Angular velocity (rad/s)',
             'Fig. 2 Time evolution of angular velocity components'), setup, legend_loc='below')
    if torque is not None or torque_cmd is not None:
        series = []
        if torque is not None:
            series += _axes_series(*torque, r'\tau', ' applied')
        if torque_cmd is not None:
            series += _axes_series(*torque_cmd, r'\tau', ' commanded',
                                   linestyle='--' if torque is not None else '-')
        written['torque'] = line_plot(
            path['torque'], series,
            (xlabel, 'Torque (N m)', 'Fig. 3 Control torques as a function of time'), setup,
            legend_loc='below')
    if angular_acceleration is not None:
        t, a = angular_acceleration
        written['angular_acceleration'] = line_plot(
            path['angular_acceleration'], _axes_series(t, a, r'\dot{\omega}'),
            (xlabel, 'Angular acceleration (rad/s$^2$)',
             'Fig. 4 Angular acceleration components versus time'), setup, legend_loc='below')
    if kinetic_energy is not None:
        t, e = kinetic_energy
        written['kinetic_energy'] = line_plot(
            path['kinetic_energy'],
            [{'x': t, 'y': e, 'label': '$E = \\frac{1}{2}\\sum J_i \\omega_i^2$',
              'color': 'tab:purple'}],
            (xlabel, 'Kinetic energy (J)',
             'Fig. 5 Rotational kinetic energy over time' + energy_note), setup,
            legend_loc='below')
    return written


# File names of the closed-loop step-response figures, written by the study and the demo.
CLOSED_LOOP_FILES = {
    'attitude': 'closed_loop_attitude.png',
    'rates': 'closed_loop_rates.png',
    'torque': 'closed_loop_torque.png',
}
EULER = ('roll', 'pitch', 'yaw')


class ClosedLoop(NamedTuple):
    """
    The data of the closed-loop step-response figures (None: not plotted).

    euler_setpoint (m, 3) is on t or on its own time axis (a (t, values) pair), and so
    is rate_command; torque is a (t, values) pair.
    """

    t: np.ndarray                     # s
    euler: np.ndarray                 # (n, 3) roll, pitch, yaw in rad
    euler_setpoint: object = None     # rad
    rates: np.ndarray = None          # (n, 3) rad/s
    rate_command: object = None       # the rate setpoint the rate loop followed, rad/s
    torque: tuple = None              # N m
    max_torque: tuple = None          # 3 limits, N m, drawn as dotted lines


def closed_loop_figures(out_dir, setup, data, xlabel='Time (s)'):
    """
    Write the closed-loop step-response figures into out_dir; return {name: path} written.

    data: a :class:`ClosedLoop`. Angles are plotted in degrees. A figure whose data is
    None is not written.
    """
    t, euler, euler_setpoint, rates, rate_command, torque, max_torque = data
    written = {}
    path = {k: os.path.join(out_dir, v) for k, v in CLOSED_LOOP_FILES.items()}

    def pair(values):
        return values if isinstance(values, tuple) else (t, values)
    series = [{'x': t, 'y': np.degrees(euler[:, i]), 'label': EULER[i],
               'color': AXIS_COLOURS[i]} for i in range(3)]
    if euler_setpoint is not None:
        ts, sp = pair(euler_setpoint)
        series += [{'x': ts, 'y': np.degrees(sp[:, i]), 'label': f'{EULER[i]} setpoint',
                    'color': AXIS_COLOURS[i], 'linestyle': '--', 'drawstyle': 'steps-post'}
                   for i in range(3)]
    written['attitude'] = line_plot(
        path['attitude'], series,
        (xlabel, 'Euler angle (deg)', 'Closed loop: attitude against its setpoint'), setup,
        legend_loc='below')
    if rates is not None:
        series = _axes_series(t, rates, r'\omega')
        if rate_command is not None:
            tr, cmd = pair(rate_command)
            series += _axes_series(tr, cmd, r'\omega', ' setpoint', linestyle='--')
        written['rates'] = line_plot(
            path['rates'], series,
            (xlabel, 'Angular velocity (rad/s)', 'Closed loop: body rates and the rate setpoints'),
            setup, legend_loc='below')
    if torque is not None:
        tt, tau = pair(torque)
        # Each command is held over its step (zero-order hold): drawn as steps.
        series = _axes_series(tt, tau, r'\tau', drawstyle='steps-post')
        if max_torque is not None:
            ends = [tt[0], tt[-1]]
            for i, limit in enumerate(max_torque):
                for sign in (1.0, -1.0):
                    series.append({'x': ends, 'y': [sign * limit] * 2,
                                   'color': AXIS_COLOURS[i], 'linestyle': ':',
                                   'label': (f'$\\pm$max_torque$_{AXES[i]}$' if sign > 0
                                             else '_nolegend_')})
        written['torque'] = line_plot(
            path['torque'], series,
            (xlabel, 'Torque command (N m)', 'Closed loop: torques and their saturation limits'),
            setup, legend_loc='below')
    return written


def rotor_layout(path, positions, spins, title, setup=None):
    """
    Write the top view of a rotor layout (PNG) to path and return path.

    positions: 4 (x, y) in m, body frame FLU (x forward drawn up, y left drawn left);
    spins: +1 CCW, -1 CW seen from above. Each rotor is drawn as a disc with its number
    and a curved arrow in its sense of rotation.
    """
    from matplotlib.patches import Circle, FancyArrowPatch
    fig, ax = plt.subplots(figsize=(5.6, 6.0))
    try:
        reach = max(max(abs(x), abs(y)) for x, y in positions)
        radius = 0.35 * reach
        for i, ((x, y), spin) in enumerate(zip(positions, spins)):
            # Drawn with y to the left: the plot's horizontal is -y, its vertical x.
            px, py = -y, x
            ax.plot([0.0, px], [0.0, py], color='grey', linewidth=3, zorder=1)
            colour = 'tab:blue' if spin > 0 else 'tab:red'
            ax.add_patch(Circle((px, py), radius, fill=False, color=colour, linewidth=2))
            ax.text(px, py, str(i + 1), ha='center', va='center', fontsize=16,
                    fontweight='bold')
            start = (px + radius * 0.75, py)
            end = (px, py + radius * 0.75) if spin > 0 else (px, py - radius * 0.75)
            ax.add_patch(FancyArrowPatch(start, end, connectionstyle=(
                'arc3,rad=0.45' if spin > 0 else 'arc3,rad=-0.45'), arrowstyle='-|>',
                mutation_scale=14, color=colour))
            ax.text(px, py - 1.25 * radius, 'CCW' if spin > 0 else 'CW', ha='center',
                    va='top', color=colour, fontsize=10)
        arrow = 0.6 * reach
        ax.annotate('', xy=(0.0, arrow), xytext=(0.0, 0.0),
                    arrowprops={'arrowstyle': '-|>', 'color': 'black'})
        ax.annotate('', xy=(-arrow, 0.0), xytext=(0.0, 0.0),
                    arrowprops={'arrowstyle': '-|>', 'color': 'black'})
        ax.text(0.05 * reach, arrow, 'x (forward)', va='center')
        ax.text(-arrow, 0.08 * reach, 'y (left)', ha='center')
        ax.set_aspect('equal')
        limit = reach + 1.6 * radius
        ax.set_xlim(-limit, limit)
        ax.set_ylim(-limit, limit)
        ax.set_xticks([])
        ax.set_yticks([])
        lines = 0 if setup is None else _wrap(setup, 70).count('\n') + 1
        ax.set_title(title, fontsize=11, pad=8 + 12 * lines)
        if setup is not None:
            ax.text(0.5, 1.01, _wrap(setup, 70), transform=ax.transAxes, ha='center',
                    va='bottom', fontsize=8.5)
        fig.tight_layout()
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        fig.savefig(path, dpi=DPI)
    finally:
        plt.close(fig)
    return path


def polytope_sections(path, sections, box, title, setup=None):
    """
    Write plane sections of a torque polytope against a box (PNG) to path; return path.

    sections: a list of (label of the horizontal axis, label of the vertical axis,
    [(name, xs, ys, style)] closed curves in N m); box: per-axis half widths (N m) drawn
    as the rectangle of the section's two axes, given as (bx, by) per section.
    """
    fig, axes = plt.subplots(1, len(sections), figsize=(5.0 * len(sections), 5.6))
    try:
        for ax, (xlabel, ylabel, curves), (bx, by) in zip(np.atleast_1d(axes), sections, box):
            for name, xs, ys, style in curves:
                ax.plot(np.append(xs, xs[0]), np.append(ys, ys[0]), label=name, **style)
            ax.plot([-bx, bx, bx, -bx, -bx], [-by, -by, by, by, -by], color='black',
                    linestyle='--', label="the seed's box ($\\pm$max_torque)")
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.grid(True)
            ax.set_aspect('auto')
            ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.13), fontsize=8)
        fig.suptitle(title + ('' if setup is None else '\n' + _wrap(setup, 150)), fontsize=10)
        fig.tight_layout()
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        fig.savefig(path, dpi=DPI)
    finally:
        plt.close(fig)
    return path
