"""Play a bag's messages back on their topics, with the recorded QoS and timing"""

from __future__ import annotations

import argparse


def _positive(value: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value} is not the valid type (float)") from None
    if number <= 0.0:
        raise argparse.ArgumentTypeError(f"{value} is not in the valid range (> 0.0)")
    return number


def _not_negative(value: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value} is not the valid type (float)") from None
    if number < 0.0:
        raise argparse.ArgumentTypeError(f"Value {value} is less than zero.")
    return number


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag_path", help="Bag to open (a bag folder, or one .mcap / .db3 file).")
    parser.add_argument(
        "-s", "--storage", default="", choices=["", "mcap", "sqlite3"], help="Storage of the bag (detected by default)."
    )
    parser.add_argument("-r", "--rate", type=_positive, default=1.0, help="Playback rate (> 0, default 1).")
    parser.add_argument(
        "--topics", nargs="+", default=[], metavar="TOPIC", help="Topics to play (default: every topic of the bag)."
    )
    parser.add_argument(
        "--clock",
        type=_positive,
        nargs="?",
        const=40.0,
        default=0.0,
        metavar="HZ",
        help="Publish the bag's time on /clock at HZ (40 when no value is given); off by default.",
    )
    parser.add_argument("-l", "--loop", action="store_true", help="Play the bag again and again until Ctrl-C.")
    parser.add_argument(
        "-d", "--delay", type=_not_negative, default=0.0, help="Seconds to wait before playing (each loop)."
    )
    parser.add_argument("--start-offset", type=_not_negative, default=0.0, help="Start this many seconds into the bag.")
    parser.add_argument(
        "--wait-for-subscribers",
        type=_not_negative,
        default=0.0,
        metavar="SECONDS",
        help="Before playing, wait up to SECONDS until every played topic has a subscriber and every "
        "subscriber the graph lists is matched (DDS discovery takes a moment; without it the first "
        "messages can reach nobody).",
    )


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.bag_transport import Player, PlayOptions
    from avgen_ros2cli.api.bags import BagError

    options = PlayOptions(
        bag=args.bag_path,
        rate=args.rate,
        topics=list(args.topics),
        clock_hz=args.clock,
        loop=args.loop,
        delay=args.delay,
        start_offset=args.start_offset,
        wait_for_subscribers=args.wait_for_subscribers,
    )
    try:
        Player(options).run()
    except BagError as exc:
        return f"[ERROR] [ros2bag]: {exc}"
    return None
