"""Serialized FMU states carry their FMU's identity, a format version and a checksum
(fmus/common/adapter.py): a state that is not this FMU's own, intact and of this version
is refused at fmi2SetFMUstate with fmi2Error and a log line saying why, and the instance
is left exactly as it was (its outputs unchanged, and its next step the one it would have
taken). A state from a foreign FMU used to give mr_ekf 40 NaN outputs and move
vessel_plant to the foreign state's time; a flipped byte was accepted silently.
"""
from __future__ import annotations

import hashlib
import json

import pytest
from fmpy.fmi1 import FMICallException

from fmus.common.adapter import STATE_MAGIC, STATE_VERSION
from tests.helpers import PRODUCT_FMUS
from tests.helpers import Fmu

NAMES = list(PRODUCT_FMUS)
FOREIGN = {"vessel_plant": "mr_ekf", "mr_ekf": "vessel_plant", "dtvsc": "dp_pid", "dp_pid": "dtvsc",
           "setpoint_schedule": "dtvsc"}


def _h(f) -> float:
    return float(f.md.defaultExperiment.stepSize)


def _outputs(f):
    return [f.get(v.name) for v in f.md.modelVariables if v.causality == "output"]


def _with_version(data: bytes, version: int) -> bytes:
    """``data`` re-written as format ``version``, with a correct checksum (so only the
    version differs)."""
    nl = data.index(b"\n", len(STATE_MAGIC))
    header = json.loads(data[len(STATE_MAGIC):nl])
    header["version"] = version
    body = STATE_MAGIC + json.dumps(header, sort_keys=True).encode() + b"\n" + data[nl + 1:-32]
    return body + hashlib.sha256(body).digest()


def _flipped(data: bytes) -> bytes:
    """One bit of the payload flipped (the middle byte of the pickle)."""
    b = bytearray(data)
    b[len(b) // 2] ^= 0x01
    return bytes(b)


def _serialized(fmu_path, steps: int) -> bytes:
    with Fmu(fmu_path, instance="donor") as g:
        for _ in range(steps):
            g.step(_h(g))
        return g.fmu.serializeFMUstate(g.fmu.getFMUstate())


def _bad_states(fmu_dir, name: str, own: bytes) -> dict[str, bytes]:
    return {
        "foreign": _serialized(fmu_dir / f"{FOREIGN[name]}.fmu", 7),
        "flipped byte": _flipped(own),
        "truncated": own[:-100],
        "wrong version": _with_version(own, STATE_VERSION + 1),
        "not a state": b"\x80\x04garbage" * 8,
    }


WHY = {"foreign": "belongs to", "flipped byte": "checksum", "truncated": "truncated",
       "wrong version": "version", "not a state": "not a serialized dpcosim FMU state"}


@pytest.mark.parametrize("name", NAMES)
def test_a_bad_state_is_refused_and_the_instance_is_exactly_as_it_was(fmu_dir, name):
    """For each kind of bad state: fmi2SetFMUstate returns fmi2Error, the log says why,
    every output is what it was, and the next steps equal those of a twin instance that
    never saw the bad state (same inputs, bit for bit)."""
    path = fmu_dir / f"{name}.fmu"
    with Fmu(path, instance="a") as f, Fmu(path, instance="twin") as twin:
        h = _h(f)
        for _ in range(5):
            f.step(h)
            twin.step(h)
        own = f.fmu.serializeFMUstate(f.fmu.getFMUstate())
        for kind, data in _bad_states(fmu_dir, name, own).items():
            before = _outputs(f)
            f.messages.clear()
            state = f.fmu.deSerializeFMUstate(data)
            with pytest.raises(FMICallException, match="status 3"):
                f.fmu.setFMUstate(state)
            f.fmu.freeFMUstate(state)
            assert any("fmi2SetFMUstate refused" in m and WHY[kind] in m for m in f.messages), (kind, f.messages)
            assert _outputs(f) == before, kind
            f.step(h)
            twin.step(h)
            assert _outputs(f) == _outputs(twin), kind


@pytest.mark.parametrize("name", NAMES)
def test_an_in_memory_state_of_another_fmu_is_refused_too(fmu_dir, name):
    """A host that hands one FMU's fmi2FMUstate (not serialized) to another: refused, unchanged."""
    with Fmu(fmu_dir / f"{name}.fmu", instance="a") as f, \
            Fmu(fmu_dir / f"{FOREIGN[name]}.fmu", instance="b") as other:
        h = _h(f)
        f.step(h)
        other.step(_h(other))
        before = _outputs(f)
        with pytest.raises(FMICallException, match="status 3"):
            f.fmu.setFMUstate(other.fmu.getFMUstate())
        assert any("belongs to" in m for m in f.messages), f.messages
        assert _outputs(f) == before
        f.step(h)


@pytest.mark.parametrize("name", NAMES)
def test_a_serialized_state_round_trips_bit_for_bit_into_a_fresh_instance(fmu_dir, name):
    """Save after 10 steps, run 10 more; a new instance set to the saved bytes runs the same
    10 steps to the same outputs (==). The bytes start with the magic line and name the FMU."""
    path = fmu_dir / f"{name}.fmu"
    with Fmu(path, instance="a") as f:
        h = _h(f)
        for _ in range(10):
            f.step(h)
        data = f.fmu.serializeFMUstate(f.fmu.getFMUstate())
        ref = []
        for _ in range(10):
            f.step(h)
            ref.append(_outputs(f))
    assert data.startswith(STATE_MAGIC) and f'"{name} '.encode() in data[:200]
    with Fmu(path, instance="b") as g:
        g.fmu.setFMUstate(g.fmu.deSerializeFMUstate(data))
        g.t = 10 * h
        got = []
        for _ in range(10):
            g.step(h)
            got.append(_outputs(g))
    assert got == ref
