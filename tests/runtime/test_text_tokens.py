"""The vectorised tokeniser and number parsers (bclss_runtime.text_tokens) against Python's
own ``str.split``, ``float`` and ``int``."""

import numpy as np
import pytest

from bclss_runtime.text_tokens import (BadToken, keyword_is, line_of_token, parse_floats, parse_ints, parse_line_block,
                                       token_lengths, token_text, tokenize)


def random_text(seed, n_lines=400):
    rng = np.random.default_rng(seed)
    words = ["v", "f", "12", "-3", "+4.5e-3", "1/2/3", "#", "#c", "x", "\u00e9t\u00e9", "0.1", "1e308", "-0"]
    seps = [" ", "  ", "\t", " \t ", "\r", "\x0b"]
    lines = []
    for _ in range(n_lines):
        k = rng.integers(0, 7)
        lines.append("".join(str(rng.choice(seps)) + str(rng.choice(words)) for _ in range(k)) + str(rng.choice(seps)))
    return "\n".join(lines).encode()


@pytest.mark.parametrize("seed", range(5))
def test_tokens_and_lines_match_python(seed):
    data = random_text(seed)
    tok = tokenize(data, comments=b"#")
    expected = []  # (line number, tokens before a '#'-token)
    for no, line in enumerate(data.split(b"\n"), start=1):
        words = []
        for w in line.replace(b"\x0b", b" ").replace(b"\r", b" ").split():
            if w.startswith(b"#"):
                break
            words.append(w)
        if words:
            expected.append((no, words))
    got = []
    for first, stop, no in zip(tok.line_first, tok.line_stop, tok.line_no):
        got.append((int(no), [token_text(tok, i, 100).encode() for i in range(first, stop)]))
    assert got == expected


def test_continuation_keeps_line_numbers():
    data = b"v 1 \\\n 2 3\nf 1 \\\r\n2 3\n\nv 4 5 6\n"
    tok = tokenize(data, continuation=True)
    assert tok.line_no.tolist() == [1, 3, 6]
    assert (tok.line_stop - tok.line_first).tolist() == [4, 4, 4]
    assert line_of_token(tok, 5) == 3


def test_parse_floats_equals_python_float():
    rng = np.random.default_rng(7)
    x = rng.standard_normal(5000) * 10.0 ** rng.integers(-320, 309, 5000)
    x = x.tolist()
    texts = [repr(v) for v in x] + ["%.17g" % v for v in x[:1000]] + ["%.3e" % v for v in x[:1000]]
    u = rng.standard_normal(3000) * 10.0 ** rng.integers(-8, 9, 3000)
    texts += ["%.6f" % v for v in u] + ["%.15g" % v for v in u] + ["%.16g" % v for v in u]  # plain decimals
    texts += ["%.*f" % (k, v) for k, v in zip(rng.integers(0, 16, 3000).tolist(), (u / 10.0 ** rng.integers(0, 8, 3000)).tolist())]
    texts += ["1", "-0", "+.5", "5.", "-.0", "999999999999999", "9999999999999999", "0.999999999999999",
              "1E+3", "inf", "-nan", "0.000000000000000000000000000001234", "123456789012345.", ".000000000000001"]
    tok = tokenize(" ".join(texts).encode())
    got = parse_floats(tok, np.arange(len(texts)))
    want = np.array([float(t) for t in texts])
    assert np.array_equal(got.view(np.uint64)[~np.isnan(want)], want.view(np.uint64)[~np.isnan(want)])
    assert np.isnan(got[np.isnan(want)]).all()


def test_parse_floats_long_token_and_errors():
    long = "0." + "0" * 50 + "1"
    tok = tokenize(f"1.5 {long} 2 abc".encode())
    assert parse_floats(tok, [0, 1, 2]).tolist() == [1.5, float(long), 2.0]
    assert token_lengths(tok, [1], 40)[0] == 41  # longer than the limit
    with pytest.raises(BadToken) as info:
        parse_floats(tok, [0, 3, 1])
    assert info.value.index == 3 and token_text(tok, 3) == "abc"


def test_parse_ints_equals_python_int():
    rng = np.random.default_rng(8)
    vals = np.concatenate([rng.integers(-10**18 + 1, 10**18, 2000), rng.integers(-5, 5, 200)])
    texts = [str(v) for v in vals] + ["+7", "007", "-0"]
    tok = tokenize(" ".join(texts).encode())
    assert parse_ints(tok, np.arange(len(texts))).tolist() == [int(t) for t in texts]
    refs = ["12/3/4", "5//6", "-7/1", "8", "123456789/1/1"]
    tok = tokenize(" ".join(refs).encode())
    assert parse_ints(tok, np.arange(5), stop_at_slash=True).tolist() == [12, 5, -7, 8, 123456789]


@pytest.mark.parametrize("bad", ["1.0", "1e3", "x", "+", "-", "/3", "12a", "1" * 19, "0x10"])
def test_parse_ints_rejects(bad):
    tok = tokenize(f"1 {bad} 2".encode())
    with pytest.raises(BadToken) as info:
        parse_ints(tok, [0, 1, 2], stop_at_slash=True)
    assert info.value.index == 1


def test_keyword_is():
    tok = tokenize(b"facet FACET facets endfacet vertex fac")
    assert keyword_is(tok, np.arange(6), b"facet").tolist() == [True, True, False, False, False, False]


def _block(lines_text, keyword=b"v"):
    """Tokens of ``lines_text`` and the indices of its ``keyword`` lines."""
    tok = tokenize(lines_text, comments=b"#", continuation=True)
    kw = tok.buf[tok.start[tok.line_first]]
    single = tok.buf[tok.start[tok.line_first] + 1] <= 32
    return tok, np.flatnonzero(single & (kw == keyword[0]))


@pytest.mark.parametrize("seed", range(3))
def test_line_block_floats_equal_python_float_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(3000) * np.exp2(rng.integers(-1070, 1020, 3000))
    x[::97] = 0.0
    x[1::97] = -0.0
    forms = ["%r", "%.17g", "%.8f", "%e", "%+.3E", "%.0f."]
    words = [(forms[i % len(forms)] % v).replace("inf", "1e999") for i, v in enumerate(x.tolist())]
    words[5] = ".5"
    words[6] = "-.25e-3"
    text = "".join(f"v {words[i]}  {words[i + 1]}\t{words[i + 2]}\r\n" for i in range(0, 3000, 3)).encode()
    tok, lines = _block(b"o thing\n" + text + b"f 1 2 3\n")
    got = parse_line_block(tok, lines, 3000, np.float64)
    expected = np.array([float(w) for w in words])
    assert got is not None
    assert np.array_equal(got.view(np.int64), expected.view(np.int64))  # bits, signed zeros too
    general = parse_floats(tok, (tok.line_first[lines][:, None] + np.arange(1, 4)).ravel())
    assert np.array_equal(general.view(np.int64), got.view(np.int64))


def test_line_block_ints_equal_python_int():
    rng = np.random.default_rng(1)
    vals = rng.integers(-10**17, 10**17, 999)
    vals[1::3] = np.abs(vals[1::3])  # written with a '+'
    text = "".join(f"f {vals[i]} +{abs(vals[i + 1])} {vals[i + 2]}\n" for i in range(0, 999, 3)).encode()
    tok, lines = _block(text, b"f")
    got = parse_line_block(tok, lines, 999, np.int64)
    assert got is not None and got.dtype == np.int64
    np.testing.assert_array_equal(got, [int(v) for v in vals])


@pytest.mark.parametrize("text,dtype", [
    (b"v 1 2 3\nv 4 5 6 # note\n", np.float64),  # a comment in the block
    (b"v 1 2 3\n# note\nv 4 5 6\n", np.float64),  # a comment line in the block
    (b"v 1 2 nan\nv 4 5 6\n", np.float64),  # not a plain decimal
    (b"v 1 2 3\nv 4 5 1.2.3\n", np.float64),  # two numbers in one token
    (b"v 1 2 3\nv 4 5 0x1p3\n", np.float64),
    (b"v 1 2 3\nv 4 5 1_0\n", np.float64),  # Python's float takes it, the general path not
    (b"f 1 2 3\nf 4 5 6/7\n", np.int64),  # v/vt references
    (b"f 1 2 3\nf 4 5 1-2\n", np.int64),
    (b"f 1 2 3\nf 4 5 1.5\n", np.int64),
    (b"f 1 2 3\nf 4 5 1000000000000000000\n", np.int64),  # 19 digits: the general path refuses
    (b"f 1 2 3\nf 4 5 -99999999999999999999\n", np.int64),  # saturates in C
])
def test_line_block_declines_anything_but_plain_numbers(text, dtype):
    tok, lines = _block(text, b"v" if dtype is np.float64 else b"f")
    assert parse_line_block(tok, lines, 6, dtype) is None


def test_line_block_declines_lines_that_are_not_consecutive():
    tok, lines = _block(b"v 1 2 3\nvt 0 0\nv 4 5 6\n")
    assert lines.tolist() == [0, 2]
    assert parse_line_block(tok, lines, 6, np.float64) is None
    tok, lines = _block(b"v 1 2 3\nv 4 5\n")
    assert parse_line_block(tok, lines, 6, np.float64) is None  # 5 numbers, not 6
