"""The adapter's fast paths for a host's per-step input batches against its checked path."""
from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st


_SET_VALUES = st.one_of(st.integers(-5, 2 ** 33), st.floats(allow_nan=True, allow_infinity=True, width=64),
                        st.floats(-2e7, 2e7), st.sampled_from([0, 1, 7, 10 ** 6, -1, 2 ** 31, -(2 ** 31) - 1, 1e300]))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_setter_fast_paths_store_and_report_what_the_checked_path_does(data):
    """set_real / set_integer take a fast path for a host's batch of valid inputs; whatever the
    batch (inputs, parameters, outputs, unknown references, NaN, out of range), the stored values,
    the pending errors and the log equal those of the checked path (``_set``) alone."""
    from fmus.mr_ekf.fmu import MrEkfFmu
    from tests.fmi_util import inprocess_adapter

    typ = data.draw(st.sampled_from(["Real", "Integer"]), label="type")
    fast, _ = inprocess_adapter(MrEkfFmu, "fast")
    ref, _ = inprocess_adapter(MrEkfFmu, "ref")
    n_vars = len(fast._vars)
    same_type = [i for i, t in enumerate(fast._types) if t == typ]
    inputs = [i for i in same_type if fast._vars[i].causality == "input"]
    any_vr = st.one_of(st.sampled_from(same_type), st.integers(-1, n_vars + 1))
    # mostly what a host sends each step (inputs only), else anything
    vrs = data.draw(st.one_of(st.lists(st.sampled_from(inputs), min_size=1, max_size=6),
                              st.lists(st.one_of(st.sampled_from(inputs), any_vr), min_size=1, max_size=6)),
                    label="vrs")
    values = data.draw(st.lists(_SET_VALUES, min_size=len(vrs), max_size=len(vrs)), label="values")
    if typ == "Integer":
        values = [int(x) if isinstance(x, float) and math.isfinite(x) else x for x in values]
    for f in (fast, ref):
        f.log_queue.clear()
    getattr(fast, f"set_{typ.lower()}")(vrs, values)
    ref._set(vrs, values, typ, f"fmi2Set{typ}")
    assert fast._v == ref._v or all(a == b or (a != a and b != b) for a, b in zip(fast._v, ref._v))
    assert fast._bad == ref._bad
    assert [m.msg.replace("fast", "ref") for m in fast.log_queue] == [m.msg for m in ref.log_queue]
