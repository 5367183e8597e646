"""The committed reports stay readable and name no machine: each docs/RESULTS*.md at most 60 KB
(the commands behind its numbers live in its record, docs/runs/*.json), none of docs/ holds an
absolute path of the machine that made it, and each report names the record it is written again
from, a record of the current format."""

from __future__ import annotations

import json
import re
from pathlib import Path

from test_readme import MACHINE_PATH

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
MAX_REPORT_BYTES = 60 * 1024
REPORTS = sorted(DOCS.glob("RESULTS*.md"))
RECORDS = sorted((DOCS / "runs").glob("*.json"))


def test_there_are_reports_and_records():
    assert REPORTS and RECORDS


def test_each_report_is_at_most_60_kb():
    big = {p.name: p.stat().st_size for p in REPORTS if p.stat().st_size > MAX_REPORT_BYTES}
    assert not big, (
        f"reports over {MAX_REPORT_BYTES} bytes: {big}; the per-command details belong in the record"
    )


def test_docs_hold_no_absolute_path_of_a_machine():
    hits = []
    for path in sorted(DOCS.rglob("*")):
        if path.suffix not in (".md", ".json", ".py", ".txt") or not path.is_file():
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if MACHINE_PATH.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{n}: {MACHINE_PATH.search(line).group(0)}...")
    assert not hits, "absolute machine paths in docs/:\n" + "\n".join(hits[:20])


def test_each_report_names_its_record_and_each_record_is_of_the_current_format():
    for report in REPORTS:
        commands = re.findall(r"^pfm-benchmark .*--report-only.*$", report.read_text(), re.MULTILINE)
        assert len(commands) == 1, f"{report.name}: one command writes it again from its record"
        record = re.search(r"--results-json (\S+)", commands[0]).group(1)
        assert (ROOT / record).is_file(), f"{report.name} names {record}, which is not there"
        assert f"--results docs/{report.name} " in commands[0], (
            f"{report.name}: the command writes another file"
        )
    for record in RECORDS:
        assert json.loads(record.read_text()).get("format") == 2, (
            f"{record.name}: an old record; read and write it again"
        )
