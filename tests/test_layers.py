"""The layers import only downward (docs/architecture.md): a fresh interpreter that imports
one layer must not have loaded the layers it must not know about."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

FORBIDDEN = {
    "vinescout.world": ("vinescout.planning", "vinescout.sensing", "vinescout.sim", "vinescout.mission",
                        "vinescout.cli", "vinescout.detection"),
    "vinescout.sensing": ("vinescout.planning", "vinescout.sim", "vinescout.mission", "vinescout.cli"),
    "vinescout.planning": ("vinescout.sim", "vinescout.mission", "vinescout.cli", "vinescout.detection"),
    "vinescout.sim": ("vinescout.mission", "vinescout.experiments", "vinescout.cli", "vinescout.detection"),
    "vinescout.mission": ("vinescout.experiments", "vinescout.cli"),
}


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layer_does_not_import_what_it_must_not_know(layer):
    code = (f"import importlib, json, pkgutil, sys; m = importlib.import_module({layer!r}); "
            "[importlib.import_module(x.name) for x in pkgutil.walk_packages(m.__path__, m.__name__ + '.') "
            "if not x.name.split('.')[-1].startswith('_')]; print(json.dumps(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    loaded = json.loads(out.strip().splitlines()[-1])
    bad = sorted(m for m in loaded if m.startswith(FORBIDDEN[layer]))
    assert not bad, f"{layer} pulls in {bad}"
