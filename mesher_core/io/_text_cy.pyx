# cython: language_level=3
"""C formatting of numeric tables for :mod:`mesher_core.io._text`.

``format_rows`` writes what Python's ``template % values`` would for templates whose
conversions are ``%d`` (integers) and ``%r`` (floats by a shortest round-trip text, or
integers), without making a Python object per number. Floats come either already formatted,
as the tokens of a JSON array orjson wrote (a Ryu-class shortest round-trip conversion, about
ten times faster than ``repr``'s), or through CPython's own ``PyOS_double_to_string``, the one
``repr`` uses: for a value orjson wrote as ``null`` (a NaN or an infinity), or when no text is
given.
"""

from libc.string cimport memcpy
from cpython.bytes cimport PyBytes_FromStringAndSize, PyBytes_AS_STRING
from cpython.mem cimport PyMem_Free

cdef extern from "Python.h":
    char* PyOS_double_to_string(double val, char format_code, int precision, int flags,
                                int *type) except NULL
    int Py_DTSF_ADD_DOT_0

# Longest text of one number: an int64 takes at most 20 characters, a double's repr at most 24.
cdef enum:
    INT_WIDTH = 21
    FLOAT_WIDTH = 32


cdef const char* _DIGIT_PAIRS = (b"00010203040506070809101112131415161718192021222324252627282930"
                                 b"31323334353637383940414243444546474849505152535455565758596061"
                                 b"62636465666768697071727374757677787980818283848586878889909192"
                                 b"93949596979899")


cdef inline Py_ssize_t _write_int(char* out, long long value) noexcept nogil:
    # Digits are written from the end, two at a time: the division by 100 is what costs, and
    # mesh files are mostly node numbers.
    cdef unsigned long long magnitude, rest
    cdef Py_ssize_t sign = 0, length = 1, i
    if value < 0:
        magnitude = <unsigned long long>(-(value + 1)) + 1
        out[0] = 45  # '-'
        sign = 1
    else:
        magnitude = <unsigned long long>value
    rest = magnitude
    while rest >= 10:
        rest //= 10
        length += 1
    i = sign + length
    while magnitude >= 100:
        rest = magnitude % 100
        magnitude //= 100
        i -= 2
        out[i] = _DIGIT_PAIRS[2 * rest]
        out[i + 1] = _DIGIT_PAIRS[2 * rest + 1]
    if magnitude >= 10:
        i -= 2
        out[i] = _DIGIT_PAIRS[2 * magnitude]
        out[i + 1] = _DIGIT_PAIRS[2 * magnitude + 1]
    else:
        out[i - 1] = <char>(48 + magnitude)
    return sign + length


# What separates orjson's numbers: , [ ] and space (a table: one load per byte of text).
cdef unsigned char _SEPARATOR[256]
for _byte in range(256):
    _SEPARATOR[_byte] = _byte in b",[] "


cdef inline bint _separator(unsigned char byte) noexcept nogil:
    return _SEPARATOR[byte]


cdef inline Py_ssize_t _write_repr(char* out, double value) except -1:
    cdef char* text = PyOS_double_to_string(value, b'r', 0, Py_DTSF_ADD_DOT_0, NULL)
    cdef Py_ssize_t length = 0
    while text[length]:
        length += 1
    memcpy(out, text, length)
    PyMem_Free(text)
    return length


def format_rows(list literals, const signed char[:] kinds, const Py_ssize_t[:] index,
                const long long[:, :] ints, const double[:, :] floats,
                const unsigned char[:] float_text=None):
    """The text of ``ints.shape[0]`` rows (or ``floats.shape[0]``), as bytes.

    Row template: ``literals[0]``, conversion 0, ``literals[1]``, ..., conversion ``k - 1``,
    ``literals[k]``. Conversion ``c`` writes ``ints[row, index[c]]`` in decimal when
    ``kinds[c] == 0``, and ``floats[row, index[c]]`` when ``kinds[c] == 1``: the next token
    of ``float_text`` when it is given (``orjson.dumps(floats)`` with NumPy arrays allowed;
    the float conversions of a row must then take the columns in order), else its repr.
    """
    cdef Py_ssize_t n_conv = kinds.shape[0]
    if len(literals) != n_conv + 1 or index.shape[0] != n_conv:
        raise ValueError("a row template needs one more literal than conversions")
    cdef Py_ssize_t n_rows = max(ints.shape[0], floats.shape[0])
    if (ints.shape[1] and ints.shape[0] != n_rows) or (floats.shape[1] and
                                                         floats.shape[0] != n_rows):
        raise ValueError("the integer and float tables must have the same number of rows")
    cdef Py_ssize_t c, row, pos = 0, literal_bytes = 0, width = 0
    cdef list encoded = [bytes(text) for text in literals]
    for c in range(n_conv + 1):
        literal_bytes += len(encoded[c])
    for c in range(n_conv):
        if kinds[c] == 0:
            if not 0 <= index[c] < ints.shape[1]:
                raise IndexError("integer column out of range")
            width += INT_WIDTH
        elif kinds[c] == 1:
            if not 0 <= index[c] < floats.shape[1]:
                raise IndexError("float column out of range")
            width += FLOAT_WIDTH
        else:
            raise ValueError("conversion kinds are 0 (integer) or 1 (float)")
    cdef Py_ssize_t next_column = 0
    if float_text is not None:
        for c in range(n_conv):
            if kinds[c] == 1:
                if index[c] != next_column:
                    raise ValueError("with float_text, the float columns are taken in order")
                next_column += 1
        if next_column != floats.shape[1]:
            raise ValueError("with float_text, every float column is written once per row")
    cdef Py_ssize_t text_pos = 0, text_end = 0, token
    if float_text is not None:
        text_end = float_text.shape[0]
    # Literal pointers and lengths, so the row loop touches no Python object.
    cdef Py_ssize_t n_lit = n_conv + 1
    cdef bytes pointers_owner = PyBytes_FromStringAndSize(NULL, n_lit * sizeof(char*))
    cdef bytes lengths_owner = PyBytes_FromStringAndSize(NULL, n_lit * sizeof(Py_ssize_t))
    cdef char** lit_ptr = <char**>PyBytes_AS_STRING(pointers_owner)
    cdef Py_ssize_t* lit_len = <Py_ssize_t*>PyBytes_AS_STRING(lengths_owner)
    for c in range(n_lit):
        lit_ptr[c] = PyBytes_AS_STRING(encoded[c])
        lit_len[c] = len(encoded[c])
    cdef bytes result = PyBytes_FromStringAndSize(NULL, n_rows * (literal_bytes + width))
    cdef char* out = PyBytes_AS_STRING(result)
    cdef bint bad_text = False, has_text = float_text is not None
    # Without the GIL: a job process writes its durable files from another thread meanwhile.
    with nogil:
        for row in range(n_rows):
            for c in range(n_conv):
                if lit_len[c] == 1:
                    out[pos] = lit_ptr[c][0]
                    pos += 1
                elif lit_len[c]:
                    memcpy(out + pos, lit_ptr[c], lit_len[c])
                    pos += lit_len[c]
                if kinds[c] == 0:
                    pos += _write_int(out + pos, ints[row, index[c]])
                elif not has_text:
                    with gil:
                        pos += _write_repr(out + pos, floats[row, index[c]])
                else:
                    while text_pos < text_end and _separator(float_text[text_pos]):
                        text_pos += 1
                    token = text_pos
                    while text_pos < text_end and not _separator(float_text[text_pos]):
                        text_pos += 1
                    if text_pos == token or text_pos - token > FLOAT_WIDTH:
                        bad_text = True
                        break
                    if float_text[token] == 110:  # 'n': null, a value JSON cannot hold
                        with gil:
                            pos += _write_repr(out + pos, floats[row, index[c]])
                    else:
                        memcpy(out + pos, &float_text[token], text_pos - token)
                        pos += text_pos - token
            if bad_text:
                break
            if lit_len[n_conv] == 1:
                out[pos] = lit_ptr[n_conv][0]
                pos += 1
            elif lit_len[n_conv]:
                memcpy(out + pos, lit_ptr[n_conv], lit_len[n_conv])
                pos += lit_len[n_conv]
    if bad_text:
        raise ValueError("float_text does not hold one number per float value")
    return result[:pos]
