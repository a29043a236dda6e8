"""Property-based fuzzing (Hypothesis) of the scenario loader and of ``--set``/``--grid`` parsing.

The property: whatever bytes, YAML or option text comes in, the call returns or raises one of
pvfc's own exceptions (:class:`~pvfc.exceptions.PvfcError`) with a bounded one-line-able
message; never another exception, a hang or a blow-up. The known hostile cases of issue 16 are
explicit examples.

Profiles: in CI (``CI`` set) derandomised (so no example database), no deadline,
:data:`EXAMPLES` examples per test; locally the same count, random, with the example database
in the system's temporary folder (never in the working tree; ``tests/conftest.py`` also points
Hypothesis's storage folder there); ``PVFC_FUZZ_EXAMPLES=10000`` runs that many per test.
"""

from __future__ import annotations

import copy
import os
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.database import DirectoryBasedExampleDatabase

from pvfc.config import Scenario, apply_overrides, load_scenario, parse_scenario, set_key
from pvfc.exceptions import PvfcError

EXAMPLES = 100
LONG = int(os.environ.get("PVFC_FUZZ_EXAMPLES", "0") or 0)
_COMMON = dict(
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                           HealthCheck.filter_too_much],
)
_DB = DirectoryBasedExampleDatabase(os.path.join(tempfile.gettempdir(), "pvfc-hypothesis",
                                                 "examples"))
# derandomised runs use no database (Hypothesis: derandomize implies database=None)
settings.register_profile("pvfc-ci", max_examples=EXAMPLES, derandomize=True, database=None,
                          **_COMMON)
settings.register_profile("pvfc-dev", max_examples=EXAMPLES, database=_DB, **_COMMON)
settings.register_profile("pvfc-long", max_examples=max(LONG, 1), database=_DB, **_COMMON)
PROFILE = "pvfc-long" if LONG else ("pvfc-ci" if os.environ.get("CI") else "pvfc-dev")
FUZZ = settings(settings.get_profile(PROFILE))
#: longest message a refusal may print (values are cut to 80 characters)
MAX_MESSAGE = 2000

GOOD = {
    "robot": {"name": "paper_2link", "q0": [0.5, 1.2]},
    "field": {"type": "paper_circle"},
    "simulation": {"mode": "sampled", "duration": 0.1},
}


def bomb(levels: int = 9) -> str:
    lines = ['l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


HOSTILE_FILES = [
    (bomb() + "name: *l8\nrobot: {name: paper_2link}\nfield: {type: paper_circle}\n").encode(),
    (bomb() + "robot: {name: paper_2link, q0: *l8}\nfield: {type: paper_circle}\n").encode(),
    (bomb() + "robot: {name: paper_2link}\nfield: {type: paper_circle, radius: *l8}\n").encode(),
    b"a: &a [*a]\n",
    b"a: &a {b: *a}\n",
    b"robot: " + b"[" * 200 + b"]" * 200 + b"\n",
    b"sensor: {seed: " + b"9" * 6000 + b"}\n",
    b"robot: !!python/object/apply:os.system ['echo pwned']\n",
    b"robot: !!binary aGVsbG8=\nfield: {type: paper_circle}\n",
    b"name: ../../x\nrobot: {name: paper_2link}\nfield: {type: paper_circle}\n",
    b"name: /tmp\nrobot: {name: paper_2link}\nfield: {type: paper_circle}\n",
    "robot: {name: paper_2link}\nfield: {type: paper_circle}\n".encode("utf-16"),
    b"name: caf\xe9\n",
    b"\x00\x01\x02",
    b"controller: {Kv: true}\nrobot: {name: paper_2link}\nfield: {type: paper_circle}\n",
    b"simulation: {control_period: 5, duration: 1}\nrobot: {name: p}\nfield: {type: x}\n",
    b"simulation: {substeps: 1.0e+12}\nrobot: {name: p}\nfield: {type: x}\n",
    b"sensor: {seed: -1}\nrobot: {name: p}\nfield: {type: x}\n",
    b"simulation: {method: NOPE}\nrobot: {name: p}\nfield: {type: x}\n",
    b"--- 1\n--- 2\n",
    b"<<: *undefined\n",
    b"? [1, 2]\n: 3\n",
    b"robot: {name: paper_2link}\nrobot: {name: panda}\nfield: {type: paper_circle}\n",
]


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def _check(exc: PvfcError) -> None:
    text = str(exc)
    assert len(text) <= MAX_MESSAGE, text[:300]


scalars = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(2**80), max_value=2**80),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=30),
    st.sampled_from(["auto", "sampled", "continuous", "filter", "paper_circle", "panda",
                     "xz", "pose", "effort", ".inf", "1e-3", "0x10", "null"]),
)
values = st.recursive(scalars, lambda kids: st.lists(kids, max_size=6)
                      | st.dictionaries(st.text(max_size=10), kids, max_size=4), max_leaves=20)
_KEYS = sorted({f"{sec}.{key}" for sec, model in Scenario.model_fields.items()
                if hasattr(model.annotation, "model_fields")
                for key in model.annotation.model_fields}
               | {"name", "description", "field.type", "field.radius", "field.center",
                  "field.speed", "field.gain", "field.points", "field.terms", "robot.name"})
keys = st.one_of(st.sampled_from(_KEYS), st.text(min_size=1, max_size=20))


@FUZZ
@given(data=st.one_of(
    st.binary(max_size=400),
    st.text(max_size=400).map(lambda t: t.encode("utf-8", "surrogatepass")),
    st.dictionaries(st.sampled_from(sorted(Scenario.model_fields)), values, max_size=6)
    .map(lambda d: yaml.safe_dump(d).encode()),
))
@example(data=b"")
def test_the_loader_raises_only_pvfc_errors(folder, data):
    for sample in [data, *HOSTILE_FILES] if data == b"" else [data]:
        path = folder / "s.yaml"
        path.write_bytes(sample)
        try:
            load_scenario(path)
        except PvfcError as exc:
            _check(exc)


@FUZZ
@given(changes=st.lists(st.tuples(st.sampled_from(_KEYS), values), min_size=1, max_size=4))
def test_validation_of_any_values_raises_only_pvfc_errors(changes):
    from pvfc import fields

    data = copy.deepcopy(GOOD)
    for key, value in changes:
        try:
            set_key(data, key, copy.deepcopy(value))
        except PvfcError as exc:  # an intermediate part of the key is a value
            _check(exc)
    try:
        scn = parse_scenario(data, source="fuzz.yaml")
    except PvfcError as exc:
        _check(exc)
        return
    try:
        fields.make(scn.field)
    except PvfcError as exc:
        _check(exc)


@FUZZ
@given(key=keys, raw=st.one_of(st.text(max_size=80), st.sampled_from([
    "[unclosed", "{a: ", "&a [*a]", bomb().replace("\n", ", "), "!!python/name:os.system",
    "9" * 5000, "'", '"', "*x", "a: b: c", "- - -", "\x00", ".nan", "1e400",
])))
@example(key="name", raw="[unclosed")
@example(key="robot.q0", raw="[" * 100)
def test_set_overrides_raise_only_pvfc_errors(key, raw):
    data = copy.deepcopy(GOOD)
    for item in (f"{key}={raw}", raw, f"={raw}", f"{key}.={raw}"):
        try:
            apply_overrides(data, [item])
            parse_scenario(data, source="fuzz.yaml")
        except PvfcError as exc:
            _check(exc)


@FUZZ
@given(items=st.lists(st.one_of(
    st.text(max_size=80),
    st.builds(lambda k, vs: f"{k}=" + ",".join(vs), keys, st.lists(st.text(max_size=12),
                                                                   max_size=5)),
), min_size=1, max_size=3))
@example(items=["name=[unclosed"])
@example(items=["name=" + bomb().replace("\n", " ")])
@example(items=["controller.Kv=[1,2", "controller.Kv=1"])
@example(items=["q0=1,2"])
def test_grid_parsing_raises_only_pvfc_errors(items):
    from pvfc.sweep import parse_grid

    try:
        parse_grid(items)
    except PvfcError as exc:
        _check(exc)


def test_the_long_profile_script_writes_its_record_and_run_all_includes_it(tmp_path):
    """``benchmarks/fuzz_long.py --tiny`` (5 examples per test) and its RESULTS.md section."""
    import json
    import shutil
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "fuzz.json"
    proc = subprocess.run([sys.executable, str(root / "benchmarks" / "fuzz_long.py"), "--tiny",
                           "--workers", "0", "--json", str(out)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    data = json.loads(out.read_text())
    assert data["examples_per_test"] == 5 and data["failed"] == 0 and data["tests"] >= 4
    shutil.copy(root / "benchmarks" / "results" / "scaling.json", tmp_path / "scaling.json")
    report = tmp_path / "RESULTS.md"
    proc = subprocess.run([sys.executable, str(root / "benchmarks" / "run_all.py"),
                           "--report-only", "--results", str(tmp_path), "--out", str(report)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = report.read_text()
    assert "## Fuzzing the loader" in text and "found nothing" in text
