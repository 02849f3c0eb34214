"""``scripts/bag_repair BAG``: complete a bag whose recorder was killed (SIGKILL, crash), in place,
with :func:`pam_model.bag_repair.repair_bag`: what was intact (the MCAP records before the cut,
the committed sqlite3 rows) is rewritten as a complete, indexed bag with its metadata.yaml; the
damaged file is kept beside it as ``*.damaged``. Prints how many messages and which time span were
recovered and what was cut; ``--json`` prints the same as one JSON object; ``--dry-run`` only
reports. A bag that was closed properly is left as it is.

Exit codes: 0 repaired or already complete, 1 no bag / not a bag / still being recorded / cannot
write, 2 bad usage.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence

from pam_model.bag_io import BagError
from pam_model.bag_repair import RepairReport, repair_bag


def _when(t_s: float) -> str:
    if not math.isfinite(t_s):
        return "-"
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(t_s)) + f".{int(t_s % 1 * 1e3):03d}"


def as_dict(report: RepairReport) -> dict:
    """The report as JSON-ready data (times in s since the epoch, sizes in bytes)."""
    finite = math.isfinite(report.start_s)
    return {
        "path": str(report.path), "action": report.action, "storage": report.storage,
        "storage_file": report.storage_file, "size_bytes": report.size_bytes,
        "intact_bytes": report.intact_bytes, "cut_bytes": report.cut_bytes,
        "messages": report.messages, "start_s": report.start_s if finite else None,
        "end_s": report.end_s if finite else None, "duration_s": report.duration_s,
        "topics": report.topics, "notes": list(report.notes), "kept": list(report.kept),
    }


def format_report(report: RepairReport) -> str:
    """The human-readable report."""
    lines = [
        f"{report.path}: {report.action} ({report.storage}, {report.storage_file})",
        f"  recovered: {report.messages} messages over {report.duration_s:.3f} s, "
        f"{_when(report.start_s)} .. {_when(report.end_s)}",
        f"  cut:       {report.cut_bytes} of {report.size_bytes} bytes of the storage file",
    ]
    lines += [f"  note:      {note}" for note in report.notes]
    if report.kept:
        lines.append(f"  kept:      {', '.join(report.kept)} (the damaged originals; delete them "
                     "when the repaired bag is checked)")
    width = max((len(t) for t in report.topics), default=0)
    lines += [f"    {t:<{width}}  {n:>8}" for t, n in sorted(report.topics.items())]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bag_repair", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="bag directory")
    parser.add_argument("--dry-run", action="store_true", help="report only, write nothing")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    try:
        report = repair_bag(args.bag, dry_run=args.dry_run)
    except (BagError, OSError) as exc:
        print(f"bag_repair: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(as_dict(report), indent=2) if args.json else format_report(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
