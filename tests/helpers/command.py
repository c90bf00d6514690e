"""The command line as the tests call it: arguments as strings, output captured."""

from click.testing import CliRunner

from skin2gltf.cli import cli


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])
