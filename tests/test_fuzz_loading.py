"""Loading and validation under mutation: every shipped scenario and campaign spec, changed
at random, gives either a valid result or one error, one line, that names the file and
what was wrong; never another exception.

In process and simulating nothing; seeded (derandomized) and bounded in examples, so the
same inputs run in every CI run. The mutations act on the parsed document (a value
replaced by one of another type, out of range, NaN or infinite, a huge array; a key or
section added or removed), written back as TOML, and on the file's bytes (cut short,
bytes that are not UTF-8).
"""

from __future__ import annotations

import json
import math
import shutil
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim.campaign import CampaignError, load_campaign
from sim.scenario import ScenarioError, load_scenario

SHIPPED = sorted((Path(__file__).resolve().parent.parent / "scenarios").glob("*.toml"))
SCENARIOS = [p for p in SHIPPED if not p.name.startswith("campaign_")]
CAMPAIGNS = [p for p in SHIPPED if p.name.startswith("campaign_")]
FUZZ = settings(
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
# The checks that relate two keys name the key they report, which need not be the one
# a mutation changed (a changed control rate is reported at the log rate it no longer
# divides, say).
CROSS_FIELD = ("control.rate_hz", "log.rate_hz", "runs (scenarios x sweep values")


def _toml_string(text: str) -> str:
    """A TOML basic string: backslash, quote and control characters escaped."""
    out = []
    for c in text:
        if c in '"\\':
            out.append("\\" + c)
        elif ord(c) < 0x20 or ord(c) == 0x7F:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(c)
    return '"' + "".join(out) + '"'


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{_toml_string(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"


def to_toml(document: dict) -> str:
    """A TOML text of ``document``: one top-level key a line, tables inline."""
    return "".join(f"{_toml_string(k)} = {_toml_value(v)}\n" for k, v in document.items())


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key or index path in a parsed document, tables and arrays included."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for key, value in items:
        out.append((*prefix, key))
        if isinstance(value, dict | list) and len(value) < 50:
            out += _paths(value, (*prefix, key))
    return out


def _dotted(path: tuple) -> str:
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


KEYS = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=1, max_size=12)
SCALARS = st.one_of(
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.booleans(),
)
VALUES = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=5),
    st.dictionaries(KEYS, SCALARS, max_size=3),
    st.sampled_from([[0.0] * 100_000, [1] * 100_000, "x" * 100_000]),  # huge
)


def _mutate(document: dict, data: st.DataObject) -> tuple[dict, tuple]:
    """The document changed once; returns it and the key path of the change."""
    document = json.loads(json.dumps(document, allow_nan=True))
    path = data.draw(st.sampled_from(_paths(document)))
    *parents, last = path
    node = document
    for part in parents:
        node = node[part]
    action = data.draw(st.sampled_from(["replace", "replace", "add", "delete", "section"]))
    if action == "replace":
        node[last] = data.draw(VALUES)
        return document, path
    if action == "delete" and isinstance(node, dict):
        del node[last]
        return document, path
    if action == "section":
        name = data.draw(KEYS)
        document[name] = data.draw(st.dictionaries(KEYS, SCALARS, min_size=1, max_size=2))
        return document, (name,)
    key = data.draw(KEYS)
    if isinstance(node[last], dict):
        node[last][key] = data.draw(VALUES)
        return document, (*path, key)
    document[key] = data.draw(VALUES)
    return document, (key,)


def _names(message: str, path: tuple) -> bool:
    """The message names the key at ``path`` (as the loaders print keys: dotted, with
    list indices, through repr for odd characters), or its table and its last key (a
    missing key). A long name may be cut short (:func:`sim.scenario.shown`)."""
    escaped = [repr(_dotted(path[:n]))[1:-1][:40] for n in range(1, len(path) + 1)]
    last = repr(str(path[-1]))[1:-1][:40]
    return escaped[-1] in message or (last in message and escaped[0] in message)


def _check(path: Path, changed: tuple | None) -> None:
    """Loading ``path`` gives a result or one error of one line naming the file (and the
    changed key, unless the error is a cross-field one or the change was in a campaign's
    ``set`` or ``sweep``, whose errors name the scenario key they set)."""
    loader = load_campaign if path.name.startswith("campaign_") else load_scenario
    try:
        loader(path)
    except (ScenarioError, CampaignError) as err:
        message = str(err)
        assert "\n" not in message, message
        assert message.startswith(f"{path}: "), message
        if (
            changed is not None
            and changed[0] not in ("set", "sweep")
            and not any(key in message for key in CROSS_FIELD)
        ):
            assert _names(message, changed), (changed, message)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the shipped scenarios, so that a campaign's relative paths resolve."""
    folder = tmp_path_factory.mktemp("fuzz")
    for path in SHIPPED:
        shutil.copy(path, folder / path.name)
    return folder


def _fuzz_document(source: Path, folder: Path, data: st.DataObject) -> None:
    document = tomllib.loads(source.read_text())
    mutated, changed = _mutate(document, data)
    path = folder / f"{source.stem}_mutated.toml"  # a campaign's name keeps its prefix
    path.write_text(to_toml(mutated), encoding="utf-8")
    _check(path, changed)


@pytest.mark.parametrize("source", SCENARIOS, ids=[p.stem for p in SCENARIOS])
@FUZZ
@given(data=st.data())
def test_mutated_scenarios_load_or_name_the_key(source: Path, folder: Path, data) -> None:
    _fuzz_document(source, folder, data)


@pytest.mark.parametrize("source", CAMPAIGNS, ids=[p.stem for p in CAMPAIGNS])
@settings(FUZZ, max_examples=25)
@given(data=st.data())
def test_mutated_campaigns_load_or_name_the_key(source: Path, folder: Path, data) -> None:
    _fuzz_document(source, folder, data)


@pytest.mark.parametrize("source", SHIPPED, ids=[p.stem for p in SHIPPED])
@settings(FUZZ, max_examples=30)
@given(data=st.data())
def test_damaged_files_load_or_say_what_was_expected(source: Path, folder: Path, data) -> None:
    """A file cut short, or with bytes that are not UTF-8, fails with one line that names
    it, or (cut at a line's end) still loads."""
    raw = source.read_bytes()
    cut = data.draw(st.integers(0, len(raw)))
    damaged = raw[:cut]
    if data.draw(st.booleans()):
        at = data.draw(st.integers(0, len(damaged)))
        damaged = (
            damaged[:at]
            + data.draw(st.sampled_from([b"\xcc", b"\xff\xfe", b"\x80"]))
            + (damaged[at:])
        )
    path = folder / (("campaign_" if source.name.startswith("campaign_") else "") + "cut.toml")
    path.write_bytes(damaged)
    _check(path, None)
