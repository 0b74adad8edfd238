"""cbc_s_curve: trace a preset's branch by control-based continuation, compare it with the model, draw it.

::

    cbc_s_curve right_8p8hz                    # ROS-free lockstep rig (about 3.5 min)
    cbc_s_curve right_8p8hz --graph            # through the node graph, recorded into OUTPUT/bag
    cbc_s_curve --list

Writes ``OUTPUT/s_curve.png`` and ``OUTPUT/points.csv`` (``--output``, default
``out/cbc/PRESET``) and prints the figures (``tail_bringup.cbc_s_curve``). An unknown
preset or a bad preset file ends with one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters
from tail_model.rig import load_rig_config

from ..cbc_s_curve import load_preset, preset_dir, preset_names, summary_lines, trace_s_curve, write_s_curve

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cbc_s_curve", description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("preset", nargs="?", help="preset name (see --list) or a preset file")
    p.add_argument("--output", default=None, help="output folder (default out/cbc/PRESET)")
    p.add_argument("--graph", action="store_true", help="run through the node graph (recorded into OUTPUT/bag)")
    p.add_argument("--no-sweep", action="store_true", help="leave out the open-loop up/down sweep")
    p.add_argument("--list", action="store_true", help="list the presets and exit")
    return p


def main(argv=None) -> int:
    """The ``cbc_s_curve`` command."""
    args = _parser().parse_args(argv)
    try:
        plant = load_plant_parameters()
        if args.list:
            for name in preset_names():
                print(f"{name:20s} {load_preset(str(preset_dir() / f'{name}.yaml'), plant).description}")
            return 0
        if not args.preset:
            raise ConfigError(f"no preset given; presets: {', '.join(preset_names())} (or a preset file)")
        preset = load_preset(args.preset, plant)
        output = pathlib.Path(args.output or f"out/cbc/{preset.name}")
        curve = trace_s_curve(preset, plant, load_rig_config(None), output, graph=args.graph,
                              sweep=not args.no_sweep)
        written = write_s_curve(curve, output)
    except ConfigError as err:
        print(f"cbc_s_curve: error: {err}", file=sys.stderr)
        return 2
    print("\n".join(summary_lines(curve)))
    print("wrote " + " and ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
