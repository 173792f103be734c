{% include "prelude.cl" %}

{% if !dsl_source.is_empty() %}// Kernel-DSL functions of the scenario (dem-macros), callees first.
{{ dsl_source }}
{% endif %}{% include "solver.cl" %}
{% include "reorder.cl" %}
