"""The generator's tests need its extra (sympy, mpmath): on an install without it (CI's
minimal environment) the whole directory is left out of collection."""

import importlib.util
import shutil

collect_ignore_glob = ["test_*.py"] if importlib.util.find_spec("sympy") is None else []


def shipped_copy_after(directory, shipped_tables, argv):
    """A copy of the shipped table file in ``directory`` after ``bclss-tables argv --tables COPY``."""
    from generator.cli import main

    path = directory / "t.h5"
    shutil.copy(shipped_tables.path, path)
    assert main(list(argv) + ["--tables", str(path)]) == 0
    return path


def edited_copy(src, dst, path, change):
    """A copy of the table file ``src`` at ``dst`` with dataset ``path`` replaced by
    ``change(data)`` (None: removed), written with a fresh digest; loaded."""
    import h5py

    from bclss_runtime.table_file import load_tables
    from generator.table_writer import write_tables

    datasets = {}
    with h5py.File(src, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and name != "contents":
                datasets[name] = (obj[()], dict(obj.attrs))
        f.visititems(visit)
    if change is None:
        del datasets[path]
    else:
        data, attrs = datasets[path]
        datasets[path] = (change(data), attrs)
    write_tables(dst, datasets, "edited copy")
    return load_tables(dst)


def without_groups(path, *groups):
    """Rewrite the table file at ``path`` without the digest ``groups`` (a test's scope: e.g.
    no cell certificates, whose re-proof takes 74 s CPU, where only claims are checked)."""
    from generator.certificate_tables import rewrite_with

    rewrite_with(path, {}, "test fixture: " + ", ".join(groups) + " removed", groups=groups)
    return path
