"""identify_parameters: identify the plant parameters offline from identification bags, write a parameter file.

Usage::

    identify_parameters BAG [BAG ...] [--method all|force_response|free_decay] [--output identified.yaml]
                        [--base plant_parameters.yaml] [--no-check-response]

The bags are the runs of :mod:`~tail_identification.plan` (the main job records them;
each bag's kind -- clamped right, clamped left, coupled -- comes from the rig configuration in its
metadata). The tool prints the table of :func:`~tail_identification.pipeline.format_report`
(with the simulator's true values when the bags carry them), writes the parameter file the plant
loads as is (``model_file:=identified.yaml``) and, with a coupled bag, re-runs that sweep on the rig
simulator with the identified parameters and prints the largest amplitude error against the bag.

Bad input (a bag without the needed channels, too short, with lost samples, clipped strain, a sweep
with no nontrivial response, a missing experiment): one line ``identify_parameters: error: ...`` on
stderr, exit code 2, and no parameter file written.
"""

from __future__ import annotations

import argparse
import sys

from tail_common.errors import ConfigError
from tail_common.files import check_output_file
from tail_common.parameters import load_plant_parameters

from ..pipeline import METHODS, format_report, identify_bags, reproduce_response, write_parameter_file

__all__ = ["main"]


def _parse(argv) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="identify_parameters", description=__doc__.splitlines()[0])
    p.add_argument("bags", nargs="+", help="identification bags (clamped right, clamped left, coupled)")
    p.add_argument("--method", choices=METHODS, default="all",
                   help="all (clamped tests + coupling), force_response (clamped sweeps + decays, k from --base) or "
                        "free_decay (decays only: W, mu, mu_quadratic)")
    p.add_argument("--output", default="identified_plant_parameters.yaml", help="parameter file to write")
    p.add_argument("--base", default=None, help="parameter file supplying what is not identified "
                                                "(default: the shipped identified set)")
    p.add_argument("--no-check-response", action="store_true",
                   help="do not re-simulate the coupled sweep with the identified parameters")
    return p.parse_args(argv)


def main(argv=None) -> None:
    """Entry point of ``ros2 run tail_identification identify_parameters``."""
    args = _parse(sys.argv[1:] if argv is None else argv)
    try:
        check_output_file(args.output, "--output")  # (before the identification, which takes a while)
        base = load_plant_parameters(args.base) if args.base else None
        ident, runs = identify_bags(args.bags, args.method, base)
        true = runs[0].true_parameters
        comparison = None
        coupled = [r for r in runs if r.kind == "coupled"]
        if coupled and ident.coupling is not None and not args.no_check_response:
            comparison = reproduce_response(coupled[0], ident.parameters)
        write_parameter_file(args.output, ident)
    except ConfigError as err:  # (BagError is a ConfigError)
        print(f"identify_parameters: error: {err}", file=sys.stderr)
        raise SystemExit(2)
    print(f"identified ({args.method}) from {len(runs)} bag(s); true values from the bags' simulator model"
          if true else f"identified ({args.method}) from {len(runs)} bag(s)")
    print(format_report(ident, true))
    if comparison is not None:
        print(f"the identified parameters reproduce the measured coupled response curve: largest amplitude error "
              f"{100 * comparison.worst_relative_error:.3f} % over {len(comparison.force_g)} steps")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
