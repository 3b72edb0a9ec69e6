"""The outputs of a fit: ``fitted_plant.toml``, ``fit_summary.json``, ``fit_report.md``
and the figures in ``figures/``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pneuma_gym.fitting import figures
from pneuma_gym.fitting.statistics import (
    CORRELATION_LIMIT,
    IDENTIFIABLE_REL,
    MISMATCH_RATIO,
    RESOLUTION_REL,
    Confidence,
)
from pneuma_gym.params import save
from tuning.fit_result import FitResult, LogFit, Suggestion


def _num(v: float) -> str:
    return f"{v:.5g}"


def _rms_rows(fits: tuple[LogFit, ...], sigma_um: float) -> list[str]:
    rows = []
    for f in fits:
        for ch, fitted in f.rms_fitted.items():
            unit = "um" if ch.endswith("_um") else "kPa"
            start = f.rms_start.get(ch, float("nan"))
            floor = f"{fitted / sigma_um:.2f}" if unit == "um" else "-"
            name = ch.replace("_um", "").replace("_kpa", "")
            rows.append(f"| {f.name} | {name} ({unit}) | "
                        f"{'failed' if f.failed_start else f'{start:.2f}'} | {fitted:.2f} | "
                        f"{floor} |")
    return rows


def lowering(res: FitResult) -> list[Suggestion]:
    """The probed parameters left out of the fit whose best probe lowers the cost by more
    than the band's height and 1 % of the cost (the margin of the convergence test: less
    is as good as the fitted plant, as far as the replay can tell), best first."""
    drop = max(res.confidence.band_rise, 0.01 * res.cost)
    return [g for g in res.suggestions if g.cost < res.cost - drop]


def profile_mark(conf: Confidence, i: int) -> str:
    """`` (profile)`` after a profile interval, `` (profile, to the bound)`` or
    `` (profile, to the bounds)`` where it runs to the fit's bound, naming the partners
    whose bounds end it; else empty."""
    if conf.profiled is None or not conf.profiled[i]:
        return ""
    assert conf.low_at_bound is not None and conf.high_at_bound is not None
    ends = int(conf.low_at_bound[i]) + int(conf.high_at_bound[i])
    mark = ("profile", "profile, to the bound", "profile, to the bounds")[ends]
    partners = conf.bounded_by[i] if i < len(conf.bounded_by) else ()
    if partners:
        mark += "; ends where " + ", ".join(f"`{n}`" for n in partners) + " reach their bounds"
    return f" ({mark})"


def warnings(res: FitResult) -> list[str]:
    """What a fit's reader must know before trusting its intervals, one sentence each
    (the report and the terminal print them): a fit that has not converged, residuals
    above MISMATCH_RATIO times the noise level (model mismatch)."""
    conf = res.confidence
    out = []
    if not conf.converged:
        out.append(f"the fit has not converged: a Gauss-Newton step would still lower the "
                   f"cost by {conf.predicted_drop:.3g} (jitter band {2 * conf.jitter:.3g}); "
                   "raise --budget (and resume with the same command). No parameter is "
                   "called identifiable until then.")
    if conf.mismatch:
        top = ", ".join(f"{g.name} (cost {g.cost:.4g})" for g in lowering(res)[:2])
        floor = ("" if conf.noise_floor == 1.0 else
                 f" (the loop's own noise floor, the fitted plant against its own noisy "
                 f"replays: {conf.noise_floor:.2f} times the noise level)")
        out.append(f"model mismatch: the fitted plant leaves residuals {conf.noise_ratio:.2f} "
                   f"times the noise level{floor}, more than {MISMATCH_RATIO:g} times what "
                   "a right model leaves: the model misses "
                   "something the logs show (or --position-sigma is set too low). The "
                   "intervals hold only if the model is right." +
                   (f" Left out of the fit and lowering the cost most: {top}." if top else ""))
    return out


def report(res: FitResult, command: str = "") -> str:
    """The markdown of ``fit_report.md``."""
    conf, space, cfg = res.confidence, res.space, res.config
    start = space.base_values()
    sigma_um = res.position_sigma * 1e6
    lines = [f"# Fit of `{cfg.plant}` to {', '.join(f'`{f.name}`' for f in res.fits)}", ""]
    if command:
        lines += ["Made by:", "", "```", command, "```", ""]
    mode = (f"open loop, restarted from the measured positions every {cfg.segment_s:g} s"
            if cfg.mode == "open-loop" and cfg.segment_s > 0 else
            "open loop, one free replay per log" if cfg.mode == "open-loop" else
            f"closed loop with the gains of `{cfg.gains}`")
    lines += [
        f"Replay: {mode}. Residual channels: {', '.join(cfg.channels)}; positions scaled "
        f"by a noise level of {sigma_um:.3g} um. Search: {cfg.optimizer}, "
        f"{res.n_evaluations} replays{', then least_squares' if res.polished else ''} "
        f"({res.wall_s:.1f} s). Cost (mean squared scaled residual; about 1 when only "
        f"sensor noise is left): start {res.start_cost:.4g}, fitted {res.cost:.4g}.", "",
        "## Fitted parameters", ""]
    lines += [f"**Warning:** {w}" for w in warnings(res)]
    if warnings(res):
        lines.append("")
    lines += [
        "95 % intervals: the linearised interval (cluster-robust, from a regression "
        "Jacobian) joined with the range of every candidate whose cost lies within the "
        f"cost's jitter band ({conf.band_size} candidates; jitter {conf.jitter:.3g}), and "
        f"never narrower than +-{RESOLUTION_REL:.0%} of the value (the resolution of a log "
        "replay, measured on synthetic logs of known plants), except for a parameter in a "
        f"valley (|correlation| above {CORRELATION_LIMIT:g}, marked \"(profile)\"): its "
        "interval is its profile interval, the values at which the cost, with the other "
        "fitted parameters re-optimised, stays within the band "
        f"({conf.profile_replays} replays); \"to the bound\" marks an end where the "
        "profiled cost never left the band before the fit's bound, so the logs give no "
        "edge there; an end where partners reach their bounds is where they can no longer "
        "compensate (wider --bounds for them would let the valley run further). "
        f"Identifiable: interval within {IDENTIFIABLE_REL:.0%} of the value, no "
        f"|correlation| above {CORRELATION_LIMIT:g}, a converged fit, and residuals within "
        f"{MISMATCH_RATIO:g} times what a right model leaves (the noise level; in closed "
        "loop the fitted plant's own noise floor) (else \"yes, if the model is right\"; "
        "docs/fitting.md).", "",
        "| parameter | unit | start | fitted | 95 % interval | +- % | identifiable |",
        "|---|---|---:|---:|---|---:|---|"]
    for i, name in enumerate(conf.names):
        rel = conf.half_width_rel[i]
        valley = profile_mark(conf, i)
        lines.append(f"| `{name}` | {space.parameters[i].unit} | {_num(start[i])} | "
                     f"{_num(conf.values[i])} | [{_num(conf.low[i])}, "
                     f"{_num(conf.high[i])}]{valley} | {100 * rel:.2f} | "
                     f"{conf.verdict(i)} |")
    lines += ["", "## Parameters not fitted", "",
              "Each declared parameter left out of the fit, moved alone at the fitted "
              "plant (probes at +-0.1 in z of its default bounds, the best few also at "
              "+-0.25 and +-0.5: a factor 1.12, 1.32, 1.73): those whose best probe "
              f"lowers the cost (fitted plant: {res.cost:.4g}) by more than the band "
              f"({conf.band_rise:.3g}) and 1 % of the cost, most first. A large drop "
              "names what the model "
              "misses; fit it too (with the others free, the cost falls further).", ""]
    if lowering(res):
        lines += ["| parameter | unit | in the fitted plant | best probe | replay cost |",
                  "|---|---|---:|---:|---:|"]
        lines += [f"| `{g.name}` | {g.unit} | {_num(g.start)} | {_num(g.value)} | "
                  f"{g.cost:.4g} |" for g in lowering(res)]
    else:
        lines.append("None: no parameter left out lowers the cost by that much when "
                     "moved alone.")
    pairs = [(conf.names[i], conf.names[j], conf.correlation[i, j])
             for i in range(len(conf.names)) for j in range(i + 1, len(conf.names))
             if abs(conf.correlation[i, j]) > CORRELATION_LIMIT]
    lines += ["", "## Correlations", ""]
    if pairs:
        lines += [f"**Warning:** the logs cannot tell apart `{a}` and `{b}` (r = {r:+.3f}): "
                  "fix one of them, or add a log that moves them differently."
                  for a, b, r in pairs] + [""]
    else:
        lines += [f"No two parameters correlate beyond |r| = {CORRELATION_LIMIT:g}.", ""]
    lines += ["| | " + " | ".join(f"{i + 1}" for i in range(len(conf.names))) + " |",
              "|---|" + "---:|" * len(conf.names)]
    for i, name in enumerate(conf.names):
        lines.append(f"| {i + 1} `{name}` | " + " | ".join(
            f"**{c:+.2f}**" if i != j and abs(c) > CORRELATION_LIMIT else f"{c:+.2f}"
            for j, c in enumerate(conf.correlation[i])) + " |")
    lines += ["", "## Residuals", "",
              "RMS of replayed minus measured, per log and channel; the last column in "
              f"units of the position noise level ({sigma_um:.3g} um).", "",
              "| log | channel | start plant | fitted plant | fitted / noise |",
              "|---|---|---:|---:|---:|"]
    lines += _rms_rows(res.fits, sigma_um)
    if res.validations:
        lines += ["", "### Validation (logs not used in the fit)", "",
                  "| log | channel | start plant | fitted plant | fitted / noise |",
                  "|---|---|---:|---:|---:|"]
        lines += _rms_rows(res.validations, sigma_um)
    if res.config.figures:
        lines += ["", "## Figures", "",
                  "![convergence](figures/convergence.png)", "",
                  "![correlation](figures/correlation.png)", ""]
        lines += [f"![{f.name}](figures/log_{f.name}.png)" for f in res.fits]
        lines += [f"![{f.name}](figures/validate_{f.name}.png)" for f in res.validations]
    lines += ["", "The fitted plant: `fitted_plant.toml` (usable as `--plant`, "
              "`gym.make(..., plant=...)` and `simulate(plant=...)`).", ""]
    return "\n".join(lines)


def _draw_figures(res: FitResult, fig_dir: Path, sigma_um: float) -> list[Path]:
    """The figures of a fit (convergence, correlation, each log's replay); their paths."""
    costs = np.array([r.cost for r in sorted(res.history, key=lambda r: r.number)])
    paths = [figures.convergence_figure(fig_dir / "convergence.png", costs, res.start_cost,
                                        res.cost),
             figures.correlation_figure(fig_dir / "correlation.png", res.confidence.names,
                                        res.confidence.correlation, CORRELATION_LIMIT)]
    for kind, group in (("log", res.fits), ("validate", res.validations)):
        for f in group:
            title = f"{'fitted on' if kind == 'log' else 'validated on'} {f.name}"
            paths.append(figures.trace_figure(fig_dir / f"{kind}_{f.name}.png", f.t, f.x,
                                              f.fitted, f.start, title, sigma_um))
    return paths


def write_outputs(res: FitResult, command: str = "") -> list[Path]:
    """Write a fit's outputs into ``res.run_dir``; returns their paths."""
    run_dir = Path(res.run_dir or res.config.out)
    fig_dir = run_dir / "figures"
    plant_path = run_dir / "fitted_plant.toml"
    save(res.plant, plant_path)
    summary = run_dir / "fit_summary.json"
    summary.write_text(json.dumps(res.summary(), indent=2) + "\n")
    sigma_um = res.position_sigma * 1e6
    paths = [plant_path, summary]
    if res.config.figures:
        fig_dir.mkdir(parents=True, exist_ok=True)
        paths += _draw_figures(res, fig_dir, sigma_um)
    md = run_dir / "fit_report.md"
    md.write_text(report(res, command))
    paths.append(md)
    return paths
