"""What several commands share: the setting overrides, derived from the
settings' declarations (``deltafield.scene.settings``), and the true/false
argument type."""

from __future__ import annotations

import argparse

from ..errors import InputError
from ..scene.settings import choices, declarations, method_names


def parse_bool(text: str) -> bool:
    value = text.strip().lower()
    if value in ("true", "1", "yes", "on"):
        return True
    if value in ("false", "0", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def check_max_depth(value: int, option: str) -> None:
    """A path tracer's depth (Mitsuba's max_depth): -1 (unlimited) or at least 1."""
    if value == 0 or value < -1:
        raise InputError(f"{option}: must be -1 (unlimited) or >= 1, got {value}")


def flag(setting: str) -> str:
    return "--" + setting.replace("_", "-")


def add_setting_overrides(parser: argparse.ArgumentParser) -> None:
    """One option per setting (``--lpv-resolution`` for ``lpv_resolution``);
    values are checked by the scene schema (``api.apply_overrides``)."""
    group = parser.add_argument_group("setting overrides (docs/scene-format.md)")
    for d in declarations():
        default = str(d.default).lower() if isinstance(d.default, bool) else d.default
        readers = "" if d.methods is None else f"{', '.join(d.methods)}: "
        help_text = f"{readers}{d.help} (default {default})".replace("%", "%%")
        if d.methods is None and d.name == "method":
            group.add_argument(flag(d.flat), choices=method_names(), help=help_text)
        elif choices(d.kind):
            kinds = {type(c) for c in choices(d.kind)}
            convert = _number_or_word if len(kinds) > 1 else kinds.pop()
            group.add_argument(flag(d.flat), choices=choices(d.kind), type=convert, help=help_text)
        elif d.kind is bool:
            group.add_argument(flag(d.flat), type=parse_bool, metavar="true|false", help=help_text)
        else:
            group.add_argument(flag(d.flat), type=d.kind, help=help_text)


def _number_or_word(text: str):
    """A choice among integers and words (``--dvct-gather-scale 4`` or ``auto``)."""
    return int(text) if text.lstrip("-").isdigit() else text


def setting_overrides(args: argparse.Namespace) -> dict:
    """{setting: value or None (not given)} of a parser made with add_setting_overrides."""
    return {d.flat: getattr(args, d.flat) for d in declarations()}
