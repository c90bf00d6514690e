"""The one exception type for bad input."""


class Skin2GltfError(Exception):
    """Bad input: a file, an option or a rig that cannot be used.

    The message names the file and line (or the JSON pointer, or the option) and says
    what is wrong, e.g. ``monster.skeleton:12: parent 7 of joint 3 is not defined
    before it``. The command line prints it as one ``Error: ...`` line and exits 2.
    """
