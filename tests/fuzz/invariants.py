"""The invariants every fuzz case is judged by, and the tally of a run.

Every call of a public function ends in exactly one of:

* a **typed error**: a subclass of ``bclss_runtime.errors.BclssError`` whose message names
  the culprit (vertex / face / edge / array / parameter / file), inputs unchanged;
* a **correct result**: returned normally, inputs unchanged, and the test's checks of
  the value against independent truth passed;
* a **defect**: anything else (untyped exception, crash, timeout, modified input, wrong
  value, message naming no culprit). :func:`defect` records it under a short key and
  fails the test with a precise message.

The counts are printed at the end of the session (``conftest.py``) and written as JSON
to ``$BCLSS_FUZZ_REPORT`` if that is set.
"""

import re

__all__ = ["TALLY", "defect", "record_correct", "record_typed", "expect_typed_error", "expect_ok", "names_culprit",
           "names_word", "check_unmodified"]

TALLY = {"cases": 0, "typed_errors": 0, "correct_results": 0, "defects": {}}


def defect(key, message):
    """Record a defect and fail the current test (AssertionError)."""
    TALLY["cases"] += 1
    entry = TALLY["defects"].setdefault(key, {"count": 0, "example": message})
    entry["count"] += 1
    if len(message) <= len(entry["example"]):  # hypothesis shrinks: keep the smallest
        entry["example"] = message
    raise AssertionError(f"DEFECT [{key}] {message}")


def record_correct():
    TALLY["cases"] += 1
    TALLY["correct_results"] += 1


def record_typed():
    TALLY["cases"] += 1
    TALLY["typed_errors"] += 1


def check_unmodified(out, where):
    if out.modified:
        defect("input-modified", f"{where} modified its input ({', '.join(out.modified)}); inputs must never change")


def _number(x):
    return rf"(?<![\w.]){int(x)}(?![\w.])"


def names_culprit(message, culprits):
    """True if ``message`` names one of ``culprits`` (see InvalidCase.culprits).

    A vertex is named as ``vertex 5`` / ``vertices 3, 5`` / ``vertex index 5``; a face as
    ``face 4`` / ``faces [1, 4]``; an edge by its two vertices ``(3, 7)`` (either order)
    or ``edge ... 3 ... 7``; an array as ``V`` / ``F`` (or the words vertices / faces).
    """
    for v in culprits.get("vertex", ()):
        if re.search(rf"\bvert(?:ex|ices)\b(?: index)?[\s:#]*(?:\d+,\s*)*{_number(v)}", message):
            return True
    for f in culprits.get("face", ()):
        if re.search(rf"\bfaces?\b[\s:#\[]*(?:\d+,\s*)*{_number(f)}", message):
            return True
    for a, b in culprits.get("edge", ()):
        for x, y in ((a, b), (b, a)):
            if re.search(rf"\(\s*{int(x)}\s*,\s*{int(y)}\s*\)", message) or re.search(
                    rf"\bedge\b[^.;]*?{_number(x)}[^.;]*?{_number(y)}", message):
                return True
    for name in culprits.get("array", ()):
        word = {"V": r"\bV\b|\bvert(?:ex|ices)\b|\bpoints?\b", "F": r"\bF\b|\bfaces?\b|\btriangles?\b"}[name]
        if re.search(word, message):
            return True
    return False


def names_word(message, *words):
    """True if one of ``words`` occurs in ``message`` as a whole word (case-insensitive)."""
    return any(re.search(rf"(?<![\w]){re.escape(str(w))}(?![\w])", message, re.IGNORECASE) for w in words)


def expect_typed_error(out, where, *, key, culprit=None, culprit_text="", error_names=None, record=True):
    """Judge an outcome that must be a typed error.

    Parameters
    ----------
    out : Outcome
    where : str
        The call, for messages (e.g. ``"subdivide(V, F, levels=100) on a tetrahedron"``).
    key : str
        Defect key if it is not.
    culprit : callable(str) -> bool, optional
        Whether the message names the culprit.
    culprit_text : str
        What the message should name, for the failure message.
    error_names : tuple of str, optional
        Acceptable exception class names (e.g. ``("MeshError",)``); default any BclssError.
    """
    check_unmodified(out, where)
    if out.kind != "error":
        defect(key, f"{where}: {out.describe()}; wanted a typed error"
               + (f" ({'/'.join(error_names)})" if error_names else "")
               + (f" naming {culprit_text}" if culprit_text else ""))
    if not out.typed:
        defect(f"{key}:untyped", f"{where}: untyped {out.exc_type}: {out.message!r}; wanted a BclssError subclass"
               + (f" ({'/'.join(error_names)})" if error_names else "") + f"\n{out.trace[-1500:]}")
    if error_names and not set(error_names) & set(out.exc_mro):
        defect(f"{key}:wrong-type", f"{where}: raised {out.exc_type} ({out.message!r}); wanted {'/'.join(error_names)}")
    if culprit is not None and not culprit(out.message):
        defect(f"{key}:culprit", f"{where}: {out.exc_type.rsplit('.', 1)[-1]} {out.message!r} does not name "
               f"{culprit_text or 'the culprit'}")
    if record:
        record_typed()


def expect_ok(out, where, *, key):
    """The value of an outcome that must be a normal return (else a defect)."""
    check_unmodified(out, where)
    if out.kind != "ok":
        detail = f"\n{out.trace[-1500:]}" if out.kind == "error" and not out.typed else ""
        defect(key, f"{where}: {out.describe()}; wanted a result{detail}")
    return out.value
