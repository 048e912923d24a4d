"""``python -m vinescout.onboard tables|encounters``: regenerate the C tables or the
recorded encounters (both are committed; tests check the tables are current)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def main(argv: list[str]) -> int:
    if argv == ["tables"]:
        from vinescout.onboard.build import onboard_dir
        from vinescout.onboard.tables import tables_c

        path = onboard_dir() / "src" / "vs_tables.c"
        path.write_text(tables_c(), encoding="utf-8")
        print(f"wrote {path}")
        return 0
    if argv == ["encounters"]:
        from vinescout.onboard.vectors import ENCOUNTERS_FILE, record_encounters

        data = record_encounters()
        ENCOUNTERS_FILE.parent.mkdir(exist_ok=True)
        np.savez_compressed(ENCOUNTERS_FILE, **data)
        print(f"wrote {len(data['yaw'])} encounters to {Path(ENCOUNTERS_FILE)}")
        return 0
    print("usage: python -m vinescout.onboard tables|encounters", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
