"""The user-error contract of the `rollsf` commands, in a leaf module.

A leaf so that the command line can catch a command's error without importing the
commands (and with them rclpy) before it knows which command runs.
"""

from __future__ import annotations

import reprlib
from typing import Any

PROG = 'rollsf'
EXIT_USER_ERROR = 2
"""Exit code of a user error: bad input, an unusable output place, a full disk."""


class UserError(Exception):
    """A user error: one line on stderr naming the thing and the fix, exit code 2."""


_SHOWN = reprlib.Repr()
_SHOWN.maxstring = _SHOWN.maxother = 80
_SHOWN.maxlist = _SHOWN.maxdict = 8


def shown(value: Any) -> str:
    """A value as an error line quotes it: its repr cut short (a hostile input's can be GB)."""
    return _SHOWN.repr(value)


__all__ = ['EXIT_USER_ERROR', 'PROG', 'UserError', 'shown']
