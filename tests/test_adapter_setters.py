"""The adapter's fast paths for a host's per-step input batches against its checked path."""
from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st


_SET_VALUES = st.one_of(st.integers(-5, 2 ** 33), st.floats(allow_nan=True, allow_infinity=True, width=64),
                        st.floats(-2e7, 2e7), st.sampled_from([0, 1, 7, 10 ** 6, -1, 2 ** 31, -(2 ** 31) - 1, 1e300]))


def _batches(data, fast, typ, same_type, causalities=("input",)):
    """Batches of value references a host might send: mostly its per-step batch (inputs, often a
    contiguous run), repeated, else anything (other variables, unknown references)."""
    n_vars = len(fast._vars)
    wanted = [i for i in same_type if fast._vars[i].causality in causalities]
    any_vr = st.one_of(st.sampled_from(same_type), st.integers(-1, n_vars + 1))
    run = st.integers(0, len(wanted) - 1).flatmap(
        lambda a: st.integers(a + 1, min(len(wanted), a + 8)).map(lambda b: wanted[a:b]))
    one = st.one_of(run, st.lists(st.sampled_from(wanted), min_size=1, max_size=6),
                    st.lists(st.one_of(st.sampled_from(wanted), any_vr), min_size=0, max_size=6))
    first = data.draw(one, label="batch")
    # a host sends the same batch again (the adapter then uses what it kept of it), or another
    return data.draw(st.lists(st.one_of(st.just(first), one), min_size=1, max_size=4), label="batches")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_setter_fast_paths_store_and_report_what_the_checked_path_does(data):
    """set_real / set_integer take a fast path for a host's batch of valid inputs (keeping a plan
    per batch of value references); whatever the batches (inputs, parameters, outputs, unknown
    references, NaN, out of range, the same batch again), the stored values, the pending errors
    and the log equal those of the checked path (``_set``) alone, after every call."""
    from fmus.mr_ekf.fmu import MrEkfFmu
    from tests.helpers import inprocess_adapter

    typ = data.draw(st.sampled_from(["Real", "Integer"]), label="type")
    fast, _ = inprocess_adapter(MrEkfFmu, "fast")
    ref, _ = inprocess_adapter(MrEkfFmu, "ref")
    same_type = [i for i, t in enumerate(fast._types) if t == typ]
    for vrs in _batches(data, fast, typ, same_type):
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


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_getters_return_and_report_what_the_general_path_does(data):
    """get_real / get_integer / get_boolean keep a plan per batch of value references; whatever the
    batches (outputs, inputs, parameters, other types, unknown references, the same batch again,
    values changed in between), they return exactly the values, types and log of the general path
    (``_get_slow``)."""
    from fmus.mr_ekf.fmu import MrEkfFmu
    from tests.helpers import inprocess_adapter

    typ = data.draw(st.sampled_from(["Real", "Integer", "Boolean"]), label="type")
    conv, default = {"Real": (float, float("nan")), "Integer": (int, 0), "Boolean": (bool, False)}[typ]
    fast, _ = inprocess_adapter(MrEkfFmu, "fast")
    ref, _ = inprocess_adapter(MrEkfFmu, "ref")
    same_type = [i for i, t in enumerate(fast._types) if t == typ]
    for vrs in _batches(data, fast, typ, same_type, ("output", "input", "parameter")):
        # new values between calls (as a step would write them), the same in both adapters
        for i in data.draw(st.lists(st.sampled_from(same_type), max_size=4), label="changed"):
            x = data.draw({"Real": st.floats(width=64), "Integer": st.integers(-2 ** 31, 2 ** 31 - 1),
                           "Boolean": st.booleans()}[typ], label="value")
            fast._v[i] = ref._v[i] = x
        for f in (fast, ref):
            f.log_queue.clear()
        got = getattr(fast, f"get_{typ.lower()}")(vrs)
        want = ref._get_slow(vrs, typ, f"fmi2Get{typ}", conv, default)
        assert type(got) is list
        assert [type(x) for x in got] == [type(x) for x in want]
        assert all(a == b or (a != a and b != b) for a, b in zip(got, want)) and len(got) == len(want)
        assert [m.msg.replace("fast", "ref") for m in fast.log_queue] == [m.msg for m in ref.log_queue]
