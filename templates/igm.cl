// Infinite grid method (paper Section 3, kernels 1-4).

// Kernel 1: bucket (hash of the cell) and id of every particle.
__kernel __attribute__((reqd_work_group_size(DEM_WG, 1, 1)))
void igm_hash_particles(__global const real4* pos_radius, const uint n, const real cell_size,
                        __global uint* cell_hash, __global uint* particle_id) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real4 p = pos_radius[i];
    cell_hash[i] = dem_bucket(dem_cell_coord(p.x, cell_size), dem_cell_coord(p.y, cell_size),
                              dem_cell_coord(p.z, cell_size));
    particle_id[i] = i;
}

// Kernel 2 is the radix sort of (cell_hash, particle_id).

// Marks every bucket empty before kernel 3 fills in the occupied ones.
__kernel __attribute__((reqd_work_group_size(DEM_WG, 1, 1)))
void igm_clear_buckets(__global int2* bucket_range) {
    const uint b = get_global_id(0);
    if (b >= DEM_TABLE_SIZE) return;
    bucket_range[b] = (int2)(-1, -1);
}

// Kernel 3: first and one-past-last sorted index of every occupied bucket, side by side (the
// paper's BUCKET_START and BUCKET_END as .x and .y), so that the narrow phase reads both at once.
__kernel __attribute__((reqd_work_group_size(DEM_WG, 1, 1)))
void igm_find_bucket_bounds(__global const uint* sorted_hash, const uint n,
                            __global int2* bucket_range) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const uint h = sorted_hash[i];
    // Scalar stores: the start and the end of a bucket come from different work items, and a
    // store to one component of an int2 may be compiled as a store of the whole vector (NVIDIA's
    // compiler did so: the two writes raced and left ranges of -1).
    __global int* bounds = (__global int*)bucket_range;
    if (i == 0 || sorted_hash[i - 1] != h) bounds[2 * (ulong)h] = (int)i;
    if (i == n - 1 || sorted_hash[i + 1] != h) bounds[2 * (ulong)h + 1] = (int)(i + 1);
}

// Kernel 4 (narrow phase): the buckets of the 27 neighbour cells, each visited once even when
// several cells share it; every candidate is tested by distance, which filters hash collisions.
__kernel __attribute__((reqd_work_group_size(DEM_WG, 1, 1)))
void igm_narrow_phase(__global const real4* pos_radius, const uint n, const real cell_size,
                      __global const uint* sorted_id, __global const int2* bucket_range,
                      __global uint* contact_n,
                      __global uint* contact_ids, __global uint* potential_n,
                      __global int* guards) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real4 p = pos_radius[i];
    const long cx = dem_cell_coord(p.x, cell_size);
    const long cy = dem_cell_coord(p.y, cell_size);
    const long cz = dem_cell_coord(p.z, cell_size);
    uint buckets[27];
    uint unique = 0;
    // Not unrolled: NVIDIA's OpenCL compiler (driver 580) produces a kernel that faults when this
    // 27-cell loop is unrolled together with the dedupe and the list sort (seen on an H100).
    #pragma unroll 1
    for (int dz = -1; dz <= 1; ++dz) {
        #pragma unroll 1
        for (int dy = -1; dy <= 1; ++dy) {
            #pragma unroll 1
            for (int dx = -1; dx <= 1; ++dx) {
                const uint b = dem_bucket(cx + dx, cy + dy, cz + dz);
                bool seen = false;
                for (uint k = 0; k < unique; ++k) seen = seen || buckets[k] == b;
                if (!seen) buckets[unique++] = b;
            }
        }
    }
    __global uint* list = contact_ids + (ulong)i * DEM_CONTACT_CAPACITY;
    uint found = 0;
    uint tested = 0;
    for (uint k = 0; k < unique; ++k) {
        const int2 range = bucket_range[buckets[k]];
        for (int s = range.x; s < range.y; ++s) {
            const uint j = sorted_id[s];
            if (j == i) continue;
            ++tested;
            if (dem_touching(p, pos_radius[j])) {
                if (found < DEM_CONTACT_CAPACITY) list[found] = j;
                ++found;
            }
        }
    }
    dem_finish_contact_list(i, found, tested, list, contact_n, potential_n, guards);
}
