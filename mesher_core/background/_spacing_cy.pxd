from mesher_core.kernel._cdt_cy cimport Triangulation

cdef class SpacingField:
    cdef Triangulation bg
    cdef double* h              # spacing at each background vertex
    cdef int n_h
    cdef double exponent        # 1: linear interpolation of h; q != 1: of h**q
    cdef double gradient_limit  # h grows at most this fast away from a background vertex
    cdef int hint
    cdef double grad_x
    cdef double grad_y

    cdef double at(self, double x, double y) noexcept nogil
    cdef double limit_growth(self, double value, double x, double y, int a, int b,
                             int c) noexcept nogil
