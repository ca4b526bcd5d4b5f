"""Several laws' scorecards of one campaign side by side, from their ``results.json``:
``python -m tools.campaigns.compare DIR [DIR ...]`` prints the Markdown table the README
quotes (per criterion and mode: each law's passed share and worst value)."""

import json
import sys
from pathlib import Path

from tools.campaigns.criteria import Judgment, worst
from tools.campaigns.report import format_value
from tools.campaigns.spec import MODES


def compare(folders: list[Path]) -> str:
    """The table of the campaigns in ``folders`` (one law each, the same campaign)."""
    results = [json.loads((folder / "results.json").read_text()) for folder in folders]
    names = {r["campaign"] for r in results}
    if len(names) != 1:
        raise ValueError(f"the folders hold different campaigns: {sorted(names)}")
    judged = [[Judgment(**j) for j in r["judgments"]] for r in results]
    criteria = list(dict.fromkeys(j.criterion for js in judged for j in js))
    lines = ["| criterion | mode | limit | " + " | ".join(f"`{r['law']}`" for r in results)
             + " |", "|---|---|---|" + "---|" * len(results)]
    for criterion in criteria:
        for mode in MODES:
            cells = [worst(js, criterion, mode) for js in judged]
            if all(c is None for c in cells):
                continue
            limit = next(c["limit"] for c in cells if c is not None)
            lines.append(f"| {criterion} | {mode} | {limit} | " + " | ".join(
                _cell(c, criterion) for c in cells) + " |")
    lines += ["", "| law | verdict | passed | failed | not applicable | wall (s) |",
              "|---|---|---|---|---|---|"]
    for r in results:
        c = r["counts"]
        lines.append(f"| `{r['law']}` | {'PASS' if r['passed'] else 'FAIL'} | {c['passed']} | "
                     f"{c['failed'] + c['error']} | {c['skipped']} | {r['wall_s']:.0f} |")
    return "\n".join(lines)


def _cell(summary: dict | None, criterion: str) -> str:
    if summary is None:
        return "-"
    judged = summary["passed"] + summary["failed"] + summary["error"]
    if not judged:
        return "n/a"
    return f"{summary['passed']}/{judged}, worst {format_value(summary['worst'], criterion)}"


def main(argv: list[str] | None = None) -> int:
    folders = [Path(a) for a in (sys.argv[1:] if argv is None else argv)]
    if not folders:
        print("usage: python -m tools.campaigns.compare DIR [DIR ...]", file=sys.stderr)
        return 2
    print(compare(folders))
    return 0


if __name__ == "__main__":
    sys.exit(main())
