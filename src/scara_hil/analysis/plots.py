"""Figures like the paper's 4–7: error over a trial, and convergence across trials.

Each function draws on a matplotlib Figure of its own (not pyplot's global state), writes it to
`path` as PNG (unless path is None) and returns it: a notebook shows it, a script or the loop's
worker thread can ignore it, and nobody's backend is changed.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from . import summary as S


def plot_trial(path: Path | None, t, error, torque, title: str) -> Figure:
    """Joint errors and applied torques over one trial (the paper's figures 4, 5 and 6)."""
    fig = Figure(figsize=(10, 6))
    axes = fig.subplots(2, 2, sharex=True)
    for j in range(2):
        axes[0, j].plot(t, np.degrees(error[:, j]), lw=1)
        axes[0, j].set_ylabel(f"e{j + 1} (deg)")
        _title(axes[0, j], f"joint {j + 1}")
        axes[1, j].plot(t, torque[:, j], lw=1, color="C1")
        axes[1, j].set_ylabel(f"τ{j + 1} (N·m)")
        axes[1, j].set_xlabel("time (s)")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
    fig.suptitle(title)
    _margins(fig, hspace=0.12)
    return _saved(fig, path)


def plot_tracking(path: Path | None, trials: dict[str, tuple], title: str) -> Figure:
    """Reference against measured joint position over whole trials: one row per trial (label →
    (t, q_d, q), positions in rad, shape (n, 2)), one column per joint, drawn in degrees."""
    fig = Figure(figsize=(10, 0.6 + 3 * len(trials)))
    axes = fig.subplots(len(trials), 2, sharex=True, squeeze=False)
    for row, (label, (t, reference, measured)) in zip(axes, trials.items()):
        for j, ax in enumerate(row):
            ax.plot(t, np.degrees(measured[:, j]), lw=1.5, color="C0", label="measured q")
            ax.plot(t, np.degrees(reference[:, j]), "k--", lw=1, label="reference q_d")
            worst = np.degrees(np.max(np.abs(reference[:, j] - measured[:, j])))
            _title(ax, f"joint {j + 1}, {label}: max |q_d − q| = {worst:.3g} deg", fontsize=10)
            ax.set_ylabel(f"q{j + 1} (deg)")
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time in trial (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    _margins(fig, hspace=0.3)
    return _saved(fig, path)


def plot_errors(path: Path | None, t, errors: dict[str, np.ndarray | None], title: str) -> Figure:
    """Tracking error q_d − q over one trial, in degrees: a row per label (label → (n, 2) in rad;
    None: no trial to show, no row), each on its own scale, so that a learning law's thousandths
    of a degree show beside PD's degrees; a column per joint; each label in the colour its
    position gives it in the by-trial figures."""
    shown = [(i, label, error) for i, (label, error) in enumerate(errors.items()) if error is not None]
    fig = Figure(figsize=(10, 0.6 + 2.2 * len(shown)))
    axes = fig.subplots(len(shown), 2, sharex=True, squeeze=False)
    for row, (i, label, error) in zip(axes, shown):
        for j, ax in enumerate(row):
            e = np.degrees(error[:, j])
            ax.plot(t, e, lw=1, color=f"C{i % 10}")
            _title(ax, f"joint {j + 1}, {label}: RMS {np.sqrt(np.mean(e * e)):.3g}, max {np.max(np.abs(e)):.3g} deg",
                   fontsize=10)
            ax.set_ylabel(f"e{j + 1} (deg)")
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time in trial (s)")
    fig.suptitle(title)
    _margins(fig, hspace=0.35)
    return _saved(fig, path)


def plot_rms(path: Path | None, runs: dict[str, dict], title: str = "RMS error by trial") -> Figure:
    """RMS error against trial number, one line per run, log scale (joint 1 and joint 2)."""
    return _plot_by_trial(path, {label: np.degrees(S.rms_by_trial(s)) for label, s in runs.items()},
                          "RMS error (deg)", title)


def plot_hf_torque(path: Path | None, runs: dict[str, dict], cutoff_hz: float) -> Figure:
    """Commanded torque above the cutoff (vibration) against trial number; dashed: τ_o's part."""
    lines = {}
    for label, summary in runs.items():
        lines[label] = np.array([t["torque_hf_rms_nm"] for t in summary["trials"]])
        lines[f"{label}: τ_o"] = np.array([t["tau_o_hf_rms_nm"] for t in summary["trials"]])
    return _plot_by_trial(path, lines, f"RMS torque above {cutoff_hz:g} Hz (N·m)", "Torque vibration by trial")


def _plot_by_trial(path: Path | None, lines: dict[str, np.ndarray], ylabel: str, title: str) -> Figure:
    """One (trials, 2) figure per label against the trial number, log scale, one panel per joint;
    a "LABEL: τ_o" line dashed, in LABEL's colour."""
    fig = Figure(figsize=(10, 4))
    axes = fig.subplots(1, 2, sharex=True)
    colours: dict[str, str] = {}
    for label, values in lines.items():
        if len(values) == 0:        # a run stopped in its first trial: its colour is kept, no line
            colours.setdefault(label.removesuffix(": τ_o"), f"C{len(colours) % 10}")
            continue
        trials = np.arange(1, len(values) + 1)
        learned = label.endswith("τ_o")
        base = label.removesuffix(": τ_o") if learned else label
        colour = colours.setdefault(base, f"C{len(colours) % 10}")
        for j in range(2):
            axes[j].semilogy(trials, values[:, j], "--" if learned else "-", marker="" if learned else ".",
                             color=colour, label=label)
    for j in range(2):
        _title(axes[j], f"joint {j + 1}")
        axes[j].set_xlabel("trial")
        axes[j].set_ylabel(ylabel)
        axes[j].grid(alpha=0.3, which="both")
        if not axes[j].get_lines():
            axes[j].text(0.5, 0.5, "no trial finished", transform=axes[j].transAxes, ha="center")
    if not axes[0].get_lines():
        _margins(fig)
    elif len(lines) > 6:          # many runs (compare): the legend beside the panels, not over them
        fig.set_size_inches(12.5, 4)
        fig.legend(*axes[0].get_legend_handles_labels(), loc="center right", fontsize=8)
        _margins(fig, right=2.3)
    else:
        axes[0].legend(fontsize=8)
        _margins(fig)
    fig.suptitle(title)
    return _saved(fig, path)


def plot_envelope(path: Path | None, runs: dict[str, dict], period: float) -> Figure:
    """Max |z| per trial against the e^{−λt} envelope from trial 1 (the paper's figure 7)."""
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for i, (label, summary) in enumerate(runs.items()):
        z = S.max_z_by_trial(summary)
        trials = np.arange(1, len(z) + 1)
        ax.semilogy(trials, z, marker=".", color=f"C{i}", label=label)
        if summary["lambda"] > 0:
            ax.semilogy(trials, z[0] * np.exp(-summary["lambda"] * period * (trials - 1)), "--",
                        color=f"C{i}", lw=1, label=f"{label}: envelope")
    ax.set_xlabel("trial")
    ax.set_ylabel("max |z| (rad/s)")
    _title(ax, f"Exponential convergence for {len(runs)} λ" if len(runs) > 1 else "Exponential convergence")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    _margins(fig, top=0.4)
    return _saved(fig, path)


def plot_timing(path: Path | None, runs: dict[str, dict]) -> Figure:
    """The loop's wake-up latency (p99 and max) and overruns per trial, one colour per run."""
    fig = Figure(figsize=(10, 4))
    axes = fig.subplots(1, 2, sharex=True)
    for i, (label, summary) in enumerate(runs.items()):
        rows = [t for t in summary["trials"] if t.get("timing", {}).get("latency_us")]
        trials = [t["index"] for t in rows]
        axes[0].semilogy(trials, [t["timing"]["latency_us"]["p99"] for t in rows], color=f"C{i}",
                         label=f"{label}: p99")
        axes[0].semilogy(trials, [t["timing"]["latency_us"]["max"] for t in rows], ":", color=f"C{i}",
                         label=f"{label}: max")
        axes[1].plot(trials, [t["overruns"] for t in rows], ".-", color=f"C{i}", label=label)
    axes[0].set_ylabel("wake-up latency (µs)")
    axes[1].set_ylabel("overruns per trial")
    for ax in axes:
        ax.set_xlabel("trial")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle("Loop timing by trial")
    _margins(fig, top=0.45)
    return _saved(fig, path)


def plot_spectrum(path: Path | None, sample_period: float, torque, tau_o, cutoff_hz: float, title: str) -> Figure:
    """Amplitude spectrum of one trial's commanded torque and of its learned τ_o, per joint, with
    the cutoff above which torque counts as vibration (torque_hf_rms_nm)."""
    n = len(torque)
    freq = np.fft.rfftfreq(n, sample_period)
    fig = Figure(figsize=(10, 4))
    axes = fig.subplots(1, 2, sharex=True)
    for j in range(2):
        for signal, label, color in ((torque[:, j], "commanded τ", "C1"), (tau_o[:, j], "learned τ_o", "C2")):
            amplitude = np.abs(np.fft.rfft(signal)) * 2 / n
            axes[j].semilogy(freq[1:], np.maximum(amplitude[1:], 1e-6), lw=1, color=color, label=label)
        axes[j].axvline(cutoff_hz, color="k", ls="--", lw=0.8, label=f"{cutoff_hz:g} Hz")
        _title(axes[j], f"joint {j + 1}")
        axes[j].set_xlabel("frequency (Hz)")
        axes[j].set_ylabel("amplitude (N·m)")
        axes[j].grid(alpha=0.3, which="both")
    axes[0].legend()
    fig.suptitle(title)
    _margins(fig)
    return _saved(fig, path)


def plot_error_spectrum(path: Path | None, sample_period: float, errors: dict[str, np.ndarray | None],
                        title: str) -> Figure:
    """Amplitude spectrum of one trial's error per label ((M, 2) e in rad, drawn in degrees;
    None: none, its colour kept), per joint: which harmonics of the period each controller has
    learned away, and which not."""
    fig = Figure(figsize=(10, 4))
    axes = fig.subplots(1, 2, sharex=True)
    for i, (label, error) in enumerate(errors.items()):
        if error is None:
            continue
        n = len(error)
        freq = np.fft.rfftfreq(n, sample_period)
        for j in range(2):
            amplitude = np.abs(np.fft.rfft(np.degrees(error[:, j]))) * 2 / n
            axes[j].semilogy(freq[1:], np.maximum(amplitude[1:], 1e-9), lw=1, color=f"C{i}", label=label)
    for j in range(2):
        _title(axes[j], f"joint {j + 1}")
        axes[j].set_xlabel("frequency (Hz)")
        axes[j].set_ylabel("error amplitude (deg)")
        axes[j].grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    _margins(fig)
    return _saved(fig, path)


def plot_identification(path: Path | None, result, truth: np.ndarray | None, title: str) -> Figure:
    """`identify`'s fit: per joint the applied torque against Y θ̂ and what is left, and each
    base parameter's error against `truth` (the configuration's arm) with ±2 standard errors."""
    fig = Figure(figsize=(11, 7))
    grid = fig.add_gridspec(2, 2, height_ratios=(1.4, 1))
    for j in range(2):
        ax = fig.add_subplot(grid[0, j])
        ax.plot(result.t, result.torque[:, j], lw=1, label="applied τ (filtered)")
        ax.plot(result.t, result.predicted[:, j], lw=1, ls="--", label="Y θ̂ at the estimate")
        ax.plot(result.t, result.torque[:, j] - result.predicted[:, j], lw=0.8, color="C3", label="residual")
        ax.set_title(f"joint {j + 1}: residual RMS {result.residual_rms[j]:.3g} N·m")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("N·m")
        ax.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="upper center", ncols=3, bbox_to_anchor=(0.5, 0.955))
    ax = fig.add_subplot(grid[1, :])
    x = np.arange(len(result.estimate))
    if truth is not None:
        ax.bar(x, 100 * (result.estimate - truth) / np.abs(truth), yerr=200 * result.std_error / np.abs(truth),
               capsize=3, color="C0")
        ax.set_ylabel("error against the configuration\n(%, ±2 standard errors)")
    else:
        ax.bar(x, 100 * result.std_error / np.abs(result.estimate), color="C0")
        ax.set_ylabel("standard error (%)")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(x, result.names, rotation=12, fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return _saved(fig, path)


def _margins(fig: Figure, top: float = 0.75, bottom: float = 0.55, left: float = 1.05, right: float = 0.2,
             wspace: float = 0.38, hspace: float = 0.35) -> None:
    """Fixed margins in inches (a title line and a suptitle on top; at the left and bottom the
    widest tick labels, "−0.0075" or "9 × 10⁻¹", and an axis label) for the figures every command draws: tight_layout drew the whole
    figure once more to measure it, ~0.35 s of each figure's ~0.75 s."""
    width, height = fig.get_size_inches()
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height, top=1 - top / height,
                        wspace=wspace, hspace=hspace)


def _title(ax, text: str, **kwargs) -> None:
    """The title at the axes' top, placed once. Left to matplotlib it is placed again at every
    draw from the extent of the tick labels (~10 % of a figure's time), which in the figures
    with fixed margins (no ticks on top, no offset text under a centred title) leaves it there."""
    ax.set_title(text, y=1.0, **kwargs)


def _saved(fig: Figure, path: Path | None) -> Figure:
    """PNG at zlib's fastest level: ~10 % of a figure's time less than its default, for files
    ~15 % larger (a line plot compresses well at any level)."""
    if path is not None:
        fig.savefig(path, dpi=110, pil_kwargs={"compress_level": 1})
    return fig
