"""train_neurocontroller: the command over :mod:`tail_analysis.neural_training.train_neurocontroller`."""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time

from tail_common.errors import ConfigError
from tail_common.files import check_output_dir
from tail_controllers.neural_weights import save_weights
from tail_common.parameters import TAILS, load_plant_parameters

from ..neural_training.data import records_from_run
from ..neural_training.train_neurocontroller import (
    CONTROLLER_SETTINGS,
    DECAY_INPUT_V,
    DECAY_PLUCKS,
    DECAY_SEED_OFFSET,
    TRAINING_PLUCKS,
    EmulatorSettings,
    decay_runs,
    train_tail,
    training_rig,
    training_runs,
    validation_run,
)

__all__ = ["main"]


def _parse(argv) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="train_neurocontroller", description="Train the chapter-4 emulator and "
                                "neurocontrollers of each tail from simulated runs.")
    p.add_argument("--output-dir", default="out/neural_weights", help="folder for neural_weights_<tail>.json")
    p.add_argument("--amplitude-g", type=float, default=3.5, help="shaker amplitude of the training runs, g")
    p.add_argument("--frequency-hz", type=float, default=18.0, help="shaker frequency, Hz")
    p.add_argument("--duration-s", type=float, default=12.0, help="length of each training run, s")
    p.add_argument("--voltage-v", type=float, default=200.0, help="amplitude of the random training input, V")
    p.add_argument("--seed", type=int, default=0, help="seed of the data and of the training")
    p.add_argument("--tails", choices=TAILS, nargs="+", default=list(TAILS), help="tails to train")
    args = p.parse_args(argv)
    if not (args.amplitude_g > 0 and args.frequency_hz > 0 and args.duration_s > 0 and args.voltage_v > 0):
        p.error("--amplitude-g, --frequency-hz, --duration-s and --voltage-v must be > 0")
    if args.seed < 0:
        p.error("--seed must be >= 0")
    return args


def main(argv=None) -> None:
    """Entry point of ``ros2 run tail_analysis train_neurocontroller``."""
    args = _parse(sys.argv[1:] if argv is None else argv)
    try:
        check_output_dir(args.output_dir, "output directory (--output-dir)")  # (before minutes of training)
        plant, rig = load_plant_parameters(), training_rig()
        started = time.monotonic()
        runs = training_runs(plant, rig, args.amplitude_g, args.frequency_hz, args.duration_s, args.voltage_v,
                             args.seed)
        decays = decay_runs(plant, rig, args.duration_s, args.seed)
        validation = validation_run(plant, rig, args.amplitude_g, args.frequency_hz, args.voltage_v)
        training = {"command": "train_neurocontroller " + " ".join(sys.argv[1:] if argv is None else argv),
                    "data": {"amplitude_g": args.amplitude_g, "frequency_hz": args.frequency_hz,
                             "duration_s": args.duration_s, "random_input_v": args.voltage_v, "seed": args.seed,
                             "plucks": [list(p) for p in TRAINING_PLUCKS], "sample_rate_hz": rig.sample_rate_hz,
                             "decay_runs": {"amplitude_g": 0.0, "random_input_v": DECAY_INPUT_V,
                                            "plucks": [list(p) for p in DECAY_PLUCKS],
                                            "seed": args.seed + DECAY_SEED_OFFSET}}}
        weights = {}
        for tail in args.tails:
            records = [records_from_run(r, f"run {j}: {args.amplitude_g:g} g, {args.frequency_hz:g} Hz, uniform "
                                           f"random +/- {args.voltage_v:g} V", (tail,))[tail]
                       for j, r in enumerate(runs)]
            check = records_from_run(validation, "proportional-derivative validation run", (tail,))[tail]
            decay = [records_from_run(r, f"decay run {j}: 0 g, uniform random +/- {DECAY_INPUT_V:g} V, {pt} tail "
                                         f"plucked {a:g} ue", (tail,))[tail]
                     for j, (r, (pt, a)) in enumerate(zip(decays, DECAY_PLUCKS)) if pt == tail]
            weights[tail] = train_tail(tail, records, plant, EmulatorSettings(seed=args.seed),
                                       {k: dataclasses.replace(c, seed=args.seed)
                                        for k, c in CONTROLLER_SETTINGS.items()},
                                       validation=check, training=training, decay_records=decay)
            v = weights[tail].training["emulator"]["validation"]
            print(f"{tail}: emulator one-step error {100 * v['one_step_error_fraction_of_range']:.2f} %, free run "
                  f"{100 * v['free_run_2s_error_fraction_of_range']:.1f} % of the strain range; "
                  + ", ".join(f"{k} controller cost {c['initial_cost']:.3g} -> {c['final_cost']:.3g}"
                              for k, c in weights[tail].controller_training.items()), flush=True)
    except ConfigError as err:
        print(f"train_neurocontroller: error: {err}", file=sys.stderr)
        raise SystemExit(2)
    except KeyboardInterrupt:
        raise SystemExit(130)
    out = pathlib.Path(args.output_dir)
    for tail, w in weights.items():
        save_weights(out / f"neural_weights_{tail}.json", w)
    print(f"wrote {', '.join(str(out / f'neural_weights_{t}.json') for t in weights)} "
          f"({time.monotonic() - started:.0f} s)")


if __name__ == "__main__":
    main()
