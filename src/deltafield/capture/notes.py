"""Notes and warnings from the capture tools, as one line each on stderr.

Library code calls :func:`warnings.warn` (a :class:`Note` for something done on the
user's behalf, such as intrinsics scaled to the photo's size; any other warning for
something that may be wrong); a command collects them with :func:`collected` and
prints them with :func:`print_collected` as ``deltafield: note: ...`` or
``deltafield: warning: ...``, never Python's two-line warning format.
"""

from __future__ import annotations

import contextlib
import sys
import warnings

from ..errors import printable


class Note(UserWarning):
    """Information, not a problem: what the tool did on the user's behalf."""


@contextlib.contextmanager
def collected():
    """Record every warning raised inside (none is lost to the once-per-place filter)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


def print_collected(caught) -> list[str]:
    """Print each recorded warning as one stderr line; return the messages (for a JSON record)."""
    messages = []
    for item in caught:
        kind = "note" if issubclass(item.category, Note) else "warning"
        text = printable(" ".join(str(item.message).split()))  # one line, whatever the message held
        if text in messages:  # the same check met twice on the way (a probe read, then sampled)
            continue
        print(f"deltafield: {kind}: {text}", file=sys.stderr)
        messages.append(text)
    return messages
