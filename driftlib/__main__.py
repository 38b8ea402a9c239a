"""Command line: ``python -m driftlib {twin,import,reproduce,bench,sweep,fit,live,record} ...``.

Every mistake of the user's ends in one line on stderr: a bad argument with
exit code 2 (argparse's), a file, port or camera that cannot be used with
exit code 1, Ctrl-C with 130. ``DRIFTLIB_DEBUG=1`` shows the traceback instead.
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
from pathlib import Path


def _number(kind, low=None, strict=True):
    """An argparse type: a finite ``kind`` (int or float) above ``low`` (or at it when not strict)."""
    rule = "" if low is None else (f" > {low:g}" if strict else f" >= {low:g}")
    expected = f"expected {'an integer' if kind is int else 'a finite number'}{rule}, got "

    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{expected}{text!r}") from None
        if not math.isfinite(value) or (low is not None and (value <= low if strict else value < low)):
            raise argparse.ArgumentTypeError(f"{expected}{text!r}")
        return value
    return parse


class _Parser(argparse.ArgumentParser):
    """argparse, but a mistake is one line: what was wrong and where to read what is expected."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _rate_hz(text):
    value = POSITIVE(text)
    if not 1 <= value <= 2000:
        raise argparse.ArgumentTypeError(f"the board samples at 1 .. 2000 Hz, got {text!r}")
    return value


def _experiment_count(text):
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 2:
        raise argparse.ArgumentTypeError(f"expected an integer >= 2 (a base and one restart), got {text!r}")
    return value


POSITIVE = _number(float, 0)
POSITIVE_INT = _number(int, 0)
NON_NEGATIVE_INT = _number(int, 0, strict=False)


def _study_folder(text):
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is not a folder; expected a study folder "
                                         "(train/, test/, study.json)")
    return path


#: ``--methods``'s default, as a tuple: argparse runs a string default through the type, and
#: ``_methods`` imports the registry (torch, about 4 s) before any other check could answer.
ALL_METHODS = ("all",)


def _methods(text):
    """An argparse type: 'all' or comma-separated registered method names -> a tuple of names."""
    from .methods import resolve

    try:
        return resolve(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _method(text):
    """An argparse type: one registered method name."""
    from .methods import get_method

    try:
        return get_method(text).name
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _prepare_out(out: Path, overwrite: bool, command: str) -> None:
    """Refuse a non-empty study folder unless ``overwrite``; then empty it of study files only."""
    if out.exists() and not out.is_dir():
        raise OSError(f"{out} is a file; expected a folder for the study")
    if not out.is_dir() or not any(out.iterdir()):
        return
    if not overwrite:
        raise FileExistsError(f"{out} is not empty; pass --overwrite to replace the study in it")
    foreign = [p.name for p in out.iterdir() if p.name not in ("train", "test", "study.json")]
    if foreign:
        raise FileExistsError(f"{out} holds {sorted(foreign)[:3]}, which are not a study's; "
                              f"{command} replaces only train/, test/ and study.json - choose another --out")
    for name in ("train", "test"):
        shutil.rmtree(out / name, ignore_errors=True)
    (out / "study.json").unlink(missing_ok=True)


def _twin(args) -> int:
    from .twin import SCENARIOS, simulate_study, with_experiments, with_sample_rate

    config = SCENARIOS[args.scenario]
    if args.experiments is not None:
        config = with_experiments(config, args.experiments)
    if args.sample_rate_hz is not None:
        config = with_sample_rate(config, args.sample_rate_hz)
    _prepare_out(args.out, args.overwrite, "twin")
    meta, _, _ = simulate_study(config, seed=args.seed, out=args.out, name=f"twin-{args.scenario}")
    print(f"wrote {len(meta.experiments)} experiments to {args.out} (base: {meta.base})")
    return 0


def _reproduce(args) -> int:
    import importlib.util

    # Found, not imported: papermill's import takes seconds, and a mistake below should not wait for it.
    if importlib.util.find_spec("papermill") is None:
        print("reproduce: the workbook needs papermill and a Jupyter kernel; install them with "
              "pip install 'driftlib[workbook]' (or use the checkout's make reproduce)", file=sys.stderr)
        return 2

    from .reproduce import ReproduceConfig, reproduce

    config = ReproduceConfig(seed=args.seed, smoke=args.smoke, trials=args.trials,
                             out_dir=args.out, only=tuple(args.only or ()), methods=args.methods,
                             **({"data_dir": args.data} if args.data else {}),
                             **({"public_data_dir": args.public_data} if args.public_data else {}),
                             cluster=args.cluster, workers=args.workers)
    try:
        reproduce(config)
    except ValueError as err:
        print(f"reproduce: {err}", file=sys.stderr)
        return 2
    except Exception as err:
        from papermill import PapermillExecutionError

        if isinstance(err, PapermillExecutionError):
            return 1  # reproduce() has named the notebook and cell, and written it into summary.md
        raise
    return 0


def _record(args) -> int:
    from .recorder import check_output, record_session

    check_output(args.out, args.overwrite)  # before starting any hardware
    if not args.emulate and (args.port is None or args.camera is None):
        print("record: --port and --camera are required unless --emulate is given", file=sys.stderr)
        return 2
    if args.emulate:
        from .emulator import emulated_rig

        rig = emulated_rig(args.seconds, args.rate_hz, args.seed, args.speed)
        print(f"emulated board on {rig.port}, emulated camera", file=sys.stderr)
        port, camera = rig.port, rig.camera
    else:
        rig, port, camera = None, args.port, args.camera
    try:
        summary = record_session(args.out, args.seconds, port=port, camera=camera, rate_hz=args.rate_hz,
                                 baud=args.baud, overwrite=args.overwrite)
    except KeyboardInterrupt:
        print(f"record: interrupted; what was recorded is in {args.out} (see {args.out}.json)", file=sys.stderr)
        return 130
    finally:
        if rig is not None:
            rig.stop()
    return 0 if summary.samples_written else 1


def _import(args) -> int:
    from .datasets import BerkeleyConfig, ThuruthelConfig, import_berkeley, import_thuruthel
    from .study import StudyFormatError

    try:
        if args.kind == "berkeley":
            config = BerkeleyConfig(volts_per_count=args.volts_per_count, sample_rate_hz=args.sample_rate_hz)
            meta = import_berkeley(args.sources, args.out, config, base=args.base, overwrite=args.overwrite)
        else:
            if len(args.sources) != 1:
                print(f"import thuruthel: expected one .mat file, got {len(args.sources)}", file=sys.stderr)
                return 2
            config = ThuruthelConfig(segments=args.segments, sample_rate_hz=args.sample_rate_hz)
            meta = import_thuruthel(args.sources[0], args.out, config, overwrite=args.overwrite)
    except ValueError as err:  # StudyFormatError is one; so are the configs' checks
        print(f"import {args.kind}: {err}", file=sys.stderr)
        return 1 if isinstance(err, StudyFormatError) else 2
    print(f"wrote {len(meta.experiments)} experiments to {args.out} "
          f"(inputs: {', '.join(meta.input_columns)}; assumptions in study.json)")
    return 0


def _fit(args) -> int:
    from .study import load_study

    # The checks that need no torch come first (its import takes about 4 s); the method's name needs
    # the registry, which imports it, so argparse takes the name as text and it is checked here.
    out = Path(args.out)
    if out.exists() and not args.overwrite:  # before minutes of training
        print(f"fit: {out} already exists; pass --overwrite to replace the model in it", file=sys.stderr)
        return 1
    study = load_study(args.data)
    try:
        args.method = _method(args.method)
    except argparse.ArgumentTypeError as err:
        args.parser.error(f"argument --method: {err}")

    from .saved_model import fit_model
    from .strategies import run_config

    config = run_config(study, smoke=args.smoke)
    model = fit_model(study, args.method, config, seed=args.seed,
                      progress=lambda message: print(message, file=sys.stderr, flush=True))
    model.save(out, overwrite=args.overwrite)
    errors = ", ".join(f"{e} {v:.2f}" for e, v in model.fit_rmse_deg.items())
    print(f"saved {args.method} to {out}; final model's RMSE (deg) on each test recording: {errors}")
    return 0


def _live(args) -> int:
    # The checks that need no model come before torch's import (about 4 s).
    if not args.benchmark:
        if (args.port is None) == (not args.emulate):
            print("live: give --port URL or --emulate (one of them)", file=sys.stderr)
            return 2
        if args.camera == "emulated" and not args.emulate:
            print("live: --camera emulated needs --emulate", file=sys.stderr)
            return 2
        if args.out.exists() and not args.overwrite:  # LiveSession's own check, before the board is opened
            print(f"live: {args.out} already exists; pass --overwrite to replace it", file=sys.stderr)
            return 1
    if not (args.model / "model.json").is_file():  # load_model's own check, before its import
        print(f"live: {args.model} is not a model folder: no model.json (make one with python -m driftlib fit)",
              file=sys.stderr)
        return 1

    from .live import LiveConfig, inference_benchmark
    from .saved_model import load_model

    model = load_model(args.model, input_channels=1)
    if args.benchmark:
        result = inference_benchmark(model.net, args.samples)
        print(f"per-sample inference on one core: {result['mean_us']} us mean, {result['p99_us']} us p99, "
              f"{result['rate_khz']} kHz ({result['samples']} samples, LSTM state carried on)")
        return 0
    from .camera import VideoSource
    from .live import run_live

    rig = None
    if args.emulate:
        from .emulator import emulated_rig

        restart = args.restart_at_s if args.restart_at_s is not None else args.seconds / 2
        rig = emulated_rig(args.seconds, model.sample_rate_hz, args.seed, args.speed,
                           restart_at_s=restart if restart > 0 else None)
        print(f"emulated board on {rig.port} (twin seed {args.seed}, restarted at {restart:g} s)", file=sys.stderr)
    camera = None
    try:
        if args.camera == "emulated":
            camera = rig.camera
        elif args.camera is not None:
            camera = VideoSource(args.camera)  # a digit string is a camera index
        summary, _ = run_live(model, rig.port if rig else args.port, args.out,
                              LiveConfig(seconds=args.seconds, drift_gate=args.drift_gate),
                              camera=camera, baud=args.baud, set_rate=rig is None, overwrite=args.overwrite)
    except KeyboardInterrupt:
        print(f"live: interrupted; the stream and the estimates so far are in {args.out}", file=sys.stderr)
        return 130
    finally:
        if camera is not None:
            camera.close()
        if rig is not None:
            rig.stop()
    rate = summary["inference_khz"]
    print(f"{summary['samples']} samples, {summary['restarts']} board restart(s), "
          f"{sum('alarm' in e for _, e in summary['events'])} drift alarm(s), "
          f"{summary['samples_beyond_learnt']} sample(s) beyond the learnt voltages; inference "
          f"{rate:.1f} kHz per sample; written to {args.out}" if rate else f"no samples; see {args.out}")
    return 0


def _sweep(args) -> int:
    from .sweep import SweepConfig, default_trainings, run_sweep, write_summary

    try:
        seeds = tuple(NON_NEGATIVE_INT(s) for s in args.seeds.split(",") if s.strip())
        config = SweepConfig(studies=tuple(args.data), seeds=seeds, methods=args.methods,
                             trainings=default_trainings(args.set, args.smoke), trials=args.trials,
                             workers=args.workers, cluster=args.cluster)
    except (ValueError, argparse.ArgumentTypeError) as err:
        print(f"sweep: {err}", file=sys.stderr)
        return 2
    if args.tables is not None and args.reference not in config.methods:
        print(f"sweep: --reference {args.reference} is not among the methods run ({', '.join(config.methods)})",
              file=sys.stderr)
        return 2
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        print(f"sweep: {out} already exists; pass --overwrite to replace it", file=sys.stderr)
        return 1
    table = run_sweep(config)
    out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(out, index=False)
    final = table[table.metric == "rmse"].groupby(["study", "training", "method"]).value.mean().unstack()
    print("mean final RMSE over tasks, seeds and trials (random_init: the untrained network, FWT's reference)")
    print(final.round(3).to_string())
    print(f"{len(table)} rows in {out}")
    if args.tables is not None:
        pooled = write_summary(table, args.tables, args.reference)
        print(f"{args.reference} against every other method over the drifted sessions, the studies pooled:")
        print(pooled[["study", "method", "sessions", "reference_better", "mean_difference", "p_value"]]
              .round(4).to_string(index=False))
        print(f"sweep_comparison and sweep_paired (csv, md, tex) in {args.tables}")
    return 0


def _bench(args) -> int:
    from .bench import main as bench_main

    return bench_main(args)


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser: one subcommand per task, each bound to its function (``func``)."""
    parser = _Parser(prog="python -m driftlib", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    twin = sub.add_parser("twin", help="simulate a study with the digital twin")
    twin.add_argument("--out", type=Path, required=True, help="study folder to write")
    twin.add_argument("--seed", type=NON_NEGATIVE_INT, default=0)
    twin.add_argument("--experiments", type=_experiment_count, default=None, help="number of experiments (at least 2)")
    twin.add_argument("--overwrite", action="store_true", help="replace the study already in --out")
    twin.add_argument("--scenario", default="paper", choices=["paper", "small"])
    twin.add_argument("--sample-rate-hz", type=POSITIVE, default=None,
                      help="the rig's sample rate (default 30, the paper's); recordings keep their length in seconds")
    twin.set_defaults(func=_twin)

    imp = sub.add_parser("import", help="turn public recordings into a study")
    imp.add_argument("kind", choices=["berkeley", "thuruthel"],
                     help="berkeley: session CSVs of the strain sensor; thuruthel: 7sensors.mat")
    imp.add_argument("sources", nargs="+", type=Path, help="source files, in acquisition order")
    imp.add_argument("--out", type=Path, required=True, help="study folder to write")
    imp.add_argument("--overwrite", action="store_true", help="replace a study already in --out")
    imp.add_argument("--sample-rate-hz", type=POSITIVE, default=30.0,
                     help="sample rate to assume (the sources record none)")
    imp.add_argument("--volts-per-count", type=POSITIVE, default=3.3 / 2 ** 17,
                     help="berkeley: ADC scale to assume (default ±3.3 V over 18 bits)")
    imp.add_argument("--base", default=None, help="berkeley: id of the base session "
                                                  "(default: the least hysteretic)")
    imp.add_argument("--segments", type=POSITIVE_INT, default=5, help="thuruthel: consecutive tasks to cut")
    imp.set_defaults(func=_import)

    rep = sub.add_parser("reproduce", help="run the numbered notebooks headless")
    rep.add_argument("--data", type=_study_folder, default=None, help="study folder (default: data/default)")
    rep.add_argument("--out", type=Path, default=None, help="report folder (default: reports/<time>)")
    rep.add_argument("--seed", type=NON_NEGATIVE_INT, default=0)
    rep.add_argument("--trials", type=POSITIVE_INT, default=5)
    rep.add_argument("--smoke", action="store_true", help="tiny epochs, for tests")
    rep.add_argument("--only", nargs="*", help="notebook prefixes to run, e.g. 20 50")
    rep.add_argument("--methods", type=_methods, default=ALL_METHODS,
                     help="methods of the benchmark and comparison notebooks: 'all' (default) or "
                          "comma-separated registered names")
    rep.add_argument("--public-data", type=Path, default=None,
                     help="folder of the public recordings the comparison notebook imports "
                          "(default: ../shared/data/public beside the checkout)")
    rep.add_argument("--cluster", default=None,
                     help="address of a running Dask distributed scheduler (tcp://host:8786) to run the "
                          "benchmark and comparison trials on (default: local processes)")
    rep.add_argument("--workers", type=POSITIVE_INT, default=None,
                     help="local processes of the benchmark and comparison grids "
                          "(default: every core this process may use)")
    rep.set_defaults(func=_reproduce)

    from .reproduce import ROOT

    bench = sub.add_parser("bench", help="time base training, an adaptive task and the full grid")
    bench.add_argument("--data", type=_study_folder, default=ROOT / "data" / "default")
    bench.add_argument("--json", action="store_true", help="print one JSON line")
    bench.add_argument("--trials", type=POSITIVE_INT, default=5)
    bench.add_argument("--workers", type=POSITIVE_INT, default=None,
                       help="the grid's local processes (default: every core this process may use)")
    bench.add_argument("--seed", type=NON_NEGATIVE_INT, default=0)
    bench.add_argument("--no-grid", action="store_true", help="skip the full grid (minutes)")
    bench.add_argument("--compare-plain", action="store_true",
                       help="also time each method's first adaptive task with the plain PyTorch loop")
    bench.add_argument("--methods", type=_methods, default=ALL_METHODS, help="'all' (default) or comma-separated registered names")
    bench.add_argument("--smoke", action="store_true", help="tiny epochs, for tests (the timings mean nothing)")
    bench.set_defaults(func=_bench)

    sw = sub.add_parser("sweep", help="a grid over studies x training settings x seeds into one table")
    sw.add_argument("--data", type=_study_folder, nargs="+", required=True, help="study folders")
    sw.add_argument("--seeds", default="0", help="comma-separated seeds (default 0)")
    sw.add_argument("--set", action="append", default=[], metavar="NAME[:key=value,...]",
                    help="a named training setting, e.g. short:adapt_epochs=200,static_epochs=20 "
                         "(repeatable; default: the paper's settings; sample counts such as batch_size "
                         "are at 30 Hz, scaled to each study's sample_rate_hz)")
    sw.add_argument("--methods", type=_methods, default=ALL_METHODS, help="'all' (default) or comma-separated registered names")
    sw.add_argument("--trials", type=POSITIVE_INT, default=1)
    sw.add_argument("--workers", type=POSITIVE_INT, default=None,
                    help="local processes, without --cluster (default: every core this process may use)")
    sw.add_argument("--cluster", default=None, help="address of a running Dask distributed scheduler")
    sw.add_argument("--smoke", action="store_true", help="tiny epochs, for tests")
    sw.add_argument("--out", type=Path, required=True, help="CSV of the tidy results table")
    sw.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    sw.add_argument("--tables", type=Path, default=None, metavar="DIR",
                    help="also write the comparison per study and the paired tests against --reference (per "
                         "study and with the studies' sessions pooled) as tables in DIR")
    sw.add_argument("--reference", default="driftlib",
                    help="the method the paired tests of --tables compare every other with (default driftlib)")
    sw.set_defaults(func=_sweep)

    fit = sub.add_parser("fit", help="train a method over a study's sessions and save the final model")
    fit.add_argument("--data", type=_study_folder, required=True, help="study folder")
    fit.add_argument("--method", required=True, help="a registered method that trains a network (e.g. cl, or driftlib: its experts, routed)")
    fit.add_argument("--out", type=Path, required=True, help="model folder to write")
    fit.add_argument("--seed", type=NON_NEGATIVE_INT, default=0)
    fit.add_argument("--smoke", action="store_true", help="tiny epochs, for tests")
    fit.add_argument("--overwrite", action="store_true", help="replace the model already in --out")
    fit.set_defaults(func=_fit, parser=fit)  # the parser: _fit reports a bad --method as argparse would

    live = sub.add_parser("live", help="angle estimates on the board's stream with a saved model")
    live.add_argument("--model", type=Path, required=True, help="model folder written by fit")
    live.add_argument("--port", help="pyserial URL of the board: /dev/ttyACM0, COM3, socket://host:port")
    live.add_argument("--emulate", action="store_true", help="an emulated board playing a twin session")
    live.add_argument("--camera", default=None,
                      help="camera index or video file (or 'emulated' with --emulate): labels to adapt with")
    live.add_argument("--seconds", type=POSITIVE, default=None, help="stop after this much stream time "
                      "(default: until Ctrl-C; 60 with --emulate)")
    live.add_argument("--out", type=Path, default=Path("live.csv"), help="CSV of the stream and the estimates")
    live.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    live.add_argument("--baud", type=POSITIVE_INT, default=250000)
    live.add_argument("--seed", type=NON_NEGATIVE_INT, default=0, help="twin seed (with --emulate)")
    live.add_argument("--speed", type=POSITIVE, default=1.0, help="emulation pace, x real time")
    live.add_argument("--restart-at-s", type=_number(float, 0, strict=False), default=None,
                      help="with --emulate: restart the emulated rig then (default: half-way; 0: never)")
    live.add_argument("--drift-gate", choices=("signature", "wasserstein"), default="signature",
                      help="what raises a drift alarm: the session signature (default) or the paper's "
                      "Wasserstein gate")
    live.add_argument("--benchmark", action="store_true", help="only time per-sample inference and exit")
    live.add_argument("--samples", type=POSITIVE_INT, default=20000, help="samples of --benchmark")
    live.set_defaults(func=_live)

    rec = sub.add_parser("record", help="record one experiment from the board and the camera")
    rec.add_argument("--port", help="pyserial URL: /dev/ttyACM0, COM3, socket://host:port, loop://")
    rec.add_argument("--camera", help="camera index (0, 1, ...) or a video file")
    rec.add_argument("--seconds", type=POSITIVE, required=True)
    rec.add_argument("--out", type=Path, required=True, help="experiment file, e.g. study/train/0.txt")
    rec.add_argument("--overwrite", action="store_true", help="replace an existing recording")
    rec.add_argument("--rate-hz", type=_rate_hz, default=30.0, help="1 .. 2000 Hz")
    rec.add_argument("--baud", type=POSITIVE_INT, default=250000)
    rec.add_argument("--emulate", action="store_true", help="replace board and camera by the twin")
    rec.add_argument("--seed", type=NON_NEGATIVE_INT, default=0, help="twin seed (with --emulate)")
    rec.add_argument("--speed", type=POSITIVE, default=1.0, help="emulation pace, x real time")
    rec.set_defaults(func=_record)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "live" and args.emulate and args.seconds is None:
        args.seconds = 60.0
    if os.environ.get("DRIFTLIB_DEBUG"):
        return args.func(args)
    import serial

    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f"{parser.prog} {args.command}: interrupted", file=sys.stderr)
        return 130
    except (OSError, ValueError, serial.SerialException, RuntimeError) as err:
        # Files, ports, cameras, formats: the user's to fix, so one line and no traceback.
        print(f"{parser.prog} {args.command}: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
