"""``ards spy``: lcm-spy with the ARDS types on its classpath, so it decodes every channel."""

from __future__ import annotations

import argparse
import os

from ards.cli import CliError
from ards.lcm_bus import add_lcm_arguments, lcm_tool


def run(args: argparse.Namespace) -> int:
    from ards.java_types import NO_JAR, types_jar

    jar = types_jar()
    if jar is None:
        raise CliError(NO_JAR)
    classpath = os.pathsep.join(p for p in (str(jar), os.environ.get("CLASSPATH", "")) if p)
    argv = [lcm_tool("lcm-spy"), f"--lcm-url={args.lcm_url}"]
    if args.print_classpath:
        print(classpath)
        return 0
    # lcm-spy decodes by each type's fingerprint, so suffixed channels decode too.
    os.execvpe(argv[0], argv, os.environ | {"CLASSPATH": classpath})


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("spy", help="lcm-spy (a GUI) decoding every ARDS channel")
    add_lcm_arguments(p)
    p.add_argument(
        "--print-classpath", action="store_true", help="print the jar's classpath and exit"
    )
    p.set_defaults(func=run)
