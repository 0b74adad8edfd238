"""bag_info: print what a bag holds (metadata, segments, topics, the experiment), like ``ros2 bag info``."""

from __future__ import annotations

import sys

from tail_common.errors import BagError

from ..reader import bag_info, describe

__all__ = ["main"]


def main(argv=None) -> None:
    """Entry point of ``ros2 run tail_bags bag_info <bag>``: print what a bag holds."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or args[0].startswith("-"):
        print("usage: bag_info <bag directory>", file=sys.stderr)
        raise SystemExit(2)
    try:
        print(describe(bag_info(args[0])))
    except BagError as err:
        print(f"bag_info: error: {err}", file=sys.stderr)
        raise SystemExit(2)
