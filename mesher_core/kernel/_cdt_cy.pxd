# Shared C-level declarations of the constrained Delaunay triangulation kernel.
#
# Layout (see kernel-notes.md): triangle t owns slots 3t, 3t+1, 3t+2 of
#   tv  its vertices, counter-clockwise; INF (-1) is the vertex at infinity of a ghost triangle;
#   tn  the neighbour across edge i (edge i is opposite vertex i), encoded as 3*t' + i' where i'
#       is the same edge's index in t';
#   tc  the constraint on edge i: 0 none, else the curve id + 1 of the boundary segment.
# tf holds per-triangle flags, tmark per-triangle visit stamps. Freed slots are recycled.
# Ghost triangles close the convex hull, so every edge has two sides and walks never fall off.

cdef enum:
    INF = -1

cdef enum TriangleFlag:
    T_DEAD = 1
    T_PROTECTED = 2
    T_OUTSIDE = 4

cdef enum InsertResult:
    # Non-negative results of insert() are the new vertex id.
    INSERT_DUPLICATE = -1       # coincides with vertex self.dup_vertex
    INSERT_OUTSIDE = -2         # lies outside the fluid (after classify) or outside the hull
    INSERT_ON_CONSTRAINT = -3   # lies on a constrained edge: boundaries get no new nodes
    INSERT_BLOCKED = -4         # lies in or on a protected triangle
    INSERT_NO_MEMORY = -5

cdef enum SegmentResult:
    SEGMENT_OK = 0
    SEGMENT_CROSSES = -1        # crosses the constrained edge with curve id + 1 self.err_info
    SEGMENT_TOUCHES = -2        # passes through vertex self.err_info
    SEGMENT_BLOCKED = -3        # would cut a protected triangle
    SEGMENT_NO_MEMORY = -5
    SEGMENT_STUCK = -6          # flip recovery did not converge (a kernel bug)


cimport cython

# Growable buffers for walking the fans around a few vertices (cells, one fan, one ring).
cdef struct FanScratch:
    int* fan
    int* cells
    int* ring
    int cap


# Final: no subclass overrides a method, so Cython calls them directly and the C compiler can
# inline the small ones (orientation, ghost and conflict tests) into the walks and cavities.
@cython.final
cdef class Triangulation:
    cdef double* xy
    cdef int nv
    cdef int nv_cap
    cdef int* vtri                 # one live triangle around each vertex
    cdef int* tv
    cdef int* tn
    cdef int* tc
    cdef unsigned char* tf
    cdef unsigned int* tmark
    cdef int nt                    # triangle slots in use (live or dead)
    cdef int nt_cap
    cdef int n_live
    cdef int* free_slots
    cdef int n_free
    cdef int free_cap
    cdef unsigned int epoch
    cdef unsigned long long rng
    cdef int last_tri
    cdef int dup_vertex
    cdef int err_info
    cdef bint classified
    # scratch buffers, grown on demand
    cdef int* stack
    cdef int stack_cap
    cdef int* cavity
    cdef int cavity_cap
    cdef int* border
    cdef int border_cap
    cdef int* vscratch
    cdef int* queue
    cdef int queue_cap

    cdef bint is_ghost(self, int t) noexcept nogil
    cdef double orient_v(self, int a, int b, int c) noexcept nogil
    cdef double orient_p(self, int a, int b, double x, double y) noexcept nogil
    cdef bint strictly_between(self, int a, int b, double x, double y) noexcept nogil
    cdef unsigned int random_bits(self) noexcept nogil
    cdef int locate_by_scan(self, double x, double y) noexcept nogil
    cdef int grow_cavity(self, int seed, double x, double y) noexcept nogil
    cdef bint locally_delaunay(self, int t, int i) noexcept nogil
    cdef Py_ssize_t _bootstrap(self, int base, long long[:] order, long long[:] ids) except -1
    cdef bint in_conflict(self, int t, double x, double y) noexcept nogil
    cdef int locate(self, double x, double y, int start) noexcept nogil
    cdef int insert(self, double x, double y, int start) noexcept nogil
    cdef int insert_vertex(self, int v, int start) noexcept nogil
    cdef int find_edge(self, int a, int b) noexcept nogil
    cdef double reach_from_edge(self, int code, double ox, double oy, double dx, double dy,
                                double max_length) noexcept nogil
    cdef int flip(self, int t, int i) noexcept nogil
    cdef bint flippable(self, int t, int i) noexcept nogil
    cdef int flip_and_queue(self, int t, int i, int n) noexcept nogil
    cdef void legalize(self, int n_edges, double max_angle=*) noexcept nogil
    cdef int insert_segment(self, int a, int b, int cid) noexcept nogil
    cdef int remove_vertex(self, int v) noexcept nogil
    cdef int vertex_degree(self, int v) noexcept nogil
    cdef double corner_cos(self, int t, int k) noexcept nogil
    cdef double corner_angle(self, int t, int k) noexcept nogil
    cdef bint wider_than(self, int t, int k, double cos_limit) noexcept nogil
    cdef int closed_fan(self, int v, int* out, int cap) noexcept nogil
    cdef int scratch_fan(self, int v, FanScratch* scratch) noexcept nogil
    cdef int region_excess(self, const int* verts, int n_verts, double limit,
                           FanScratch* scratch, double* excess, double* worst) noexcept nogil
    cdef int ring_of(self, int v, FanScratch* scratch) noexcept nogil
    cdef void fan_quality(self, const int* fan, int n_fan, double cos_limit, double* excess,
                          double* widest_cos, double* lowest_cos) noexcept nogil
    cdef int new_triangle(self) noexcept nogil
    cdef void free_triangle(self, int t) noexcept nogil
    cdef int reserve_vertices(self, int n) noexcept nogil
    cdef int reserve_triangles(self, int n) noexcept nogil
    cdef int reserve_int(self, int** buf, int* cap, int n) noexcept nogil
    cdef void circumcentre(self, int t, double* cx, double* cy) noexcept nogil
    # appended last: the vtable offsets of the methods above stay as they were
    cdef bint flips_flat_onto(self, int t, int i, int v) noexcept nogil
    cdef void relegalize_after_refusal(self, int v, int n_touched) noexcept nogil
    cdef int queue_edges(self, int k, int t) noexcept nogil
