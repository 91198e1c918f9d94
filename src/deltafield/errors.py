"""The one exception type the command line turns into a single error line.

Library code raises :class:`InputError` for anything a user can fix (a file, a
field, a value); the CLI prints ``deltafield: error: <message>`` and exits 2.
Anything else is a bug and is allowed to show its traceback.
"""


class InputError(Exception):
    """Bad user input. The message names the file and/or field at fault."""


class GPUError(Exception):
    """No usable OpenGL context (missing EGL, GL version too old, ...)."""


def printable(text: str) -> str:
    """``text`` as one line of plain characters: a newline, carriage return, ANSI
    escape or any other control character in a path, a key or a library's
    message is written as an escape (``\\n``, ``\\x1b``), so no input can forge a
    second line or recolour the terminal."""
    out = []
    for ch in str(text):
        code = ord(ch)
        if ch == "\n":
            out.append("\\n")
        elif ch == "\r":
            out.append("\\r")
        elif ch == "\t":
            out.append(" ")
        elif code < 32 or code == 127 or 0x80 <= code < 0xA0:
            out.append(f"\\x{code:02x}")
        else:
            out.append(ch)
    return "".join(out)
