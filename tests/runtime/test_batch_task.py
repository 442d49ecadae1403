"""bclss_runtime.batch_task: one batch job on one mesh, against the library called directly."""

import hashlib

from bclss_runtime.batch_records import FIELDS
from bclss_runtime.batch_task import file_sha256, new_record, run_job
from bclss_runtime.bundled import data_path
from bclss_runtime.classification import classify
from bclss_runtime.correction import correct_mesh
from bclss_runtime.mesh_io import read_mesh


def _job(src, out, task="correct", options=None, digest=None):
    from bclss_runtime.table_file import load_tables

    digest = digest or load_tables().attrs["content_digest"]
    return {"input": str(src), "output": None if out is None else str(out), "tables": None,
            "settings": {"task": task, "options": options or {}, "tables_digest": digest}}


def test_file_sha256_is_hashlibs(tmp_path):
    p = tmp_path / "big.bin"
    p.write_bytes(bytes(range(256)) * 20000)  # 5 MB: several 1 MiB chunks
    assert file_sha256(p) == hashlib.sha256(p.read_bytes()).hexdigest()


def test_new_record_has_every_field_and_only_the_job():
    rec = new_record(_job("/x/m.obj", "/y/m.obj"))
    assert list(rec) == list(FIELDS) and rec["input"] == "/x/m.obj"


def test_correct_job_is_correct_mesh(tmp_path):
    src, out = data_path("bunny.obj"), tmp_path / "b.obj"
    rec = run_job(_job(src, out, options={"method": "symmetric"}))
    res = correct_mesh(*read_mesh(src), method="symmetric")
    assert rec["status"] == "done" and rec["input_sha256"] == file_sha256(src)
    assert (rec["level"], rec["corrected"], rec["after"]) == (res.level, res.vertex.tolist(), res.after.counts())
    assert rec["output_sha256"] == file_sha256(out) and (rec["output_vertices"], rec["output_faces"]) == res.V.shape[:1] + res.F.shape[:1]


def test_classify_job_and_a_bad_mesh(tmp_path):
    rec = run_job(_job(data_path("bunny.obj"), None, task="classify", options={"scheme": "loop"}))
    assert rec["before"] == classify(*read_mesh(data_path("bunny.obj")), scheme="loop").counts() and rec["output"] is None
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    rec = run_job(_job(bad, tmp_path / "o.obj"))
    assert rec["status"] == "failed" and rec["error_class"] == "MeshError" and "9" in rec["error_message"]
    assert not (tmp_path / "o.obj").exists()
    rec = run_job(_job(data_path("bunny.obj"), tmp_path / "p.obj", digest="0" * 64))  # other tables than planned
    assert rec["status"] == "failed" and rec["error_class"] == "TableError" and "0" * 64 in rec["error_message"]
