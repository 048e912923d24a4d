"""The README's Python examples run as written (in a scratch folder)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_blocks_run(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) >= 3
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)  # noqa: S102
    assert (tmp_path / "out" / "world.geojson").exists()
    assert namespace["r"].cost > 0 and namespace["plan"].within_budget
    assert namespace["ep"].end_reason.value in ("complete", "path_end", "battery")
    assert "hover" in namespace["register_planner"].__globals__["PLANNERS"]
    namespace["register_planner"].__globals__["PLANNERS"].pop("hover")
