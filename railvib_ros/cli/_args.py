"""Shared command-line edges of the console scripts (no ROS import).

Every console script answers ``--help`` and ``--version`` and exits 0 without starting
anything; every bad argument is one line ``<prog>: error: ...`` and status 2 (no usage
block, no traceback).
"""

import argparse
import sys

#: exit status of a bad argument or configuration (every console script)
USAGE_ERROR = 2


def version_text(prog):
    """Return ``"<prog> (railvib_ros) <version>"``."""
    from railvib_ros import __version__
    return f"{prog} (railvib_ros) {__version__}"


class ArgumentParser(argparse.ArgumentParser):
    """An ``argparse`` parser whose errors are one line, status 2, with ``--version``."""

    def __init__(self, *args, **kwargs):
        """Build the parser as argparse does and add ``--version``."""
        super().__init__(*args, **kwargs)
        add_version(self)

    def error(self, message):
        """Print one line and exit with status 2."""
        self.exit(USAGE_ERROR, f"{self.prog}: error: {message}\n")


def add_version(parser):
    """Add ``--version`` (prints :func:`version_text`, status 0) to an argparse parser."""
    if "--version" not in parser._option_string_actions:
        parser.add_argument("--version", action="version", version=version_text(parser.prog),
                            help="print the version and exit")
    return parser


def fail(prog, text):
    """Print ``<prog>: error: <text>`` as one line to stderr; return :data:`USAGE_ERROR`."""
    line = " ".join(str(text).split())
    print(f"{prog}: error: {line}", file=sys.stderr, flush=True)
    return USAGE_ERROR


def out_dir_error(option, path):
    """Return why ``path`` cannot be the output directory of ``option``, or None.

    Checked before any work: the path (or its nearest existing parent) must be a writable
    directory. Creates nothing.
    """
    import os
    from pathlib import Path
    p = Path(path)
    if p.exists() and not p.is_dir():
        return f"{option} {path}: exists and is not a directory"
    probe = p
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        return f"{option} {path}: {probe} is not a directory"
    if probe.exists() and not os.access(probe, os.W_OK | os.X_OK):
        return f"{option} {path}: {probe} is not writable"
    return None


def split_ros_args(argv):
    """Return ``(own, ros_args)``: ``argv`` before ``--ros-args``, and from it on (or [])."""
    argv = list(argv)
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        return argv[:i], argv[i:]
    return argv, []
