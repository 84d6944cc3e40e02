# cython: language_level=3
"""C formatting of numeric tables for :mod:`mesher_core.io._text`.

``format_rows`` writes the same bytes as Python's ``template % values`` for templates whose
conversions are ``%d`` (integers) and ``%r`` (floats by their shortest repr, or integers),
without making a Python object per number. Finite non-zero floats are converted with Ryu (below),
several times faster than CPython's ``dtoa``; zeros, infinities and NaN go through CPython's own
``PyOS_double_to_string``.
"""

from libc.stdint cimport uint64_t, int32_t
from libc.string cimport memcpy
from cpython.bytes cimport PyBytes_FromStringAndSize, PyBytes_AS_STRING
from cpython.mem cimport PyMem_Free

cdef extern from "Python.h":
    char* PyOS_double_to_string(double val, char format_code, int precision, int flags,
                                int *type) except NULL
    int Py_DTSF_ADD_DOT_0

# Shortest round-trip digits of a double by Ulf Adams' Ryu algorithm (PLDI 2018), written
# here from the paper's description; the power-of-5 tables are computed exactly below at
# import. A result is only used when it is the repr CPython would print (the tests compare the
# two on millions of doubles); non-finite values and zero take other paths.
cdef extern from *:
    """
    #include <stdint.h>
    #include <string.h>
    #define FROD_POW5_INV_BITCOUNT 125
    #define FROD_POW5_BITCOUNT 125
    #define FROD_POW5_INV_TABLE_SIZE 342
    #define FROD_POW5_TABLE_SIZE 326
    static uint64_t frod_pow5_inv_split[FROD_POW5_INV_TABLE_SIZE][2];
    static uint64_t frod_pow5_split[FROD_POW5_TABLE_SIZE][2];

    static inline int32_t frod_pow5bits(const int32_t e) {
        return (int32_t) (((uint32_t) e * 1217359) >> 19) + 1;
    }
    static inline uint32_t frod_log10_pow2(const int32_t e) {
        return ((uint32_t) e * 78913) >> 18;
    }
    static inline uint32_t frod_log10_pow5(const int32_t e) {
        return ((uint32_t) e * 732923) >> 20;
    }
    static inline uint32_t frod_pow5_factor(uint64_t value) {
        uint32_t count = 0;
        for (;;) {
            const uint64_t q = value / 5;
            const uint32_t r = (uint32_t) (value - 5 * q);
            if (r != 0) break;
            value = q;
            ++count;
        }
        return count;
    }
    static inline int frod_multiple_of_pow5(const uint64_t value, const uint32_t p) {
        return frod_pow5_factor(value) >= p;
    }
    static inline int frod_multiple_of_pow2(const uint64_t value, const uint32_t p) {
        return (value & ((1ull << p) - 1)) == 0;
    }
    static inline uint64_t frod_mul_shift64(const uint64_t m, const uint64_t* const mul,
                                            const int32_t j) {
        const unsigned __int128 b0 = ((unsigned __int128) m) * mul[0];
        const unsigned __int128 b2 = ((unsigned __int128) m) * mul[1];
        return (uint64_t) (((b0 >> 64) + b2) >> (j - 64));
    }
    static inline uint32_t frod_decimal_length17(const uint64_t v) {
        uint32_t n = 1;
        uint64_t bound = 10;
        while (n < 20 && v >= bound) { ++n; bound *= 10; }
        return n;
    }

    /* Writes the repr of a finite non-zero double into out (at least 25 bytes); returns the
       length. */
    static int frod_ryu_repr(const double f, char* out) {
        uint64_t bits;
        memcpy(&bits, &f, sizeof(double));
        const int sign = (int) (bits >> 63);
        const uint64_t ieee_mantissa = bits & ((1ull << 52) - 1);
        const uint32_t ieee_exponent = (uint32_t) ((bits >> 52) & 0x7ff);
        int32_t e2;
        uint64_t m2;
        if (ieee_exponent == 0) {
            e2 = 1 - 1023 - 52 - 2;
            m2 = ieee_mantissa;
        } else {
            e2 = (int32_t) ieee_exponent - 1023 - 52 - 2;
            m2 = (1ull << 52) | ieee_mantissa;
        }
        const int even = (m2 & 1) == 0;
        const int accept_bounds = even;
        const uint64_t mv = 4 * m2;
        const uint32_t mm_shift = ieee_mantissa != 0 || ieee_exponent <= 1;
        const uint64_t mp_ = 4 * m2 + 2;
        const uint64_t mm_ = 4 * m2 - 1 - mm_shift;
        uint64_t vr, vp, vm;
        int32_t e10;
        int vm_trailing_zeros = 0, vr_trailing_zeros = 0;
        if (e2 >= 0) {
            const uint32_t q = frod_log10_pow2(e2) - (e2 > 3);
            e10 = (int32_t) q;
            const int32_t k = FROD_POW5_INV_BITCOUNT + frod_pow5bits((int32_t) q) - 1;
            const int32_t i = -e2 + (int32_t) q + k;
            vr = frod_mul_shift64(mv, frod_pow5_inv_split[q], i);
            vp = frod_mul_shift64(mp_, frod_pow5_inv_split[q], i);
            vm = frod_mul_shift64(mm_, frod_pow5_inv_split[q], i);
            if (q <= 21) {
                if (mv % 5 == 0) {
                    vr_trailing_zeros = frod_multiple_of_pow5(mv, q);
                } else if (accept_bounds) {
                    vm_trailing_zeros = frod_multiple_of_pow5(mm_, q);
                } else {
                    vp -= frod_multiple_of_pow5(mp_, q);
                }
            }
        } else {
            const uint32_t q = frod_log10_pow5(-e2) - (-e2 > 1);
            e10 = (int32_t) q + e2;
            const int32_t i = -e2 - (int32_t) q;
            const int32_t k = frod_pow5bits(i) - FROD_POW5_BITCOUNT;
            const int32_t j = (int32_t) q - k;
            vr = frod_mul_shift64(mv, frod_pow5_split[i], j);
            vp = frod_mul_shift64(mp_, frod_pow5_split[i], j);
            vm = frod_mul_shift64(mm_, frod_pow5_split[i], j);
            if (q <= 1) {
                vr_trailing_zeros = 1;
                if (accept_bounds) {
                    vm_trailing_zeros = mm_shift == 1;
                } else {
                    --vp;
                }
            } else if (q < 63) {
                vr_trailing_zeros = frod_multiple_of_pow2(mv, q);
            }
        }
        int32_t removed = 0;
        uint32_t last_removed = 0;
        uint64_t output;
        if (vm_trailing_zeros || vr_trailing_zeros) {
            for (;;) {
                const uint64_t vp10 = vp / 10, vm10 = vm / 10;
                if (vp10 <= vm10) break;
                const uint32_t vm_mod = (uint32_t) (vm - 10 * vm10);
                const uint64_t vr10 = vr / 10;
                const uint32_t vr_mod = (uint32_t) (vr - 10 * vr10);
                vm_trailing_zeros &= vm_mod == 0;
                vr_trailing_zeros &= last_removed == 0;
                last_removed = vr_mod;
                vr = vr10; vp = vp10; vm = vm10;
                ++removed;
            }
            if (vm_trailing_zeros) {
                for (;;) {
                    const uint64_t vm10 = vm / 10;
                    const uint32_t vm_mod = (uint32_t) (vm - 10 * vm10);
                    if (vm_mod != 0) break;
                    const uint64_t vp10 = vp / 10, vr10 = vr / 10;
                    const uint32_t vr_mod = (uint32_t) (vr - 10 * vr10);
                    vr_trailing_zeros &= last_removed == 0;
                    last_removed = vr_mod;
                    vr = vr10; vp = vp10; vm = vm10;
                    ++removed;
                }
            }
            if (vr_trailing_zeros && last_removed == 5 && vr % 2 == 0) {
                last_removed = 4;  /* exactly .5: round to even */
            }
            output = vr + ((vr == vm && (!accept_bounds || !vm_trailing_zeros))
                           || last_removed >= 5);
        } else {
            int round_up = 0;
            const uint64_t vp100 = vp / 100, vm100 = vm / 100;
            if (vp100 > vm100) {
                const uint64_t vr100 = vr / 100;
                const uint32_t vr_mod = (uint32_t) (vr - 100 * vr100);
                round_up = vr_mod >= 50;
                vr = vr100; vp = vp100; vm = vm100;
                removed += 2;
            }
            for (;;) {
                const uint64_t vp10 = vp / 10, vm10 = vm / 10;
                if (vp10 <= vm10) break;
                const uint64_t vr10 = vr / 10;
                const uint32_t vr_mod = (uint32_t) (vr - 10 * vr10);
                round_up = vr_mod >= 5;
                vr = vr10; vp = vp10; vm = vm10;
                ++removed;
            }
            output = vr + (vr == vm || round_up);
        }
        const int32_t exponent = e10 + removed;  /* value = output * 10**exponent */

        /* CPython's repr: digits d1..dn, decimal point after decpt digits (value =
           0.d1..dn * 10**decpt); exponent notation when decpt <= -4 or decpt > 16. */
        char digits[24];
        const uint32_t n = frod_decimal_length17(output);
        uint64_t rest = output;
        for (int32_t i = (int32_t) n - 1; i >= 0; --i) {
            digits[i] = (char) ('0' + rest % 10);
            rest /= 10;
        }
        const int32_t decpt = exponent + (int32_t) n;
        int pos = 0;
        if (sign) out[pos++] = '-';
        if (decpt <= -4 || decpt > 16) {
            out[pos++] = digits[0];
            if (n > 1) {
                out[pos++] = '.';
                memcpy(out + pos, digits + 1, n - 1);
                pos += n - 1;
            }
            int32_t e = decpt - 1;
            out[pos++] = 'e';
            if (e < 0) { out[pos++] = '-'; e = -e; } else { out[pos++] = '+'; }
            if (e >= 100) {
                out[pos++] = (char) ('0' + e / 100);
                e %= 100;
                out[pos++] = (char) ('0' + e / 10);
                out[pos++] = (char) ('0' + e % 10);
            } else {
                out[pos++] = (char) ('0' + e / 10);
                out[pos++] = (char) ('0' + e % 10);
            }
        } else if (decpt <= 0) {
            out[pos++] = '0';
            out[pos++] = '.';
            for (int32_t i = 0; i < -decpt; ++i) out[pos++] = '0';
            memcpy(out + pos, digits, n);
            pos += n;
        } else if ((uint32_t) decpt >= n) {
            memcpy(out + pos, digits, n);
            pos += n;
            for (int32_t i = 0; i < decpt - (int32_t) n; ++i) out[pos++] = '0';
            out[pos++] = '.';
            out[pos++] = '0';
        } else {
            memcpy(out + pos, digits, decpt);
            pos += decpt;
            out[pos++] = '.';
            memcpy(out + pos, digits + decpt, n - decpt);
            pos += n - decpt;
        }
        return pos;
    }
    """
    uint64_t frod_pow5_inv_split[342][2]
    uint64_t frod_pow5_split[326][2]
    int frod_ryu_repr(double f, char* out) nogil


cdef bint _tables_ready = False


def _fill_tables():
    """The power-of-5 tables: 5**i scaled to 125 bits, and 2**(bits(5**i) - 1 + 125) // 5**i + 1."""
    global _tables_ready
    cdef int i
    cdef object value, mask = (1 << 64) - 1
    for i in range(342):
        power = (<object>5) ** i
        value = (1 << (power.bit_length() - 1 + 125)) // power + 1
        frod_pow5_inv_split[i][0] = value & mask
        frod_pow5_inv_split[i][1] = value >> 64
    for i in range(326):
        power = (<object>5) ** i
        length = power.bit_length()
        value = power >> (length - 125) if length > 125 else power << (125 - length)
        frod_pow5_split[i][0] = value & mask
        frod_pow5_split[i][1] = value >> 64
    _tables_ready = True


_fill_tables()


def float_repr(double value):
    """``repr(value)`` for a finite non-zero float, by Ryu (for tests against ``repr``)."""
    cdef char out[32]
    if value == 0 or value != value or value - value != 0:
        return repr(value)
    cdef int length = frod_ryu_repr(value, out)
    return out[:length].decode("ascii")

# Longest text of one number: an int64 takes at most 20 characters, a double's repr at most 24.
cdef enum:
    INT_WIDTH = 21
    FLOAT_WIDTH = 32


cdef inline Py_ssize_t _write_int(char* out, long long value) noexcept nogil:
    cdef char digits[24]
    cdef Py_ssize_t n = 0, i
    cdef unsigned long long magnitude
    if value < 0:
        magnitude = <unsigned long long>(-(value + 1)) + 1
    else:
        magnitude = <unsigned long long>value
    while True:
        digits[n] = <char>(48 + magnitude % 10)
        n += 1
        magnitude //= 10
        if magnitude == 0:
            break
    i = 0
    if value < 0:
        out[0] = 45  # '-'
        i = 1
    while n > 0:
        n -= 1
        out[i] = digits[n]
        i += 1
    return i


def format_rows(list literals, const signed char[:] kinds, const Py_ssize_t[:] index,
                const long long[:, :] ints, const double[:, :] floats):
    """The text of ``ints.shape[0]`` rows (or ``floats.shape[0]``), as bytes.

    Row template: ``literals[0]``, conversion 0, ``literals[1]``, ..., conversion ``k - 1``,
    ``literals[k]``. Conversion ``c`` writes ``ints[row, index[c]]`` in decimal when
    ``kinds[c] == 0``, ``repr(floats[row, index[c]])`` when ``kinds[c] == 1``.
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
    cdef char* text
    cdef Py_ssize_t length
    cdef double value
    for row in range(n_rows):
        for c in range(n_conv):
            if lit_len[c]:
                memcpy(out + pos, lit_ptr[c], lit_len[c])
                pos += lit_len[c]
            if kinds[c] == 0:
                pos += _write_int(out + pos, ints[row, index[c]])
            else:
                value = floats[row, index[c]]
                if value != 0 and value - value == 0:  # finite, non-zero: Ryu
                    pos += frod_ryu_repr(value, out + pos)
                else:  # zeros, infinities and NaN as CPython spells them
                    text = PyOS_double_to_string(value, b'r', 0, Py_DTSF_ADD_DOT_0, NULL)
                    length = 0
                    while text[length]:
                        length += 1
                    memcpy(out + pos, text, length)
                    PyMem_Free(text)
                    pos += length
        if lit_len[n_conv]:
            memcpy(out + pos, lit_ptr[n_conv], lit_len[n_conv])
            pos += lit_len[n_conv]
    return result[:pos]
