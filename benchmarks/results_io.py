"""Where the benchmarks put their figures: benchmarks/results/NAME.json and NAME.md."""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def save(name: str, report: dict, markdown: str | None = None) -> None:
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{name}.json").write_text(json.dumps(report, indent=1) + "\n")
    if markdown is not None:
        (RESULTS / f"{name}.md").write_text(markdown)
        print(markdown)
