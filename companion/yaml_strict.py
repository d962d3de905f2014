"""YAML as the config reads it: refusals that name the place, never a silent guess.

PyYAML's ``safe_load`` keeps the last of a key given twice (``vehicle: {airspeed_m_s: 20}``
then ``airspeed_m_s: 25`` flies 25, unsaid), raises a bare ``TypeError`` on a list used as a
key, and, being YAML 1.1, reads ``1e-3`` (no decimal point) as a string where YAML 1.2 and a
user read a number. :func:`load_yaml_text` refuses the first two with the line, reads the third
as a float, and a file that is not UTF-8 is refused with the byte's offset (:func:`read_text`).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

MERGE_TAG = "tag:yaml.org,2002:merge"


class _Loader(yaml.SafeLoader):
    """SafeLoader: no duplicate or unhashable keys; exponent floats without a point."""


def _mapping(loader: _Loader, node: yaml.MappingNode) -> dict[Any, Any]:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == MERGE_TAG:  # ``<<: *base``: merged keys may be overridden
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.get(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"a key must be a name or a number, got {key!r}", key_node.start_mark
            ) from None
        if first is not None:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f"duplicate key {key!r} (first given on line {first + 1})",
                key_node.start_mark,
            )
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=True)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def load_yaml_text(text: str) -> Any:
    """Parse one YAML document with :class:`_Loader`; raises ``yaml.YAMLError``."""
    return yaml.load(text, Loader=_Loader)  # a SafeLoader subclass: safe


def read_text(path: Path) -> str:
    """The file as UTF-8 text; ``OSError`` as raised, ``ValueError`` naming a non-UTF-8 byte."""
    raw = path.read_bytes()
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at offset {exc.start}"
        ) from None
