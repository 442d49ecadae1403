"""bclss_runtime.batch_records: the records a batch writes and reads back, and its totals."""

import csv
import json

from bclss_runtime.batch_records import (
    FIELDS,
    RECORDS_CSV,
    RECORDS_JSONL,
    VOLATILE,
    format_summary,
    read_previous,
    stable,
    summarize,
    write_records,
)


def _rec(name, status, before=None, after=None, corrected=(), error=None, seconds=1.5):
    r = dict.fromkeys(FIELDS)
    r.update(input=f"/in/{name}", status=status, task="correct", before=before, after=after,
             corrected=list(corrected), uncorrectable=[], seconds=seconds, error_class=error)
    return r


RECORDS = [_rec("a.obj", "done", {"hybrid": 3, "elliptic": 5}, {"hybrid": 0, "elliptic": 8}, [1, 2, 3]),
           _rec("b.obj", "failed", error="MeshError", seconds=0.5),
           _rec("c.obj", "skipped", {"hybrid": 1, "elliptic": 2}, {"hybrid": 0, "elliptic": 3}, [7], seconds=0.0)]


def test_summary_totals_by_hand():
    s = summarize(RECORDS)
    assert (s["inputs"], s["done"], s["failed"], s["skipped"]) == (3, 1, 1, 1)
    nonzero = lambda d: {k: v for k, v in d.items() if v}  # noqa: E731 (every class is listed, 0 or not)
    assert nonzero(s["before"]) == {"hybrid": 4, "elliptic": 7} and nonzero(s["after"]) == {"elliptic": 11}
    assert s["corrected"] == 4 and s["uncorrectable"] == 0 and s["failures"] == {"MeshError": 1}
    assert abs(s["seconds"] - 2.0) < 1e-12
    text = format_summary(s)
    assert "3 inputs: 1 done, 1 failed, 1 skipped" in text


def test_stable_drops_only_the_volatile_fields():
    r = stable(RECORDS[0])
    assert set(r) == set(FIELDS) - set(VOLATILE) and all(r[k] == RECORDS[0][k] for k in r)


def test_written_records_read_back(tmp_path):
    jl, cs = write_records(str(tmp_path), RECORDS)
    assert jl.endswith(RECORDS_JSONL) and cs.endswith(RECORDS_CSV)
    assert [json.loads(line) for line in open(jl)] == RECORDS
    with open(cs, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["input"] for r in rows] == [r["input"] for r in RECORDS]
    assert (rows[0]["before_hybrid"], rows[0]["after_elliptic"], rows[2]["before_elliptic"]) == ("3", "8", "2")
    assert rows[1]["status"] == "failed" and rows[1]["error_class"] == "MeshError"
    prev = read_previous(str(tmp_path))
    assert prev == {r["input"]: r for r in RECORDS}
    assert read_previous(str(tmp_path / "nothing")) == {}
