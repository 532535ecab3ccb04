"""The `auv-mujoco` command line. Turns the library's exceptions into one line and an exit code.

Exit codes: 0 success, 1 a check failed, 2 bad input (also: a number beyond its key's range, an empty output
path, --out in use by another run, holding an earlier run without --overwrite, or not writable; a run that
would not fit in memory; an output that cannot be written while the command runs, e.g. a full disk: one line
naming the file, what was written kept), 3 the simulation diverged (what was recorded up to then is written),
4 an internal error (a bug: please report it with --debug output), 5 a follower's law raised, 128 + N stopped by
signal N: 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP (what was simulated is written, status "interrupted"). The exit
code is the run's whether or not anyone reads the output (a closed pipe: :class:`ClosedPipeSafe`). The run
directory is written as a whole (docs/run-directory.md).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "disable")

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130
EXIT_LAW_ERROR = 5
"""A follower's law (user code) raised while running; its traceback is printed and the record kept."""


class UsageError(Exception):
    """Bad command-line input (exit 2)."""


class ClosedPipeSafe:
    """stdout or stderr for the length of a command: a write or flush to a reader that has gone (``auv-mujoco
    check ... | head``) raises nothing, so the run goes on, its files are written and the exit code is the run's.

    On the first BrokenPipeError the stream's file descriptor is pointed at os.devnull, as Python's documentation
    advises (the signal module, "Note on SIGPIPE"): what is still buffered, and everything written after, goes
    there, and the flush at exit does not raise again.
    """

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.gone = False

    def write(self, text: str) -> int:
        if not self.gone:
            try:
                return self.stream.write(text)
            except BrokenPipeError:
                self._to_devnull()
        return len(text)

    def flush(self) -> None:
        if not self.gone:
            try:
                self.stream.flush()
            except BrokenPipeError:
                self._to_devnull()

    def _to_devnull(self) -> None:
        self.gone = True
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            try:
                os.dup2(devnull, self.stream.fileno())
            finally:
                os.close(devnull)
        except (OSError, ValueError, AttributeError):  # not a file descriptor (a test's capture): writes are dropped
            pass

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


# ----------------------------------------------------------------------------------------------- helpers
def _load(args: argparse.Namespace, *, controller: str | None = None):
    """The scenario of the command line, with its overrides; ``controller``: a law in place of ``--controller``
    (each of compare's)."""
    from auv_mujoco.scenario.load import load_scenario

    law = controller if controller is not None else getattr(args, "controller", None)
    scenario = load_scenario(args.scenario, controller=law)
    return scenario.with_overrides(
        duration_s=getattr(args, "duration", None),
        seed=getattr(args, "seed", None),
        logging_every=getattr(args, "every", None),
    )


def _default_out(scenario, suffix: str) -> Path:
    from auv_mujoco.sinks.run_dir import safe_name

    return Path("runs") / f"{safe_name(scenario.name)}-{suffix}"


def _say(args: argparse.Namespace, text: str = "") -> None:
    if not getattr(args, "quiet", False):
        print(text, flush=True)


def _progress(args: argparse.Namespace, scenario, label: str):
    if getattr(args, "quiet", False):
        return None
    from auv_mujoco.sinks.progress import ProgressLine

    return ProgressLine(label, scenario.simulation.control_period_s)


def _fmt(v: Any, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):  # undefined
        return "n/a"
    if isinstance(v, float):
        return f"{v:.4g}{(' ' + unit) if unit else ''}"
    return f"{v}{(' ' + unit) if unit else ''}"


SUMMARY_ROWS = (
    ("status", "status", ""),
    ("settle time", "settle_time_s", "s"),
    ("max hull distance after settling", "max_hull_distance_m", "m"),
    ("max target error after settling", "max_target_error_m", "m"),
    ("max ||z1||, steady state", "max_z1_norm", ""),
    ("max hull distance after transient", "max_hull_distance_after_transient_m", "m"),
    ("time with every follower inside", "all_inside_fraction", ""),
    ("peak ||tau||", "tau_peak_N", "N"),
    ("L2 norm of ||tau||", "tau_l2", "N s^0.5"),
    ("L2 norm of What_dot", "w_hat_dot_l2", ""),
    ("RMS f_hat - f, transient", "f_rms_error_transient", "N"),
    ("RMS f_hat - f, after transient", "f_rms_error_after_transient", "N"),
    ("peak ||tau_cmd|| (the law's command)", "tau_cmd_peak_N", "N"),
    ("thruster saturation fraction", "thrust_saturation_fraction", ""),
    ("thrust energy", "thrust_energy_J", "J"),
    ("wall time", "wall_time_s", "s"),
    ("real-time factor", "real_time_factor", "x"),
)
OPTIONAL_ROWS = frozenset({"tau_cmd_peak_N", "thrust_saturation_fraction", "thrust_energy_J"})
"""Rows shown only when some run has the metric (the thruster ones)."""


def summary_table(summaries: dict[str, dict[str, Any]]) -> str:
    """The summaries of several runs side by side, one column per run (its key), one row per SUMMARY_ROWS."""
    names = list(summaries)
    shown = [r for r in SUMMARY_ROWS
             if r[1] not in OPTIONAL_ROWS or any(summaries[n].get(r[1]) is not None for n in names)]
    w0 = max(len(r[0]) for r in shown)
    rows = [(label, [_fmt(summaries[n].get(key), unit) for n in names]) for label, key, unit in shown]
    cols = [max(12, len(n), *(len(cells[j]) for _, cells in rows)) for j, n in enumerate(names)]
    lines = [f"{'':<{w0}}  " + "  ".join(f"{n:>{c}}" for n, c in zip(names, cols, strict=True))]
    for label, cells in rows:
        lines.append(f"{label:<{w0}}  " + "  ".join(f"{v:>{c}}" for v, c in zip(cells, cols, strict=True)))
    return "\n".join(lines)


def ratio_table(ratios: dict[str, dict[str, Any]], reference: str, names: list[str]) -> str:
    """compare's ratios to the reference, one column per law in ``names``, one row per metric (n/a: undefined)."""
    keys = list(next(iter(ratios.values()))) if ratios else []
    head = f"ratio (law / {_law_title(reference)})"
    w0 = max(len(head), *(len(k) for k in keys))
    cols = [max(8, len(_law_title(n))) for n in names]
    lines = [f"{head:<{w0}}  " + "  ".join(f"{_law_title(n):>{c}}" for n, c in zip(names, cols, strict=True))]
    for k in keys:
        lines.append(f"{k:<{w0}}  " + "  ".join(f"{_fmt(ratios[n][k]):>{c}}" for n, c in zip(names, cols, strict=True)))
    return "\n".join(lines)


def _simulate_and_write(args: argparse.Namespace, scenario, dest: Path, *, stage, guard, rrd: Path | None,
                        spawn: bool, label: str, on_summary=None, live_url: str | None = None,
                        realtime: float | None = None):
    """Run one scenario and write its files into ``dest`` (inside the staging folder ``stage``).

    ``on_summary(result, summary, sink)`` runs before the recording is closed (the check events); ``live_url``
    streams the run to a served web viewer. Returns (result, summary); the caller commits the stage.
    """
    from auv_mujoco.apps.execute import simulate_into

    result, summary = simulate_into(scenario, dest, stage=stage, guard=guard, rrd=rrd, spawn=spawn,
                                    progress=_progress(args, scenario, label), quiet=getattr(args, "quiet", False),
                                    on_summary=on_summary, live_url=live_url, realtime=realtime)
    for line in (summary.get("network") or {}).get("warnings", ()):  # a follower cut off from every leader
        print(f"auv-mujoco: warning: {line} (metrics.json: network.isolated)", file=sys.stderr)
    return result, summary


def _status_exit(result, guard=None) -> int | None:
    from auv_mujoco.scenario.limits import terminal_safe

    if result.status == "diverged":
        print(f"auv-mujoco: {terminal_safe(str(result.error))} (recorded data kept)", file=sys.stderr)
        return EXIT_DIVERGED
    if result.status == "law-error":
        head, _, tb = str(result.error).partition("\n")
        print(f"auv-mujoco: {terminal_safe(head)} (recorded data kept)", file=sys.stderr)
        if tb:
            print(tb, file=sys.stderr)
        return EXIT_LAW_ERROR
    if result.status == "interrupted":
        print(f"auv-mujoco: {result.error} (recorded data kept)", file=sys.stderr)
        from auv_mujoco.apps.signals import exit_code

        return exit_code(guard.signum) if guard is not None and guard.signum is not None else EXIT_INTERRUPTED
    return None


def _rrd_path(args: argparse.Namespace, out_dir: Path) -> Path | None:
    if getattr(args, "no_rrd", False):
        return None
    return Path(args.rrd) if getattr(args, "rrd", None) is not None else out_dir / "recording.rrd"


def _prepare(args: argparse.Namespace, scenario, out_dir: Path, rrd: Path | None):
    """Checks before simulating (exit 2 at once): memory, --rrd, --junit, then the locked staging folder."""
    from auv_mujoco.loop.budget import check_run
    from auv_mujoco.sinks.run_dir import StagedRun, check_distinct_outputs, check_writable_file

    check_run(scenario, recording=rrd is not None)
    junit = getattr(args, "junit", None)
    report = getattr(args, "report", None)
    check_distinct_outputs(out_dir, {"--rrd": rrd if getattr(args, "rrd", None) is not None else None,
                                     "--junit": Path(junit) if junit is not None else None,
                                     "--report": Path(report) if report is not None else None})
    overwrite = getattr(args, "overwrite", False)
    if rrd is not None and getattr(args, "rrd", None) is not None:
        check_writable_file(rrd, "--rrd", overwrite=overwrite)
    if getattr(args, "junit", None) is not None:
        check_writable_file(Path(args.junit), "--junit")
    if report is not None:
        from auv_mujoco.apps.report import check_report_path

        check_report_path(Path(report), "--report")
    return StagedRun(out_dir, overwrite=overwrite)


def _realtime(args: argparse.Namespace) -> float | None:
    """run --realtime [FACTOR]: the pacing factor, or None; only with a live viewer (--serve or --spawn)."""
    if getattr(args, "realtime", None) is None:
        return None
    from auv_mujoco.sinks.pacing import check_factor

    if not (args.serve or args.spawn):
        raise UsageError("--realtime: paces a live view; use it with --serve (or --spawn)")
    return check_factor(args.realtime)


# ----------------------------------------------------------------------------------------------- commands
def cmd_run(args: argparse.Namespace) -> int:
    from auv_mujoco.apps.signals import SignalGuard

    viewer = None
    try:
        with SignalGuard() as guard:
            scenario = _load(args)
            realtime = _realtime(args)
            out_dir = Path(args.out) if args.out is not None else _default_out(scenario, scenario.controller.kind)
            rrd = _rrd_path(args, out_dir)
            with _prepare(args, scenario, out_dir, rrd) as stage:
                if args.serve:  # Rerun's web viewer, started before the run so that the browser follows it live
                    from auv_mujoco.sinks.web_viewer import announce, serve

                    viewer = serve(host=args.host, web_port=args.port, grpc_port=args.grpc_port)
                    print(announce(viewer, "the run live"), flush=True)
                _say(args, f"running {scenario.name} ({scenario.controller.kind}, "
                           f"{scenario.simulation.duration_s:g} s, seed {scenario.simulation.seed}) -> {out_dir}")
                result, summary = _simulate_and_write(
                    args, scenario, stage.path, stage=stage, guard=guard, rrd=rrd, spawn=args.spawn,
                    label=scenario.controller.kind, live_url=viewer.grpc_url if viewer is not None else None,
                    realtime=realtime)
                stage.commit()
            code = _status_exit(result, guard)
            _say(args, summary_table({scenario.controller.kind: summary}))
            _say(args, f"wrote {out_dir}/")
        # outside the guard: Ctrl-C while serving the finished run is an ordinary stop of the server
        if viewer is not None and result.status != "interrupted" and code is None:
            from auv_mujoco.sinks.web_viewer import serve_until_interrupted

            serve_until_interrupted(viewer, "the finished run")
    finally:
        if viewer is not None:
            viewer.stop()
    return EXIT_OK if code is None else code


def _junit(path: Path, scenario, results, summary: dict[str, Any]) -> None:
    import xml.etree.ElementTree as ET

    from auv_mujoco.sinks.run_dir import write_file_atomic

    suite = ET.Element("testsuite", name=f"auv-mujoco check {scenario.name}", tests=str(len(results)),
                       failures=str(sum(not r.passed for r in results)), time=f"{summary.get('wall_time_s', 0):.3f}")
    for r in results:
        case = ET.SubElement(suite, "testcase", classname=f"auv_mujoco.check.{scenario.name}", name=r.name)
        if not r.passed:
            fail = ET.SubElement(case, "failure", message=r.line())
            fail.text = r.line()
        out = ET.SubElement(case, "system-out")
        out.text = r.line()
    path.parent.mkdir(parents=True, exist_ok=True)
    write_file_atomic(path, ET.tostring(suite, encoding="unicode", xml_declaration=True))


def cmd_check(args: argparse.Namespace) -> int:
    from auv_mujoco.analysis.summary import evaluate_checks
    from auv_mujoco.apps.signals import SignalGuard

    with SignalGuard() as guard:
        scenario = _load(args)
        if not scenario.checks:
            raise UsageError(f"{scenario.source or scenario.name}: checks: the scenario has no [checks] bounds")
        out_dir = Path(args.out) if args.out is not None else _default_out(scenario, "check")
        rrd = _rrd_path(args, out_dir)
        checks: list = []

        def on_summary(result, summary, sink):
            checks.extend(evaluate_checks(summary, scenario.checks))
            if sink is not None:
                for c in checks:
                    sink.event(result.simulated_s, c.line(), "INFO" if c.passed else "ERROR")

        with _prepare(args, scenario, out_dir, rrd) as stage:
            _say(args, f"checking {scenario.name} ({scenario.controller.kind}, "
                       f"{scenario.simulation.duration_s:g} s, seed {scenario.simulation.seed}) -> {out_dir}")
            result, summary = _simulate_and_write(args, scenario, stage.path, stage=stage, guard=guard, rrd=rrd,
                                                  spawn=False, label="check", on_summary=on_summary)
            stage.commit()
        for c in checks:
            print(c.line())
        code = _status_exit(result, guard)
        failed = [c for c in checks if not c.passed]
        if code is None:
            print(f"{len(checks) - len(failed)} passed, {len(failed)} failed")
            code = EXIT_CHECK_FAILED if failed else EXIT_OK
        if args.junit is not None:
            try:
                _junit(Path(args.junit), scenario, checks, summary)
            except OSError as e:  # checked before the run; the disk may have changed since: keep the verdict
                print(f"auv-mujoco: error: --junit {args.junit}: cannot write: {e.strerror}", file=sys.stderr)
                return code if code != EXIT_OK else EXIT_BAD_INPUT
        if args.report is not None:  # written whatever the verdict: a failing check is when it is read
            return _check_report(args, out_dir, code)
    return code


def _check_report(args: argparse.Namespace, out_dir: Path, code: int) -> int:
    """check --report: the HTML report of the run directory just written; the exit code stays the verdict's
    (2 if the report cannot be written and every check passed, as for --junit)."""
    from auv_mujoco.apps.report import write_report
    from auv_mujoco.errors import ConfigError
    from auv_mujoco.scenario.limits import terminal_safe

    try:
        path, _ = write_report(out_dir, Path(args.report), option="--report")
    except ConfigError as e:  # checked before the run; the disk may have changed since: keep the verdict
        print(f"auv-mujoco: error: {terminal_safe(str(e).splitlines()[0])}", file=sys.stderr)
        return code if code != EXIT_OK else EXIT_BAD_INPUT
    except Exception as e:  # a bug making the report must not hide the verdict
        if args.debug:
            raise
        print(f"auv-mujoco: internal error: --report {args.report}: {type(e).__name__}: "
              f"{terminal_safe(str(e).splitlines()[0]) if str(e) else ''} (run with --debug for the traceback)",
              file=sys.stderr)
        return code if code != EXIT_OK else EXIT_INTERNAL
    _say(args, f"wrote {path}")
    return code


def _compare_laws(args: argparse.Namespace) -> tuple[list[tuple[str, str, Any]], str]:
    """The laws of ``compare``: (folder name, law as given, scenario under it) each, and the reference's name.

    Each law's scenario is the file loaded with that law in place of its own (``load_scenario(controller=)``):
    the file's law, when it is not among them, is never resolved.

    Raises:
        UsageError: a law named twice or unknown (``--controllers``), a reference not among them
            (``--reference``).
    """
    from auv_mujoco.analysis.summary import law_dir_names
    from auv_mujoco.errors import ConfigError
    from auv_mujoco.scenario.load import resolve_law

    kinds: list[str] = []
    for kind in (k.strip() for k in args.controllers):
        if not kind:
            raise UsageError("--controllers: an empty law name")
        if kind in kinds:
            raise UsageError(f"--controllers: {kind!r} is given twice (each law runs once)")
        kinds.append(kind)
    scenarios = []
    for kind in kinds:
        try:  # the registry resolves the name (a built-in, "pkg.mod:Class", "file.py:Class", an entry point)
            resolve_law(kind, key=f"--controllers {kind}")
        except ConfigError as e:
            raise UsageError(str(e)) from None
        scenarios.append(_load(args, controller=kind))
    names = law_dir_names(kinds)
    if args.reference is None:
        reference = names[0]
    elif args.reference.strip() in kinds:
        reference = names[kinds.index(args.reference.strip())]
    elif args.reference.strip() in names:
        reference = args.reference.strip()
    else:
        raise UsageError(f"--reference {args.reference}: not one of the laws given to --controllers "
                         f"({' '.join(kinds)})")
    return list(zip(names, kinds, scenarios, strict=True)), reference


def _law_title(name: str) -> str:
    return name.upper() if name in ("pndsc", "ndsc") else name


def cmd_compare(args: argparse.Namespace) -> int:
    from auv_mujoco.analysis.summary import comparison_document
    from auv_mujoco.apps.signals import SignalGuard
    from auv_mujoco.loop.budget import check_run
    from auv_mujoco.sinks.run_dir import StagedRun, write_json

    with SignalGuard() as guard:
        laws, reference = _compare_laws(args)
        base = laws[0][2]
        out_dir = Path(args.out) if args.out is not None else _default_out(base, "compare")
        results, summaries = {}, {}
        worst = None
        for _, _, sc in laws:  # every law's memory budget before the first run
            check_run(sc, recording=not args.no_rrd)
        figs: list[Path] = []
        doc = None
        with StagedRun(out_dir, overwrite=args.overwrite) as stage:
            for name, kind, sc in laws:
                if guard.stopped:
                    break
                _say(args, f"running {sc.name} with {kind} ({sc.simulation.duration_s:g} s, seed {sc.simulation.seed})")
                dest = stage.path / name
                rrd = None if args.no_rrd else dest / "recording.rrd"
                result, summary = _simulate_and_write(args, sc, dest, stage=stage, guard=guard, rrd=rrd,
                                                      spawn=False, label=name)
                results[name], summaries[name] = result, summary
                worst = worst or _status_exit(result, guard)
            if summaries:
                doc = comparison_document([(n, k) for n, k, _ in laws], summaries, reference)
                write_json(stage.path / "comparison.json", doc)
            drawable = {n: r for n, r in results.items() if r.arrays["t_s"].size > 1}
            if not args.no_figures and not guard.stopped and drawable:
                from auv_mujoco.sinks.figures import compare_figures

                figs = compare_figures(drawable, stage.path)
                figs = [out_dir / Path(f).name for f in figs]
            stage.commit()
        if guard.stopped and worst is None:
            from auv_mujoco.apps.signals import exit_code

            print(f"auv-mujoco: interrupted by {guard.describe()} (recorded data kept)", file=sys.stderr)
            worst = exit_code(guard.signum)
        _say(args, summary_table(summaries))
        if doc is not None:
            others = [n for n in summaries if n != reference]
            if reference in summaries and others:
                _say(args, ratio_table(doc["ratios"], reference, others))
            _say(args, f"wrote {out_dir}/comparison.json" + (f" and {len(figs)} figures" if figs else ""))
    return EXIT_OK if worst is None else worst


EXAMPLE1_ARRAYS = 9
"""Arrays of one sample per RK4 step that ``controllers.example1.run_example1`` returns (t_s and eight signals)."""


def cmd_example1(args: argparse.Namespace) -> int:
    from auv_mujoco.errors import ConfigError
    from auv_mujoco.loop.budget import check_part_fits
    from auv_mujoco.sinks.run_dir import StagedRun
    from controllers.example1 import Example1Params
    from controllers.gains import GainError

    out_dir = Path(args.out) if args.out is not None else Path("runs") / "example1"
    try:
        params = Example1Params() if args.duration is None else Example1Params(duration_s=args.duration)
    except GainError as e:
        raise ConfigError(f"--duration {args.duration:g}: {e}") from None
    # two laws' EXAMPLE1_ARRAYS of n + 1 floats each, and as much again for the figure and the npz's write
    check_part_fits("arrays", 2.0 * 2 * EXAMPLE1_ARRAYS * 8 * (params.n_steps + 1), key="--duration",
                    hint="shorten --duration", what="example1")
    with StagedRun(out_dir, overwrite=args.overwrite) as stage:  # written whole, like a run directory
        figs = _example1_files(args, params, stage)
        stage.commit()
    _say(args, f"wrote {out_dir}/" + (f" ({len(figs)} figure)" if figs else ""))
    return EXIT_OK


def _example1_files(args: argparse.Namespace, params, stage) -> list:
    """Example 1 under both laws, its arrays, metrics and figure, into the staging folder; returns the figures."""
    import numpy as np

    from auv_mujoco.sinks.run_dir import write_json
    from controllers.example1 import run_example1

    out_dir = stage.path
    res = {kind: run_example1(kind, params) for kind in ("pndsc", "ndsc")}
    stage.keep = True

    summary = {}
    for kind, r in res.items():
        late = r.t_s >= r.t_s[-1] / 2
        summary[kind] = {
            "max_abs_x1_second_half": float(np.max(np.abs(r.x1[late]))),
            "u_l2": r.l2(r.u),
            "u_rate_l2": r.l2(r.u_rate()),
            "u_peak": float(np.max(np.abs(r.u))),
        }
    np.savez_compressed(out_dir / "example1.npz", **{f"{k}_{f}": getattr(r, f) for k, r in res.items()
                                                    for f in ("t_s", "x1", "x2", "u", "f", "f_hat")})
    write_json(out_dir / "metrics.json", summary)
    figs = []
    if not args.no_figures:
        from auv_mujoco.sinks.figures import example1_figures

        figs = example1_figures(res["pndsc"], res["ndsc"], out_dir)
    for kind, s in summary.items():
        _say(args, f"{kind:>6}: max |x1| (second half) {s['max_abs_x1_second_half']:.3g}, L2(u) {s['u_l2']:.4g}, "
                   f"L2(du/dt) {s['u_rate_l2']:.4g}, peak |u| {s['u_peak']:.4g}")
    return figs


def cmd_replay(args: argparse.Namespace) -> int:
    from auv_mujoco.sinks.replay_target import recording_path

    path = recording_path(Path(args.file), args.run_id or args.run_id_opt)
    if args.web:
        from auv_mujoco.sinks.web_viewer import serve, serve_until_interrupted

        viewer = serve(path, host=args.host, web_port=args.port, grpc_port=args.grpc_port)
        serve_until_interrupted(viewer, str(path))
        return EXIT_OK
    from auv_mujoco.sinks.rerun_sink import replay, viewer_available

    print(replay(path))
    if not viewer_available()[0]:
        print(f"(to see it in a browser: auv-mujoco replay {path} --web)")
    return EXIT_OK


def cmd_scenarios(args: argparse.Namespace) -> int:
    from auv_mujoco.scenario.load import load_scenario, shipped_scenarios

    if args.reference:
        from auv_mujoco.scenario.reference import reference_table

        print(reference_table())
        return EXIT_OK
    for name in shipped_scenarios():
        sc = load_scenario(name)
        print(f"{name:<22} {len(sc.followers):>3} followers, {len(sc.leaders)} leaders, "
              f"{sc.simulation.duration_s:g} s  {sc.description.splitlines()[0] if sc.description else ''}")
    return EXIT_OK


def cmd_controllers(args: argparse.Namespace) -> int:
    from controllers.registry import ENTRY_POINT_GROUP, available

    rows = available()
    for info in rows:
        what = f"error: {info.error}" if info.error else info.description
        print(f"{info.name:<12} {info.origin:<22} {info.target:<40} {what}")
    print(f"\nalso: any 'package.module:Class' on sys.path, or 'file.py:Class' beside the scenario; installed packages "
          f"add names through the '{ENTRY_POINT_GROUP}' entry-point group (docs/controllers.md)")
    return EXIT_OK


# ----------------------------------------------------------------------------------------------- parser
def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command-line parser, built for the subcommand about to be parsed (the parse is the same).

    The bench and sweep subcommands are defined by their own modules, which import numpy and the sweep stack;
    they are imported only when needed.

    Args:
        command: None for the full parser (every module imported); a core command (``run``...) for the core
            subcommands only; ``bench`` or ``sweep`` for the core ones plus that one; anything else (``""``
            for no command, or a typo) for the core ones plus one-line stubs of the others, which is what the
            top-level help and the "invalid choice" error show.
    """
    p = argparse.ArgumentParser(
        prog="auv-mujoco",
        description="MuJoCo testbed for containment control of networked AUVs (Peng et al. 2015, PNDSC).",
        epilog="Exit codes: 0 ok, 1 a check failed (or no run of a sweep succeeded), 2 bad input, 3 simulation "
               "diverged, 4 internal error, 5 a follower's law raised (its traceback is printed), 128+N stopped by signal N (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP). "
               "SCENARIO is a path to a .toml file or the name of a shipped scenario (see 'auv-mujoco scenarios').",
    )
    p.add_argument("--debug", action="store_true", help="show the full traceback of errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def scenario_arg(sp, default=None):
        kw = {"nargs": "?", "default": default} if default else {}
        sp.add_argument("scenario", metavar="SCENARIO", help="scenario file or shipped name"
                        + (f" (default: {default})" if default else ""), **kw)

    def common(sp, *, controller=True):
        if controller:
            sp.add_argument("--controller", metavar="KIND",
                            help="override controller.kind for every follower: pndsc, ndsc, another law that "
                                 "'auv-mujoco controllers' lists, pkg.module:Class or file.py:Class (its default "
                                 "parameters unless the scenario's [controller] already names it)")
        sp.add_argument("--duration", type=float, metavar="S", help="override simulation.duration_s (seconds)")
        sp.add_argument("--seed", type=int, metavar="N", help="override simulation.seed")
        sp.add_argument("--every", type=int, metavar="N", help="override logging.every (keep 1 control step in N)")
        sp.add_argument("--out", metavar="DIR", help="run directory (default: runs/<scenario>-<what>)")
        sp.add_argument("--overwrite", action="store_true",
                        help="replace an earlier run in DIR (kept until the new run is complete)")
        sp.add_argument("--quiet", action="store_true", help="no progress bar and no summary table")

    def web_options(sp):
        sp.add_argument("--host", default="127.0.0.1", metavar="ADDR",
                        help="address the web viewer listens on (default 127.0.0.1; 0.0.0.0: every interface)")
        sp.add_argument("--port", type=int, metavar="N",
                        help="web viewer page port (default 9090, or a free one if that is in use)")
        sp.add_argument("--grpc-port", type=int, metavar="N",
                        help="port of the recording's gRPC proxy (default 9876, or a free one if that is in use)")

    def rrd_options(sp):
        sp.add_argument("--rrd", metavar="PATH", help="where to write the Rerun recording (default: DIR/recording.rrd)")
        sp.add_argument("--no-rrd", action="store_true", help="do not write a Rerun recording")

    r = sub.add_parser("run", help="run a scenario headless and write its run directory",
                       description="Run a scenario headless: writes trajectory.npz, metrics.json, scenario.toml "
                                   "and recording.rrd into the run directory and prints a summary table.")
    scenario_arg(r, "paper")
    common(r)
    rrd_options(r)
    r.add_argument("--spawn", action="store_true", help="also stream to a live Rerun viewer")
    r.add_argument("--serve", action="store_true",
                   help="serve Rerun's web viewer for the live run (open the printed URL; Ctrl-C stops it)")
    r.add_argument("--realtime", nargs="?", const="1", metavar="FACTOR",
                   help="with --serve or --spawn: pace the run to wall-clock time, FACTOR simulated seconds per "
                        "second (default 1); only sleeps, the numbers are the same")
    web_options(r)
    r.set_defaults(func=cmd_run)

    c = sub.add_parser("check", help="run a scenario and check its [checks] bounds (exit 1 if one fails)",
                       description="Run a scenario and compare its metrics with the scenario's [checks] bounds: "
                                   "one line per bound, exit 0 when all hold, 1 when any fails.")
    scenario_arg(c)
    common(c)
    c.add_argument("--junit", metavar="PATH", help="also write a JUnit XML report")
    c.add_argument("--report", metavar="PATH",
                   help="also write the run's HTML report (auv-mujoco report), whether the checks pass or not")
    rrd_options(c)
    c.set_defaults(func=cmd_check)

    m = sub.add_parser(
        "compare", help="the same scenario and seed under several laws, side by side (default NDSC and PNDSC)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run the scenario once per law with the same seed. Writes DIR/<law>/ (a run directory per\n"
                    "law), DIR/comparison.json (every law's metrics and their ratios to the reference law)\n"
                    "and the paper's Fig. 3-7 as PNG files with every law overlaid; prints the metrics side\n"
                    "by side and the ratios to the reference.\n\n"
                    "A law is a built-in name (pndsc, ndsc, ...), \"my_pkg.laws:MyLaw\" (an importable\n"
                    "class), \"my_law.py:MyLaw\" (a file beside the scenario) or an entry point of the\n"
                    "auv_mujoco.controllers group. Its folder is its name, or the class name, lowercased\n"
                    "(\"my_pkg.laws:MyLaw\" -> DIR/mylaw/), with -2, -3... if two laws give the same one.",
        epilog="examples:\n"
               "  auv-mujoco compare paper                            # NDSC and PNDSC, ratios PNDSC / NDSC\n"
               "  auv-mujoco compare paper --controllers pndsc ndsc   # ratios NDSC / PNDSC\n"
               "  auv-mujoco compare paper --controllers ndsc pndsc my_law.py:MyLaw --reference pndsc \\\n"
               "      --duration 20 --out runs/three-laws\n\n"
               "exit codes as for run: 2 for an unknown or repeated law (--controllers) or a reference that is\n"
               "not one of them (--reference); 3 if a law diverged (the other laws still run, every run is kept\n"
               "and its status is in comparison.json); 130 on Ctrl-C (the runs so far are kept).")
    scenario_arg(m)
    common(m, controller=False)
    m.add_argument("--controllers", nargs="+", default=["ndsc", "pndsc"], metavar="LAW",
                   help="the laws to run, in this order (default: ndsc pndsc); give SCENARIO before it")
    m.add_argument("--reference", metavar="LAW",
                   help="the law the ratios divide by: one of --controllers, as given or by its folder name "
                        "(default: the first)")
    m.add_argument("--no-rrd", action="store_true", help="do not write Rerun recordings")
    m.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    m.set_defaults(func=cmd_compare)

    e = sub.add_parser("example1", help="the paper's scalar Example 1 (Section 3), PNDSC vs NDSC",
                       description="Run Example 1 of the paper (no MuJoCo) with PNDSC and NDSC; writes "
                                   "example1.npz, metrics.json and the Fig. 1 analogue.")
    e.add_argument("--duration", type=float, metavar="S", help="simulated time (default 20 s)")
    e.add_argument("--out", metavar="DIR", help="output directory (default: runs/example1)")
    e.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run in DIR (kept until the new one is complete)")
    e.add_argument("--no-figures", action="store_true", help="do not draw the figure")
    e.add_argument("--quiet", action="store_true", help="print nothing")
    e.set_defaults(func=cmd_example1)

    rp = sub.add_parser("replay", help="open a .rrd recording in the Rerun viewer (--web: in a browser)",
                        description="Open a recording in the Rerun viewer; with no display, print a one-screen "
                                    "summary (entities, time range, number of samples). With --web, serve "
                                    "Rerun's web viewer (127.0.0.1 unless --host) and print its URL. FILE may "
                                    "be a run directory, or a sweep folder followed by a run id (a run kept by "
                                    "sweep --record-failures).")
    rp.add_argument("file", metavar="FILE.rrd", help="a recording, a run directory, or a sweep folder")
    rp.add_argument("run_id", metavar="RUN_ID", nargs="?", help="with a sweep folder: the run to open")
    rp.add_argument("--run-id", dest="run_id_opt", metavar="RUN_ID", help="the same as RUN_ID")
    rp.add_argument("--web", action="store_true", help="serve Rerun's web viewer and print the URL to open")
    web_options(rp)
    rp.set_defaults(func=cmd_replay)

    s = sub.add_parser("scenarios", help="list the shipped scenarios (or print the key reference)",
                       description="List the shipped scenarios; with --reference, print every scenario key with "
                                   "its type, default and meaning.")
    s.add_argument("--reference", action="store_true", help="print the scenario-file reference (Markdown)")
    s.set_defaults(func=cmd_scenarios)

    k = sub.add_parser("controllers", help="list the laws a scenario can name in controller.kind",
                       description="List the built-in laws and those installed packages register (entry-point group "
                                   "auv_mujoco.controllers), with where each comes from. A scenario may also name "
                                   "'package.module:Class' or 'file.py:Class' (see docs/controllers.md).")
    k.set_defaults(func=cmd_controllers)

    for name, (module, help_line) in REGISTERED_COMMANDS.items():
        if command is None or command == name:
            importlib.import_module(module).register(sub)  # the module adds its own subcommand
        elif command not in CORE_COMMANDS:
            sub.add_parser(name, help=help_line, add_help=False)  # listed in help; never parsed
    return p


CORE_COMMANDS = ("run", "check", "compare", "example1", "replay", "scenarios", "controllers")
"""The subcommands defined in this module."""

REGISTERED_COMMANDS = {
    "bench": ("auv_mujoco.apps.bench", "time the closed loop per control step and compare with a bare mj_step"),
    "sweep": ("auv_mujoco.sweeps.campaign",
              "run a Monte Carlo campaign (a sweep file) on all local cores or a Ray cluster"),
    "export": ("auv_mujoco.apps.export", "write a run directory as an MCAP file of ROS 2 messages (Foxglove, ros2 bag)"),
    "report": ("auv_mujoco.apps.report", "write one self-contained HTML report of a run, compare or sweep folder"),
}
"""Subcommands registered by their own module: name -> (module, the one-line help its register() gives;
tests/test_fast_start.py checks that the two agree)."""


def _command_word(argv: list[str]) -> str | None:
    """The subcommand named on the command line (the first word that is not an option), or None."""
    for word in argv:
        if word in ("-h", "--help"):
            return None
        if not word.startswith("-"):
            return word
    return None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    streams = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = (ClosedPipeSafe(f) if f is not None and not isinstance(f, ClosedPipeSafe) else f
                              for f in streams)
    try:
        # build only what this command line needs (the parse is the same; see build_parser)
        parser = build_parser(_command_word(argv) or "")
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return EXIT_BAD_INPUT
        return _run_command(args)
    finally:
        for f in (sys.stdout, sys.stderr):
            if f is not None:
                f.flush()  # the last buffered output, while a closed pipe still goes to devnull
        sys.stdout, sys.stderr = streams


PATH_OPTIONS = {"out": "folder", "rrd": "file", "junit": "file", "json": "file", "report": "file"}
"""The options naming an output, and what each names."""


def _check_path_options(args: argparse.Namespace) -> None:
    """Refuse an output option given an empty path (``--out ""``): Path("") is the current folder."""
    for name, what in PATH_OPTIONS.items():
        value = getattr(args, name, None)
        if value is not None and not value.strip():
            raise UsageError(f"--{name}: the path is empty; name a {what}")


def _run_command(args: argparse.Namespace) -> int:
    """``args.func(args)``, with the library's exceptions turned into one line and an exit code."""
    from auv_mujoco.errors import ConfigError, LawRuntimeError
    from auv_mujoco.scenario.limits import terminal_safe

    try:
        _check_path_options(args)
        return args.func(args)
    except LawRuntimeError as e:  # the user's law failed while it was built: its traceback is theirs to read
        head, _, tb = str(e).partition("\n")
        print(f"auv-mujoco: error: {terminal_safe(head)}", file=sys.stderr)
        if tb:
            print(tb, file=sys.stderr)
        return EXIT_LAW_ERROR
    except (ConfigError, UsageError) as e:
        if args.debug:
            raise
        line = str(e).splitlines()[0] if str(e) else type(e).__name__
        print(f"auv-mujoco: error: {terminal_safe(line)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("auv-mujoco: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:  # a bug, not a user mistake (unless an output could not be written)
        if args.debug:
            raise
        if isinstance(e, OSError):
            from auv_mujoco.sinks.run_dir import output_error

            # an output written outside a run directory or a sweep folder, which guard their own (StagedRun,
            # run_sweep): only the errors writing alone raises count (a full disk, a read-only file system)
            err = output_error(e, "", within=())
            if err is not None:
                print(f"auv-mujoco: error: {terminal_safe(str(err))}", file=sys.stderr)
                return EXIT_BAD_INPUT
        print(f"auv-mujoco: internal error: {type(e).__name__}: "
              f"{terminal_safe(str(e).splitlines()[0]) if str(e) else ''} "
              "(run with --debug for the traceback)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
