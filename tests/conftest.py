"""Shared test fixtures."""

import os
import shutil
import tempfile
from pathlib import Path

import pytest
from helpers.oracles import ENGINES
from helpers.paths import HAVE_SAMPLES, ROOT, SAMPLES


@pytest.fixture(scope="session")
def samples() -> list[Path]:
    if not HAVE_SAMPLES:
        pytest.skip(f"the third-party glTF samples are not at {SAMPLES}")
    return sorted(SAMPLES.glob("*.gltf"))


@pytest.fixture(params=ENGINES)
def engine(request) -> str:
    """Each JavaScript consumer that replays our files: three.js, then Babylon.js."""
    return request.param


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    """Keep the CoR centre cache of every test out of the user's home."""
    monkeypatch.setenv("SKIN2GLTF_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))


@pytest.fixture(autouse=True)
def one_error_line(monkeypatch):
    """Every CLI error in every test is exactly one ``Error:`` line on stderr (exit 2)."""
    from click.testing import CliRunner

    invoke = CliRunner.invoke

    def checked(self, *args, **kwargs):
        result = invoke(self, *args, **kwargs)
        if result.exit_code == 2:
            lines = result.stderr.splitlines()
            assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
            assert result.stdout == "", result.stdout
        return result

    monkeypatch.setattr(CliRunner, "invoke", checked)


def pytest_configure(config) -> None:
    """Under mutmut (the tests run from its copy in mutants/, many sessions at once and beside
    other pytest runs), each session gets its own base temporary folder in mutants/tmp: pytest's
    numbered folders keep only the three newest, and /tmp is cleaned by other jobs, so a long
    session's files could be deleted under it."""
    if ROOT.name == "mutants" and not config.option.basetemp:
        folder = ROOT / "tmp"  # inside mutants/: nothing else cleans it
        folder.mkdir(exist_ok=True)
        config.option.basetemp = tempfile.mkdtemp(prefix="session-", dir=folder)
        config.add_cleanup(lambda: shutil.rmtree(config.option.basetemp, ignore_errors=True))


def pytest_collection_modifyitems(config, items) -> None:
    """Under mutmut: leave out the tests whose recorded run (mutmut's stats) took more than
    SKIN2GLTF_MUTATION_TEST_SECONDS (3 s by default; they are end-to-end runs on the big
    samples, 46 tests and 70 % of the suite's time, whose paths quicker tests cover too), and
    run the test files that take least time first, tests kept in their file's order so module
    fixtures are built once. A mutant is then killed by its quickest test, and a survivor
    costs minutes, not a quarter of an hour."""
    stats = ROOT / "mutmut-stats.json"
    if ROOT.name != "mutants" or not stats.is_file():
        return
    import json

    budget = float(os.environ.get("SKIN2GLTF_MUTATION_TEST_SECONDS", "3"))
    durations = json.loads(stats.read_text()).get("duration_by_test", {})
    slow = [item for item in items if durations.get(item.nodeid, 0.0) > budget]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if durations.get(item.nodeid, 0.0) <= budget]
    per_file: dict[str, float] = {}
    for item in items:
        name = item.nodeid.split("::")[0]
        per_file[name] = per_file.get(name, 0.0) + durations.get(item.nodeid, 1.0)
    items.sort(key=lambda item: per_file[item.nodeid.split("::")[0]])
