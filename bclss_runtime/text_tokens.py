"""Vectorised tokenising and number parsing for the text mesh formats (OBJ, OFF, ASCII PLY / STL).

A whole file is split into whitespace-separated tokens with numpy (no Python loop over
lines or tokens): token start byte offsets, and for every non-empty line the
index of its first token, one past its last token and its 1-based line number in the
file. Numbers are then parsed from the token offsets in bulk: floats by numpy's
correctly rounded string-to-float cast of fixed-width byte strings, integers by
vectorised digit arithmetic.

Bad tokens raise :class:`BadToken` carrying the token's index, so the format readers
can name the line and the text at fault. :func:`write_rows` is the writing side: rows of
numbers formatted a chunk at a time by one ``%`` operation.
"""

from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

__all__ = ["Tokens", "BadToken", "tokenize", "token_text", "parse_floats", "parse_ints",
           "line_ranges", "keyword_is", "token_lengths", "quick_lengths", "line_of_token", "write_rows",
           "parse_line_block", "PLAIN_INT_BYTES", "PLAIN_FLOAT_BYTES"]

_PAD = 64  # bytes of zeros after the data: room for fixed-width token windows
_MAX_FLOAT_CHARS = 40  # longer float tokens go the slow (Python float) way
_MAX_INT_DIGITS = 18  # fits int64 without overflow


class BadToken(Exception):
    """Token ``index`` (into :attr:`Tokens.start`) cannot be read as the number asked for."""

    def __init__(self, index, what):
        super().__init__(index, what)
        self.index = int(index)
        self.what = what


class LineNumbers:
    """1-based line numbers of some lines, computed only when looked at (for messages).

    Parameters
    ----------
    line_breaks : (b,) int64 array
        Byte offsets of the file's newlines.
    starts : (k,) int64 array
        Byte offset (in the file) of each line's first token.
    offset : int
        Added to every number (lines before the tokenised part of the file).
    """

    def __init__(self, line_breaks, starts, offset=0):
        self.line_breaks, self.starts, self.offset = line_breaks, starts, int(offset)

    def __getitem__(self, i):
        if isinstance(i, slice) or np.ndim(i):
            return LineNumbers(self.line_breaks, self.starts[i], self.offset)
        return int(np.searchsorted(self.line_breaks, self.starts[i])) + 1 + self.offset

    def __add__(self, k):
        return LineNumbers(self.line_breaks, self.starts, self.offset + k)

    def __len__(self):
        return self.starts.size

    def __array__(self, dtype=None, copy=None):
        out = np.searchsorted(self.line_breaks, self.starts) + 1 + self.offset
        return out if dtype is None else out.astype(dtype)

    def tolist(self):
        return np.asarray(self).tolist()

    def __iter__(self):
        return iter(self.tolist())


class Tokens(NamedTuple):
    """Tokens of a text file.

    Attributes
    ----------
    buf : (N + 128,) uint8 array
        The file's bytes between 64 zero bytes of padding on either side.
    start : (t,) int64 array
        Offset in ``buf`` of each token (a token ends at the next byte <= 32, see
        :func:`token_lengths`).
    line_first, line_stop : (L,) int64 arrays
        For each line that has tokens (after comments are cut): index of its first token
        and one past its last one.
    line_no : LineNumbers
        1-based line number of each of those lines in the file (computed when indexed).
    """

    buf: np.ndarray
    start: np.ndarray
    line_first: np.ndarray
    line_stop: np.ndarray
    line_no: LineNumbers


def tokenize(data, *, comments=b"#", continuation=False):
    """Split ``data`` into tokens and lines.

    Parameters
    ----------
    data : bytes
        The file contents (NUL-free text; any line ending: LF, CRLF or CR alone).
    comments : bytes or None
        A token starting with this byte cuts the rest of its line (``None``: no comments).
    continuation : bool
        A backslash at the end of a line joins the next line to it (OBJ).

    Returns
    -------
    tokens : Tokens
    """
    if b"\n" not in data and b"\r" in data:  # old Mac line ends
        data = data.replace(b"\r", b"\n")
    line_breaks = np.flatnonzero(np.frombuffer(data, dtype=np.uint8) == 10)
    newline = line_breaks
    if continuation and b"\\" in data:  # same-length replacement keeps every offset
        data = data.replace(b"\\\r\n", b"   ").replace(b"\\\n", b"  ")
        newline = None
    buf = np.frombuffer(data, dtype=np.uint8)
    ws = buf <= 32  # space and every control byte separate tokens
    start = np.flatnonzero(ws[:-1] > ws[1:])
    start += 1
    del ws
    if buf.size and buf[0] > 32:
        start = np.concatenate([[0], start])
    n_tok = start.size
    if newline is None:  # the joined lines' breaks are gone
        newline = np.flatnonzero(buf == 10)
    first = np.zeros(n_tok + 1, dtype=bool)
    first[np.searchsorted(start, newline)] = True
    first[0] = True
    line_first = np.flatnonzero(first[:n_tok])
    line_stop = np.append(line_first[1:], n_tok)
    if comments is not None and n_tok:
        hashes = np.flatnonzero(buf[start] == comments[0])
        if hashes.size:
            line = np.searchsorted(line_first, hashes, side="right") - 1
            is_first_hash = np.ones(hashes.size, dtype=bool)
            is_first_hash[1:] = line[1:] != line[:-1]
            line_stop[line[is_first_hash]] = hashes[is_first_hash]
            keep = line_stop > line_first
            line_first, line_stop = line_first[keep], line_stop[keep]
    line_no = LineNumbers(line_breaks, start[line_first])
    pad = np.zeros(_PAD, dtype=np.uint8)
    return Tokens(np.concatenate([pad, buf, pad]), start + _PAD, line_first, line_stop, line_no)


def token_lengths(tokens, index, limit=_PAD - 1, stop=None):
    """Length in bytes of each token, or ``limit + 1`` for a token longer than ``limit``.

    Parameters
    ----------
    tokens : Tokens
    index : (k,) int64 array
    limit : int
        At most ``_PAD - 1`` (63).
    stop : int, optional
        A byte value that also ends the token (e.g. ``ord("/")``).

    Returns
    -------
    length : (k,) int64 array
    """
    index = np.asarray(index, dtype=np.int64)
    length = np.full(index.size, limit + 1, dtype=np.int64)
    todo = np.arange(index.size)
    width = 8 if stop is not None else 16
    while todo.size:
        width = min(width, limit + 1)
        win = _windows(tokens, index[todo], width)
        term = win <= 32
        if stop is not None:
            term |= win == stop
        first = np.argmax(term, axis=1)
        found = term[np.arange(todo.size), first]
        if found.all():
            length[todo] = first
            break
        length[todo[found]] = first[found]
        todo = todo[~found]
        if width > limit:
            break
        width *= 2
    return length


def token_text(tokens, index, limit=40):
    """The text of token ``index`` (for messages), shortened to ``limit`` characters."""
    s = int(tokens.start[index])
    n = int(token_lengths(tokens, [index])[0])
    text = bytes(tokens.buf[s:s + min(n, limit)]).decode("utf-8", "replace")
    return text + ("..." if n > limit else "")


def line_of_token(tokens, index):
    """1-based line number of token ``index``."""
    line = np.searchsorted(tokens.line_first, index, side="right") - 1
    return tokens.line_no[int(line)]


def line_ranges(first, count):
    """Indices ``first[i] + j`` for ``0 <= j < count[i]``, concatenated over ``i``.

    Parameters
    ----------
    first, count : (k,) int64 arrays

    Returns
    -------
    index : (count.sum(),) int64 array
    """
    count = np.asarray(count, dtype=np.int64)
    total = int(count.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.cumsum(count) - count
    return np.repeat(np.asarray(first, dtype=np.int64) - offsets, count) + np.arange(total, dtype=np.int64)


def _windows(tokens, index, width):
    """``(k, width)`` uint8 array (a writable copy): ``width`` bytes from each token's start."""
    return sliding_window_view(tokens.buf, width)[tokens.start[index]]


def keyword_is(tokens, index, word):
    """Boolean mask: token ``index[i]`` equals ``word`` (ASCII, case-insensitive)."""
    index = np.asarray(index, dtype=np.int64)
    word = word.lower()
    if not index.size:
        return np.zeros(0, dtype=bool)
    win = _windows(tokens, index, len(word) + 1)
    return (win[:, -1] <= 32) & ((win[:, :-1] | 0x20) == np.frombuffer(word, dtype=np.uint8)).all(axis=1)


def parse_floats(tokens, index, what="number"):
    """Parse tokens as float64 (correctly rounded, as Python's ``float``).

    Parameters
    ----------
    tokens : Tokens
    index : (k,) int64 array
        Token indices.
    what : str
        What the numbers are, for :class:`BadToken`.

    Returns
    -------
    values : (k,) float64 array

    Raises
    ------
    BadToken
        The first token that is not a number (``nan`` and ``inf`` are numbers here:
        finiteness is the validator's check).
    """
    index = np.asarray(index, dtype=np.int64)
    out = np.empty(index.size, dtype=np.float64)
    if not index.size:
        return out
    length = quick_lengths(tokens, index, _MAX_FLOAT_CHARS)
    long = length > _MAX_FLOAT_CHARS
    short = np.flatnonzero(~long) if long.any() else slice(None)
    if index[short].size:
        L = length[short]
        width = int(L.max())
        win = _windows(tokens, index[short], width)
        win[np.arange(width) >= L[:, None]] = 0
        try:
            out[short] = win.view(f"S{width}").ravel().astype(np.float64)
        except ValueError:
            _first_bad(tokens, index[short], float, what)
    for i in np.flatnonzero(long):  # rare: absurdly long numerals
        out[i] = _parse_one(tokens, index[i], float, what)
    return out


def quick_lengths(tokens, index, limit=_PAD - 1):
    """Token lengths as :func:`token_lengths`, first guessed from the next token's start.

    A token followed by one separator byte (or ``\\r\\n``) has length ``start[i+1] -
    start[i] - 1`` (or ``- 2``); the guess is checked (a byte > 32 before the end, one
    <= 32 at it) and the tokens where it fails are measured by :func:`token_lengths`.
    """
    index = np.asarray(index, dtype=np.int64)
    last = tokens.start.size - 1
    nxt = tokens.start[np.minimum(index + 1, last)]
    nxt[index == last] = tokens.buf.size - _PAD + 1  # the last token: up to the end padding
    start = tokens.start[index]
    buf = tokens.buf
    length = nxt - start - 1
    ok = (length > 0) & (buf[np.maximum(start + length - 1, 0)] > 32) & (buf[start + length] <= 32)
    if not ok.all():
        two = ~ok & (length > 1)
        two[two] = (buf[start[two] + length[two] - 2] > 32) & (buf[start[two] + length[two] - 1] <= 32)
        length[two] -= 1
        ok |= two
    bad = np.flatnonzero(~ok)
    if bad.size:
        length[bad] = token_lengths(tokens, index[bad], limit)
    return np.minimum(length, limit + 1)


def _token_bytes(tokens, i):
    s = int(tokens.start[i])
    n = int(token_lengths(tokens, [i])[0])
    if n > _PAD - 1:  # find the end the slow way
        e = s
        while e < tokens.buf.size and tokens.buf[e] > 32:
            e += 1
        n = e - s
    return bytes(tokens.buf[s:s + n])


def _parse_one(tokens, i, conv, what):
    try:
        return conv(_token_bytes(tokens, i))
    except ValueError:
        raise BadToken(i, what) from None


def _first_bad(tokens, index, conv, what, chunk=4096):
    """Find and raise the first token of ``index`` that ``conv`` rejects."""
    for lo in range(0, index.size, chunk):
        part = index[lo:lo + chunk]
        try:
            np.array([_token_bytes(tokens, i) for i in part]).astype(np.float64 if conv is float else np.int64)
        except ValueError:
            for i in part:
                _parse_one(tokens, i, conv, what)
    raise AssertionError("no bad token found")  # pragma: no cover - numpy and Python disagree


def parse_ints(tokens, index, what="integer", stop_at_slash=False):
    """Parse tokens as int64 (optional sign, decimal digits).

    Parameters
    ----------
    tokens : Tokens
    index : (k,) int64 array
    what : str
        For :class:`BadToken`.
    stop_at_slash : bool
        Read only the part before the first ``/`` (OBJ ``v/vt/vn`` references).

    Returns
    -------
    values : (k,) int64 array

    Raises
    ------
    BadToken
        The first token (or part before ``/``) that is not an integer, or has more than
        18 digits.
    """
    index = np.asarray(index, dtype=np.int64)
    if not index.size:
        return np.zeros(0, dtype=np.int64)
    length = quick_lengths(tokens, index, _MAX_INT_DIGITS + 1)
    if stop_at_slash:
        width = int(min(length.max(), _MAX_INT_DIGITS + 1))
        slash = (_windows(tokens, index, width) == 47) & (np.arange(width) < length[:, None])
        length = np.where(slash.any(axis=1), np.argmax(slash, axis=1), length)
    c0 = tokens.buf[tokens.start[index]]
    signed = (c0 == 45) | (c0 == 43)
    n_digits = length - signed
    bad = (n_digits <= 0) | (n_digits > _MAX_INT_DIGITS)
    width = int(min(n_digits.max(), _MAX_INT_DIGITS))
    # right-align the digits: window ending at the token's last digit, '0' before its first
    end = tokens.start[index] + np.minimum(length, signed + width)
    win = sliding_window_view(tokens.buf, width)[end - width]
    lead = width - np.minimum(n_digits, width)
    win[np.arange(width) < lead[:, None]] = 48
    win -= np.uint8(48)  # a non-digit wraps above 9
    bad |= (win > 9).any(axis=1)
    if bad.any():
        raise BadToken(index[np.argmax(bad)], what)
    value = np.zeros(index.size, dtype=np.int64)
    for c in range(width):
        value *= 10
        value += win[:, c]
    value[c0 == 45] *= -1
    return value


_SPACES = b"\t\n\x0b\x0c\r "  # the whitespace both parsers agree on
PLAIN_INT_BYTES = _SPACES + b"0123456789+-"
"""The bytes of a run of plain decimal integers (and whitespace)."""
PLAIN_FLOAT_BYTES = PLAIN_INT_BYTES + b".eE"
"""The bytes of a run of plain decimal numbers (and whitespace)."""


def parse_line_block(tokens, lines, n_values, dtype):
    """All argument tokens of consecutive lines as numbers in one C pass, or None.

    The fast path of :func:`parse_floats` / :func:`parse_ints` for the common layout of
    text mesh files: a block of lines each made of a one-byte keyword (``v``, ``f``)
    followed by plain decimal numbers. The block's bytes are copied, the keywords blanked,
    and the copy parsed by ``np.fromstring(..., sep=" ")`` (correctly rounded, as Python's
    ``float``). Anything else in the block (a comment, a ``/``, a letter, ``nan``, a
    token that is not one whole number, a number of 18 or more digits) returns None, and
    the caller takes the general path, which names the token at fault.

    Parameters
    ----------
    tokens : Tokens
    lines : (k,) int64 array
        Indices into ``tokens.line_first`` of the lines, ascending and consecutive; the
        first token of each is one byte long (the caller checked it).
    n_values : int
        The number of argument tokens of these lines (tokens after the keywords).
    dtype : {numpy.float64, numpy.int64}

    Returns
    -------
    values : (n_values,) array of ``dtype``, or None

    Notes
    -----
    Every token yields at least one number or a parse error, and two numbers need a
    separator between them, so ``n_values`` numbers from ``n_values`` tokens means one
    number per token, each token read whole: the values are those of the general path.
    """
    lines = np.asarray(lines, dtype=np.int64)
    if lines.size == 0 or int(lines[-1]) - int(lines[0]) + 1 != lines.size:
        return None
    first = tokens.line_first[lines[0]]
    after = int(lines[-1]) + 1
    lo = int(tokens.start[first])
    hi = (int(tokens.start[tokens.line_first[after]]) if after < tokens.line_first.size
          else tokens.buf.size - _PAD)
    block = tokens.buf[lo:hi].copy()
    block[tokens.start[tokens.line_first[lines]] - lo] = 32  # the keywords
    is_float = np.dtype(dtype).kind == "f"
    text = block.tobytes()
    del block
    if text.translate(None, PLAIN_FLOAT_BYTES if is_float else PLAIN_INT_BYTES):
        return None  # some other byte: a comment, '/', a letter, ...
    try:
        values = np.fromstring(text, dtype=dtype, sep=" ")
    except ValueError:  # a token that is no whole number
        return None
    if values.size != n_values:
        return None
    if not is_float and values.size and max(int(values.max()), -int(values.min())) >= 10 ** _MAX_INT_DIGITS:
        return None  # too many digits (or saturated): the general path says so
    return values


def write_rows(fh, fmt, rows, chunk=1 << 17, offset=0):
    """Write ``fmt % tuple(row)`` for every row, one formatting call per chunk of rows.

    Parameters
    ----------
    fh : binary file object
    fmt : str
        Line format, e.g. ``"v %r %r %r\\n"`` (``%r`` of a Python float is its shortest
        round-trip representation).
    rows : (k, c) array
    chunk : int
        Rows per formatting call (bounds the memory of the Python objects involved).
    offset : int
        Added to every value (``1`` writes 0-based indices 1-based), chunk by chunk.
    """
    for lo in range(0, rows.shape[0], chunk):
        part = rows[lo:lo + chunk] + offset if offset else rows[lo:lo + chunk]
        fh.write(((fmt * part.shape[0]) % tuple(part.ravel().tolist())).encode("ascii"))
