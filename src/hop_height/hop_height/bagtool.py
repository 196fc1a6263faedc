"""hop-bag: look at and repair rosbag2 bags.

    hop-bag info BAG              topics, types and message counts
    hop-bag repair BAG [--out D]  after a SIGKILL or a power cut: every message that reached the
                                  disk, into a new bag (default BAG-repaired); BAG is not changed
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from hop_height.bag import BagError, open_reader, repair


def info(path: str) -> int:
    with open_reader(path) as reader:
        print(f"bag: {path}")
        print(f"duration: {reader.duration * 1e-9:.3f} s, messages: {reader.message_count}")
        for conn in sorted(reader.connections, key=lambda c: c.topic):
            print(f"  {conn.topic:<28} {conn.msgtype:<40} {conn.msgcount:>8}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hop-bag", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p_info = sub.add_parser("info", help="topics and counts of a bag")
    p_info.add_argument("bag")
    p_rep = sub.add_parser("repair", help="recover a bag whose recorder was killed")
    p_rep.add_argument("bag")
    p_rep.add_argument("--out", default="", help="the repaired bag (default BAG-repaired)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        if args.command == "info":
            return info(args.bag)
        result = repair(args.bag, args.out or None)
    except BagError as err:
        print(f"hop-bag: {err}", file=sys.stderr)
        return 2
    for note in result.notes:
        print(f"note: {note}")
    print(f"repaired {result.messages} messages into {result.out} ({result.storage})")
    for topic, count in sorted(result.topics.items()):
        print(f"  {topic:<28} {count:>8}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
