{% include "prelude.cl" %}

// Test program: the kernel-DSL function {{ function }} on n elements, to compare with its host twin.
{{ source }}
__kernel void {{ kernel }}(const uint n{% for (ty, _load) in params %}, __global const {{ ty }}* a{{ loop.index0 }}{% endfor %},
                            __global {{ out_type }}* out) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    out[i] = {{ store }};
}
