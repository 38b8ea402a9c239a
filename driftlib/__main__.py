"""Command line: ``python -m driftlib {twin,reproduce,bench,record} ...``."""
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
    import papermill as pm

    from .reproduce import ReproduceConfig, reproduce

    config = ReproduceConfig(seed=args.seed, smoke=args.smoke, trials=args.trials,
                             out_dir=args.out, only=tuple(args.only or ()),
                             methods=tuple(args.methods.split(",")),
                             **({"data_dir": args.data} if args.data else {}))
    try:
        reproduce(config)
    except pm.PapermillExecutionError:
        return 1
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

    rep = sub.add_parser("reproduce", help="run the numbered notebooks headless")
    rep.add_argument("--data", type=Path, default=None, help="study folder (default: data/default)")
    rep.add_argument("--out", type=Path, default=None, help="report folder (default: reports/<time>)")
    rep.add_argument("--seed", type=int, default=0)
    rep.add_argument("--trials", type=int, default=5)
    rep.add_argument("--smoke", action="store_true", help="tiny epochs, for tests")
    rep.add_argument("--only", nargs="*", help="notebook prefixes to run, e.g. 20 50")
    rep.add_argument("--methods", default="baseline,tl,rr_no_adaptive,cl",
                     help="methods of the benchmark notebook, comma-separated")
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
