"""Argument types for the command line: a bad number, choice or ``--set`` is argparse's one-line
error before any stage (or any of the stages it depends on) runs, never a traceback from inside."""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from typing import Any, NoReturn


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def int_list(text: str) -> str:
    """Comma-separated integers (seeds), kept as the text given: the stage parses it."""
    try:
        [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, e.g. 0,1,2, got {text!r}"
        ) from None
    return text


class OneOf:
    """A choice among fixed strings (argparse's ``choices`` as a type, so ``Option`` needs no
    field of its own for it)."""

    def __init__(self, *choices: str):
        self.choices = choices
        self.__name__ = "choice"

    def __call__(self, text: str) -> str:
        if text not in self.choices:
            raise argparse.ArgumentTypeError(
                f"invalid choice {text!r} (choose from {', '.join(self.choices)})"
            )
        return text


def set_action(schema: str) -> type[argparse.Action]:
    """An ``append`` action that checks each ``--set`` item against ``schema`` (``module:function``
    returning a :class:`runlab.config_schema.Schema`, imported only when ``--set`` is given)."""

    def check_items(items: list[str]) -> None:
        """Raise the ``ConfigError`` of the first bad item (for options given other than on the
        command line, e.g. a profile's ``set`` list)."""
        from runlab.overrides import check_overrides

        module, _, name = schema.partition(":")
        build: Callable[[], Any] = getattr(importlib.import_module(module), name)
        check_overrides(items, build())

    class SetAction(argparse.Action):
        check = staticmethod(check_items)

        def __call__(
            self,
            parser: argparse.ArgumentParser,
            namespace: argparse.Namespace,
            values: Any,
            option_string: str | None = None,
        ) -> None:
            from runlab.config import ConfigError

            try:
                check_items([values])
            except ConfigError as exc:  # as the stage itself reports one: "<stage>: ..."
                name = parser.prog.rsplit(" ", 1)[-1]
                parser.exit(2, f"{name}: configuration error: {exc}\n")
            setattr(namespace, self.dest, [*(getattr(namespace, self.dest) or []), values])

    return SetAction


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (``prog: message``, exit 2), with
    the usage left to ``--help``: the same form as every other refused call."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see --help)\n")
