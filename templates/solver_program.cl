{% include "prelude.cl" %}

{% include "solver.cl" %}
