from mesher_core.kernel._cdt_cy cimport Triangulation

cdef class SpacingField:
    cdef Triangulation bg
    cdef double* h              # spacing at each background vertex
    cdef int n_h
    cdef double exponent        # 1: linear interpolation of h; q != 1: of h**q
    cdef int hint
    cdef double grad_x
    cdef double grad_y

    cdef double at(self, double x, double y) noexcept nogil
