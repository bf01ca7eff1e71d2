"""Property-based tests of what users and files feed in: plans, names, recordings (hypothesis)."""

import copy

import pytest
import yaml
from conftest import PLANS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hoexp.errors import HoexpError, PlanError, RecordingError
from hoexp.plan import parse_plan
from hoexp.recording import read_run
from hoexp.recording.paths import safe_join

BASE = yaml.safe_load((PLANS / "smoke.yaml").read_text())

values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.lists(st.integers(-5, 300), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


ALL_PATHS = [p for p in _paths(BASE) if p]


def _set(data, path, value):
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return data


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.sampled_from(ALL_PATHS), value=values)
def test_mutated_plan_loads_or_fails_with_plan_error(path, value):
    data = _set(copy.deepcopy(BASE), path, value)
    try:
        text = yaml.safe_dump(data)
    except yaml.YAMLError:
        return
    try:
        parse_plan(text, "fuzz.yaml")
    except PlanError as err:
        assert str(err).startswith("fuzz.yaml: ")


@settings(max_examples=300, deadline=None)
@given(text=st.text(max_size=200))
def test_arbitrary_text_is_a_plan_error(text):
    with pytest.raises(PlanError):
        parse_plan(text, "any.yaml")


@settings(max_examples=500, deadline=None)
@given(name=st.text(max_size=80))
def test_names_never_escape_the_recordings_folder(tmp_path_factory, name):
    root = tmp_path_factory.getbasetemp() / "root"
    try:
        path = safe_join(root, ("subject id", name))
    except HoexpError:
        return
    assert path.parent == root.resolve() and path.name == name


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from hoexp.experiment.headless import headless_session

    root = tmp_path_factory.mktemp("rec")
    headless_session("smoke", "1", str(root), log=lambda s: None)
    return (root / "smoke/1/C0/measurement-01.mcap").read_bytes()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_corrupted_recordings_read_or_fail_clearly(tmp_path, recording, data):
    blob = bytearray(recording)
    cut = data.draw(st.integers(0, len(blob)))
    blob = blob[:cut]
    for _ in range(data.draw(st.integers(0, 5))):
        if blob:
            i = data.draw(st.integers(0, len(blob) - 1))
            blob[i] = data.draw(st.integers(0, 255))
    path = tmp_path / "broken.mcap"
    path.write_bytes(bytes(blob))
    try:
        run = read_run(path)
    except RecordingError as err:
        assert "broken.mcap" in str(err)
        return
    n = len(run.signals["t"])
    assert all(len(v) == n for v in run.signals.values())
