"""The `lvp` argument parser: argparse, but every usage error is one line naming the command, with the nearest
option, command or choice suggested for a typo (argparse 3.11 suggests nothing), and exit status 2."""

import argparse
import difflib
import re
import sys
from collections.abc import Sequence
from typing import NoReturn

USAGE_EXIT = 2
INVALID_CHOICE = re.compile(r"^argument (?P<argument>[^:]+): invalid choice: '(?P<value>[^']*)'")


class UsageError(Exception):
    """A command line that cannot run as given (a missing file, options that do not go together): exit status 2."""


def nearest(word: str, candidates: Sequence[str]) -> str | None:
    matches = difflib.get_close_matches(word, candidates, n=1, cutoff=0.6)
    return matches[0] if matches else None


class Parser(argparse.ArgumentParser):
    given: list[str] = []
    """The arguments this parser (a subcommand's: its own part of the command line) was last asked to parse."""

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        self.given = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(args, namespace)

    def parse_args(  # type: ignore[override]  # always a Namespace here: `namespace` is never passed
        self, args: Sequence[str] | None = None, namespace: None = None
    ) -> argparse.Namespace:
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            # Unknown arguments pass up from the subcommand that met them: suggest from that one's options.
            owner = self._subcommand(parsed)
            hint = next((h for h in (owner._option_hint(extra) for extra in extras) if h), "")
            owner.error(f"unrecognized arguments: {' '.join(extras)}{hint}")
        return parsed

    def _subcommand(self, parsed: argparse.Namespace) -> "Parser":
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                chosen = action.choices.get(str(getattr(parsed, action.dest, "")))
                if isinstance(chosen, Parser):
                    return chosen._subcommand(parsed)
        return self

    def _option_hint(self, extra: str) -> str:
        if not extra.startswith("-"):
            return ""
        match = nearest(extra.split("=", 1)[0], list(self._option_string_actions))
        return f"; did you mean {match}?" if match else ""

    def _choice_hint(self, message: str) -> str:
        found = INVALID_CHOICE.match(message)
        if found is None:
            return ""
        name = found["argument"]
        for action in self._actions:
            if action.choices is not None and name in (*action.option_strings, action.dest, action.metavar):
                match = nearest(found["value"], [str(choice) for choice in action.choices])
                return f"; did you mean {match!r}?" if match else ""
        return ""

    def _misspelt_hint(self) -> str:
        """For a missing required option: the nearest spelling of an unknown option given instead."""
        unknown = (
            w for w in self.given if w.startswith("--") and w.split("=", 1)[0] not in self._option_string_actions
        )
        return next((hint for hint in map(self._option_hint, unknown) if hint), "")

    def error(self, message: str) -> NoReturn:
        hint = self._choice_hint(message)
        if not hint and message.startswith("the following arguments are required"):
            hint = self._misspelt_hint()
        self.exit(USAGE_EXIT, f"{self.prog}: {message}{hint} (see {self.prog} --help)\n")
