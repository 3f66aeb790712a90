"""Write the skeleton description of OpenCap's generic LaiUhlrich2022 model that ships with the
runtime (runtime/data/LaiUhlrich2022.skeleton.json), from the .osim in the shared data folder.

    python scripts/make_default_skeleton.py [../shared/data/models/LaiUhlrich2022.osim]
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path

from bige.runtime.skeleton import read_skeleton

REPO = Path(__file__).resolve().parent.parent


def main() -> None:
    default = REPO.parent / "shared/data/models/LaiUhlrich2022.osim"
    source = Path(sys.argv[1]) if len(sys.argv) > 1 else default
    skeleton = read_skeleton(source)
    data = asdict(skeleton) | {"source": "LaiUhlrich2022.osim (stanfordnmbl/opencap-core, Apache-2.0)"}
    out = REPO / "runtime" / "data" / "LaiUhlrich2022.skeleton.json"
    out.write_text(json.dumps(data, indent=None, separators=(",", ":")) + "\n")
    print(f"{out}: {len(skeleton.bodies)} bodies, {len(skeleton.joints)} joints, "
          f"{len(skeleton.contacts)} foot points, {out.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
