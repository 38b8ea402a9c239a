"""Command line: ``python -m driftlib {twin,import,reproduce,bench,record} ...``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _twin(args) -> int:
    from .twin import SCENARIOS, simulate_study, with_experiments

    config = SCENARIOS[args.scenario]
    if args.experiments is not None:
        config = with_experiments(config, args.experiments)
    meta, _, _ = simulate_study(config, seed=args.seed, out=args.out, name=f"twin-{args.scenario}")
    print(f"wrote {len(meta.experiments)} experiments to {args.out} (base: {meta.base})")
    return 0


def _reproduce(args) -> int:
    try:
        import papermill as pm
    except ImportError:
        print("reproduce: the workbook needs papermill and a Jupyter kernel; install them with "
              "pip install 'driftlib[workbook]' (or use the checkout's make reproduce)", file=sys.stderr)
        return 2

    from .methods import resolve
    from .reproduce import ReproduceConfig, reproduce

    try:
        methods = resolve(args.methods)
    except ValueError as err:
        print(f"reproduce: --methods: {err}", file=sys.stderr)
        return 2
    config = ReproduceConfig(seed=args.seed, smoke=args.smoke, trials=args.trials,
                             out_dir=args.out, only=tuple(args.only or ()), methods=methods,
                             **({"data_dir": args.data} if args.data else {}),
                             **({"public_data_dir": args.public_data} if args.public_data else {}))
    try:
        reproduce(config)
    except pm.PapermillExecutionError:
        return 1
    except ValueError as err:
        print(f"reproduce: {err}", file=sys.stderr)
        return 2
    return 0


def _record(args) -> int:
    from .recorder import record_session

    if not args.emulate and (args.port is None or args.camera is None):
        print("record: --port and --camera are required unless --emulate is given", file=sys.stderr)
        return 2
    summary = record_session(args.out, args.seconds, port=args.port, camera=args.camera,
                             rate_hz=args.rate_hz, baud=args.baud, emulate=args.emulate,
                             seed=args.seed, speed=args.speed)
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


def _bench(args) -> int:
    from .bench import main as bench_main

    return bench_main(args)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m driftlib", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    twin = sub.add_parser("twin", help="simulate a study with the digital twin")
    twin.add_argument("--out", type=Path, required=True, help="study folder to write")
    twin.add_argument("--seed", type=int, default=0)
    twin.add_argument("--experiments", type=int, default=None, help="number of experiments")
    twin.add_argument("--scenario", default="paper", choices=["paper", "small"])
    twin.set_defaults(func=_twin)

    imp = sub.add_parser("import", help="turn public recordings into a study")
    imp.add_argument("kind", choices=["berkeley", "thuruthel"],
                     help="berkeley: session CSVs of the strain sensor; thuruthel: 7sensors.mat")
    imp.add_argument("sources", nargs="+", type=Path, help="source files, in acquisition order")
    imp.add_argument("--out", type=Path, required=True, help="study folder to write")
    imp.add_argument("--overwrite", action="store_true", help="replace a study already in --out")
    imp.add_argument("--sample-rate-hz", type=float, default=30.0,
                     help="sample rate to assume (the sources record none)")
    imp.add_argument("--volts-per-count", type=float, default=3.3 / 2 ** 17,
                     help="berkeley: ADC scale to assume (default ±3.3 V over 18 bits)")
    imp.add_argument("--base", default=None, help="berkeley: id of the base session "
                                                  "(default: the least hysteretic)")
    imp.add_argument("--segments", type=int, default=5, help="thuruthel: consecutive tasks to cut")
    imp.set_defaults(func=_import)

    rep = sub.add_parser("reproduce", help="run the numbered notebooks headless")
    rep.add_argument("--data", type=Path, default=None, help="study folder (default: data/default)")
    rep.add_argument("--out", type=Path, default=None, help="report folder (default: reports/<time>)")
    rep.add_argument("--seed", type=int, default=0)
    rep.add_argument("--trials", type=int, default=5)
    rep.add_argument("--smoke", action="store_true", help="tiny epochs, for tests")
    rep.add_argument("--only", nargs="*", help="notebook prefixes to run, e.g. 20 50")
    rep.add_argument("--methods", default="all",
                     help="methods of the benchmark and comparison notebooks: 'all' (default) or "
                          "comma-separated registered names")
    rep.add_argument("--public-data", type=Path, default=None,
                     help="folder of the public recordings the comparison notebook imports "
                          "(default: ../shared/data/public beside the checkout)")
    rep.set_defaults(func=_reproduce)

    from .reproduce import ROOT

    bench = sub.add_parser("bench", help="time base training, an adaptive task and the full grid")
    bench.add_argument("--data", type=Path, default=ROOT / "data" / "default")
    bench.add_argument("--json", action="store_true", help="print one JSON line")
    bench.add_argument("--trials", type=int, default=5)
    bench.add_argument("--workers", type=int, default=2)
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--no-grid", action="store_true", help="skip the full grid (minutes)")
    bench.add_argument("--compare-plain", action="store_true",
                       help="also time one adaptive task with the plain PyTorch loop")
    bench.set_defaults(func=_bench)

    rec = sub.add_parser("record", help="record one experiment from the board and the camera")
    rec.add_argument("--port", help="pyserial URL: /dev/ttyACM0, COM3, socket://host:port, loop://")
    rec.add_argument("--camera", help="camera index (0, 1, ...) or a video file")
    rec.add_argument("--seconds", type=float, required=True)
    rec.add_argument("--out", type=Path, required=True, help="experiment file, e.g. study/train/0.txt")
    rec.add_argument("--rate-hz", type=float, default=30.0)
    rec.add_argument("--baud", type=int, default=250000)
    rec.add_argument("--emulate", action="store_true", help="replace board and camera by the twin")
    rec.add_argument("--seed", type=int, default=0, help="twin seed (with --emulate)")
    rec.add_argument("--speed", type=float, default=1.0, help="emulation pace, x real time")
    rec.set_defaults(func=_record)

    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
