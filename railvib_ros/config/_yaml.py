"""YAML with the YAML 1.2 core schema's numbers, as ROS 2 reads parameter files.

PyYAML implements YAML 1.1: ``1.0e8`` (no sign in the exponent) and ``1e8`` are strings
there, ``0777`` is octal 511, ``1_000`` is 1000 and ``1:30`` is 90. ROS 2's parameter
parser (rcl_yaml_param_parser) and YAML 1.2 read ``1.0e8`` and ``1e8`` as floats and
``0777`` as 777; ``1_000`` and ``1:30`` are strings. :class:`Loader` is PyYAML's safe
loader with the 1.2 core schema's int and float rules (everything else unchanged), used
for scenario files, ``--set``/``-p`` values and campaign specs alike.
"""

import math
import re

import yaml

__all__ = ["Loader", "load", "scalar"]

# YAML 1.2.2, 10.3.2 (core schema): tag resolution of plain scalars
_INT = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_FLOAT = re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                    r"|[-+]?\.(?:inf|Inf|INF)|\.nan|\.NaN|\.NAN)$")


class Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with the YAML 1.2 core schema's int and float resolution."""


# the implicit resolvers of SafeLoader without its 1.1 int and float ones (a copy: the
# SafeLoader's own table is left alone), then the 1.2 ones
Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers
            if tag not in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
Loader.add_implicit_resolver("tag:yaml.org,2002:int", _INT, list("-+0123456789"))
Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+.0123456789"))


def _construct_int(loader, node):
    text = loader.construct_scalar(node)
    if text.startswith("0o"):
        return int(text[2:], 8)
    if text.startswith("0x"):
        return int(text[2:], 16)
    if not re.match(r"^[-+]?[0-9]+$", text):   # explicitly tagged !!int: PyYAML's rules
        return yaml.SafeLoader.construct_yaml_int(loader, node)
    return int(text, 10)


def _construct_float(loader, node):
    text = loader.construct_scalar(node)
    low = text.lower()
    if low in (".inf", "+.inf"):
        return math.inf
    if low == "-.inf":
        return -math.inf
    if low == ".nan":
        return math.nan
    try:
        return float(text)
    except ValueError:                          # explicitly tagged !!float: PyYAML's rules
        return yaml.SafeLoader.construct_yaml_float(loader, node)


Loader.add_constructor("tag:yaml.org,2002:int", _construct_int)
Loader.add_constructor("tag:yaml.org,2002:float", _construct_float)


def load(stream):
    """Parse one YAML document (str, bytes or a text stream) with :class:`Loader`."""
    return yaml.load(stream, Loader=Loader)  # noqa: S506 - a SafeLoader subclass


def scalar(text):
    """Return the value of a ``NAME=VALUE``/``name:=value`` item's VALUE, as ROS types it.

    ``25.0`` float, ``25`` int, ``1.0e8`` float, ``abc`` string, ``[a, b]`` a list.
    Raises ValueError (one line, naming the text) if it is not valid YAML.
    """
    try:
        return load(text)
    except yaml.YAMLError as exc:
        what = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise ValueError(f"{text!r} is not a valid YAML value ({what})") from None
