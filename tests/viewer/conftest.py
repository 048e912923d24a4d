"""Runs to view, made once per test session: a small mission (2 x 2 blocks, as the
mission tests fly it), the same mission placed on the map (WGS84 outputs), and one flown
episode; and a headless Chromium to open their pages in, where one is installed."""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

import pytest

from tests.mission.conftest import SMALL, small_field

ORIGIN = (45.07, 7.68)
"""Latitude, longitude of the WGS84 copy of the small mission."""
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _record() -> dict:
    from vinescout.provenance import run_record

    return run_record(SMALL, packages=("numpy",))


@pytest.fixture(scope="session")
def mission_result():
    from vinescout.mission.run import run_mission

    return run_mission(SMALL, small_field(), workers=1)


@pytest.fixture(scope="session")
def mission_folder(tmp_path_factory, mission_result) -> Path:
    """A whole mission output folder, without its page."""
    from vinescout.mission.output import write_mission

    out = tmp_path_factory.mktemp("viewer") / "mission"
    write_mission(out, mission_result, _record())
    return out


@pytest.fixture(scope="session")
def geo_folder(tmp_path_factory, mission_result) -> Path:
    """The same mission with a geographic origin: its GeoJSON files in lon/lat."""
    from vinescout.mission.output import write_mission
    from vinescout.world.geo import GeoFrame

    world = mission_result.world
    placed = dataclasses.replace(world, meta={**world.meta, "geo": GeoFrame(*ORIGIN).to_dict()})
    out = tmp_path_factory.mktemp("viewer") / "geo"
    write_mission(out, dataclasses.replace(mission_result, world=placed), _record())
    return out


@pytest.fixture(scope="session")
def flight_folder(tmp_path_factory) -> Path:
    """A `vinescout fly` folder (env1, 5 % barrels, planner W), without its GIF."""
    from vinescout.experiments.fly import fly, write_flight
    from vinescout.mission.scenario import ScenarioConfig, build_scenario

    scenario = build_scenario(ScenarioConfig(env="env1", barrel_percent=5.0, seed=0))
    result = fly(scenario, "W", seed=0)
    out = tmp_path_factory.mktemp("viewer") / "fly"
    write_flight(out, scenario, result, {"vinescout": "test"}, gif=False)
    return out


def copy_folder(src: Path, dst: Path) -> Path:
    """A private copy of a session folder, for a test that breaks or rewrites it."""
    shutil.copytree(src, dst)
    return dst


def chromium_path() -> str | None:
    """The Chromium to test with: $VINESCOUT_CHROMIUM, else the first on PATH."""
    given = os.environ.get("VINESCOUT_CHROMIUM")
    if given:
        return given
    return next((p for p in map(shutil.which, BROWSERS) if p), None)


@pytest.fixture(scope="session")
def browser():
    """Headless Chromium through Playwright, pointed at the system's browser (CI runs as
    root, hence --no-sandbox)."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install -e "
                                   "'.[test]')")
    exe = chromium_path()
    if exe is None:
        pytest.skip(f"no Chromium found (none of {', '.join(BROWSERS)} on PATH, VINESCOUT_CHROMIUM unset); "
                    "`apt-get install chromium` (as .ci/run does) to run the browser tests")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, headless=True, args=["--no-sandbox", "--disable-gpu"])
        yield b
        b.close()
