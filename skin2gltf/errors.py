"""The one exception type for bad input."""

from __future__ import annotations

import copy


class Skin2GltfError(Exception):
    """Bad input: a file, an option or a rig that cannot be used.

    The message names the file and line (or the JSON pointer, or the option) and says
    what is wrong, e.g. ``monster.skeleton:12: parent 7 of joint 3 is not defined
    before it``. The command line prints it as one ``Error: ...`` line and exits 2.

    Parameters
    ----------
    message : what is wrong (without the place or the option).
    option : the option the error concerns, as a parameter name (``"fps"``,
        ``"seconds_per_key"``), or None. It is data, not text: :meth:`text` shows it as
        ``--fps`` by default, and the command line shows it as the flag the user typed
        (or says the name plainly where the command has no such flag).
    where : the file, ``file:line``, JSON pointer or object the error is in, or None.

    ``str(error)`` is ``text()``: ``"where: --option: message"`` without the absent parts.
    """

    def __init__(self, message: str, *, option: str | None = None,
                 where: str | None = None) -> None:
        self.message = message
        self.option = option
        self.where = where
        super().__init__(self.text())

    def text(self, flag: str | None = None) -> str:
        """The one-line message, the option shown as ``flag`` (default ``--option-name``)."""
        if flag is None and self.option is not None:
            flag = option_flag(self.option)
        return ": ".join(p for p in (self.where, flag, self.message) if p)

    def within(self, where: str) -> Skin2GltfError:
        """This error said of ``where`` (a file, an object holding it): the same kind of error
        (a subclass and its own attributes kept), the option kept."""
        outer = copy.copy(self)
        outer.where = f"{where}: {self.where}" if self.where else where
        outer.args = (outer.text(),)
        return outer


def option_flag(option: str) -> str:
    """The conventional flag of a parameter name: ``seconds_per_key`` → ``--seconds-per-key``."""
    return "--" + option.replace("_", "-")


def option_words(option: str) -> str:
    """A parameter name said plainly, where a command has no flag for it: ``seconds per key``."""
    return option.replace("_", " ")
