"""The plain case format as a versioned spec: the JSON Schema (draft 2020-12)
and the markdown spec in mjflap/data/format agree with the loader.

``jsonschema`` is not a dependency, so the schema is checked with the small
validator below (the keywords the schema uses, and no others: an unknown
keyword fails the test instead of being ignored). Every JSON example the
package ships (the spec's code blocks, the example case, save_plain's output
of the built-in cases) validates; the loader and the schema agree on which
fields are required, which are known, and which values they refuse; the
worked example's numbers load to the angles the spec says.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from mjflap.cases.loading import synthetic_case
from mjflap.cases.plain import (
    FORMAT_VERSION,
    PLAIN_FORMAT_DOC,
    load_plain,
    plain_schema,
    save_plain,
)
from mjflap.cases.wabbit import builtin_case
from mjflap.core.coefficients import bem
from mjflap.core.kinematics import HAWKMOTH_HOVER, hover_kinematics
from mjflap.core.wing import PlanformTable, from_table
from mjflap.errors import InputError

FORMAT_DIR = Path(str(resources.files("mjflap").joinpath("data", "format")))
EXAMPLE = FORMAT_DIR / "examples" / "table-wing"


# --------------------------------------------------------------------------
# a small draft 2020-12 validator (the subset the schema uses)
# --------------------------------------------------------------------------

KEYWORDS = {"$schema", "$id", "$defs", "$ref", "title", "description", "type", "required",
            "properties", "additionalProperties", "enum", "const", "minimum", "maximum",
            "exclusiveMinimum", "minItems", "maxItems", "uniqueItems", "items", "oneOf"}
TYPES = {"object": dict, "array": list, "string": str, "boolean": bool}


def _is_type(value, name: str) -> bool:
    if name in ("number", "integer"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        return name == "number" or float(value).is_integer()
    return isinstance(value, TYPES[name])


def schema_errors(value, schema: dict, root: dict, where: str = "$") -> list[str]:
    """Every violation of ``schema`` by ``value`` (empty: valid)."""
    unknown = set(schema) - KEYWORDS
    assert not unknown, f"validator does not implement {unknown} (at {where})"
    if "$ref" in schema:
        node = root
        for part in schema["$ref"].removeprefix("#/").split("/"):
            node = node[part]
        return schema_errors(value, node, root, where)
    errors = []
    if "type" in schema and not _is_type(value, schema["type"]):
        return [f"{where}: not of type {schema['type']}"]
    if "const" in schema and value != schema["const"]:
        errors.append(f"{where}: != {schema['const']!r}")
    if "enum" in schema and not any(value == e and type(value) is type(e)
                                    for e in schema["enum"]):
        errors.append(f"{where}: not one of {schema['enum']}")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if "minimum" in schema and value < schema["minimum"]:
            errors.append(f"{where}: < {schema['minimum']}")
        if "maximum" in schema and value > schema["maximum"]:
            errors.append(f"{where}: > {schema['maximum']}")
        if "exclusiveMinimum" in schema and value <= schema["exclusiveMinimum"]:
            errors.append(f"{where}: <= {schema['exclusiveMinimum']}")
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0):
            errors.append(f"{where}: fewer than {schema['minItems']} items")
        if len(value) > schema.get("maxItems", math.inf):
            errors.append(f"{where}: more than {schema['maxItems']} items")
        if schema.get("uniqueItems") and len({json.dumps(v) for v in value}) != len(value):
            errors.append(f"{where}: items not unique")
        if "items" in schema:
            for i, v in enumerate(value):
                errors += schema_errors(v, schema["items"], root, f"{where}[{i}]")
    if isinstance(value, dict):
        for key in schema.get("required", ()):
            if key not in value:
                errors.append(f"{where}: {key!r} is required")
        props = schema.get("properties", {})
        for key, v in value.items():
            if key in props:
                errors += schema_errors(v, props[key], root, f"{where}.{key}")
            elif schema.get("additionalProperties", True) is False:
                errors.append(f"{where}: unknown property {key!r}")
    if "oneOf" in schema:
        ok = [s for s in schema["oneOf"] if not schema_errors(value, s, root, where)]
        if len(ok) != 1:
            errors.append(f"{where}: matches {len(ok)} of the oneOf branches")
    return errors


@pytest.fixture(scope="module")
def schema():
    return plain_schema()


def test_schema_is_draft_2020_12_and_versioned(schema):
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["properties"]["format_version"]["maximum"] == FORMAT_VERSION
    assert str(FORMAT_VERSION) in schema["$id"] and f"version {FORMAT_VERSION}" in schema["title"]
    assert PLAIN_FORMAT_DOC.startswith(f"# mjflap plain case format, version {FORMAT_VERSION}")


def test_the_validator_rejects_what_it_should(schema):
    good = {"density_kg_m3": 1.2, "wing_length_m": 0.05, "mean_chord_m": 0.02,
            "frequency_hz": 25, "stroke_plane_angle_rad": 0.0, "sides": ["right"]}
    assert schema_errors(good, schema, schema) == []
    for bad in ({**good, "density_kg_m3": 0}, {**good, "sides": ["right", "right"]},
                {**good, "sides": []}, {**good, "periodic": 1}, {**good, "planform": "moth"},
                {**good, "planform": {"r_m": [0, 1], "chord_m": [1, 1]}},
                {**good, "freestream_m_s": [1, 2]}, {**good, "format_version": 2},
                {**good, "vertical": [0, 0, True]}, {**good, "planforms": "hawkmoth"}):
        assert schema_errors(bad, schema, schema), bad


# --------------------------------------------------------------------------
# shipped examples
# --------------------------------------------------------------------------


def make_table_wing_example(folder: Path) -> tuple[Path, Path]:
    """The shipped example: one hover wingbeat (mjflap's hawkmoth-hover waveform
    at 25 Hz, horizontal stroke plane) of a tapered wing with its leading edge on
    the feathering axis, loads from the BEM, orientation as span/chord vectors,
    80 rows, half-open, periodic."""
    table = PlanformTable(r=[0.0, 0.01, 0.05], chord=[0.01, 0.02, 0.01],
                          leading_edge=[0.0, 0.0, 0.0])
    wing = from_table(table, name="tapered", source="example table")
    kin = hover_kinematics(replace(HAWKMOTH_HOVER, frequency=25.0, stroke_plane_angle=0.0))
    case = synthetic_case(kin, bem(wing, 1.225), cycles=1, samples_per_cycle=80,
                          name="table-wing", periodic=True)
    case = replace(case, wing_length=0.05, mean_chord=0.015)
    csv_path, json_path = save_plain(case, folder / "table-wing", orientation="vectors",
                                     overwrite=True)
    meta = json.loads(json_path.read_text())
    meta["description"] = ("one hover wingbeat of a tapered wing, leading edge on the axis; "
                           "loads from mjflap's BEM (synthetic)")
    meta["meta"] = {"made_by": "tests/test_plain_spec.py::make_table_wing_example"}
    json_path.write_text(json.dumps(meta, indent=2) + "\n")
    return csv_path, json_path


def test_shipped_example_is_what_its_generator_makes(tmp_path):
    """The files in mjflap/data/format/examples/table-wing are reproducible."""
    make_table_wing_example(tmp_path)
    shipped, made = load_plain(EXAMPLE), load_plain(tmp_path)
    assert shipped.periodic and shipped.samples == 80
    np.testing.assert_allclose(shipped.time, made.time, rtol=0, atol=1e-15)
    for key in ("rotation", "force", "moment"):
        np.testing.assert_allclose(getattr(shipped.wings[0], key), getattr(made.wings[0], key),
                                   rtol=1e-12, atol=1e-15)
    assert json.loads((EXAMPLE / "table-wing.json").read_text()) == json.loads(
        (tmp_path / "table-wing.json").read_text())


def _doc_json_blocks() -> list[dict]:
    blocks = re.findall(r"```json\n(.*?)```", PLAIN_FORMAT_DOC, re.S)
    assert len(blocks) >= 2
    return [json.loads(b if b.lstrip().startswith("{") else "{" + b + "}") for b in blocks]


def test_every_shipped_example_validates(schema, tmp_path):
    docs = [json.loads(p.read_text()) for p in sorted(FORMAT_DIR.rglob("*.json"))
            if p.name != "plain-case.schema.json"]
    assert docs, "no example case shipped"
    for d in _doc_json_blocks():
        if "planform" in d and len(d) == 1:  # the planform fragment of section 2.1
            d = {**docs[0], **d}
        docs.append(d)
    for name in ("bumblebee_forward", "musca_phi129.76_phim10.34_dTau0.00"):
        _, json_path = save_plain(builtin_case(name), tmp_path / name[:5])
        docs.append(json.loads(json_path.read_text()))
    for d in docs:
        assert schema_errors(d, schema, schema) == [], d.get("name")
    # the spec's example JSON is the shipped example's
    example = json.loads((EXAMPLE / "table-wing.json").read_text())
    spec_example = _doc_json_blocks()[-1]
    assert {k: example[k] for k in spec_example if k != "planform"} == {
        k: v for k, v in spec_example.items() if k != "planform"}
    assert {k: example["planform"][k] for k in ("r_m", "chord_m", "leading_edge_m")} == \
        spec_example["planform"]


# --------------------------------------------------------------------------
# loader and schema agree
# --------------------------------------------------------------------------

FULL = {"format": "mjflap-plain-case", "format_version": 1, "name": "n", "description": "d",
        "density_kg_m3": 1.225, "wing_length_m": 0.05, "mean_chord_m": 0.015,
        "frequency_hz": 25.0, "stroke_plane_angle_rad": 0.0, "freestream_m_s": [0, 0, 0],
        "vertical": [0, 0, 1], "sides": ["right"], "periodic": True, "meta": {"who": "me"},
        "planform": {"r_m": [0.0, 0.01, 0.05], "chord_m": [0.01, 0.02, 0.01],
                     "leading_edge_m": [0.0, 0.0, 0.0]}}
WRONG_TYPE = {"number": "x", "integer": 1.5, "string": 7, "boolean": 1, "array": "x",
              "object": [1]}


def _case_with(tmp_path: Path, meta: dict) -> Path:
    folder = tmp_path / f"c{len(list(tmp_path.iterdir()))}"
    folder.mkdir()
    (folder / "c.csv").write_text((EXAMPLE / "table-wing.csv").read_text())
    (folder / "c.json").write_text(json.dumps(meta))
    return folder


def test_the_full_document_is_valid_for_both(schema, tmp_path):
    assert set(FULL) == set(schema["properties"])
    assert schema_errors(FULL, schema, schema) == []
    assert load_plain(_case_with(tmp_path, FULL)).periodic


def test_loader_and_schema_agree_on_required_fields(schema, tmp_path):
    required = set(schema["required"])
    for key in schema["properties"]:
        doc = {k: v for k, v in FULL.items() if k != key}
        assert bool(schema_errors(doc, schema, schema)) == (key in required), key
        if key in required:
            with pytest.raises(InputError, match=rf"c\.json.*{key}"):
                load_plain(_case_with(tmp_path, doc))
        else:
            load_plain(_case_with(tmp_path, doc))


def test_loader_and_schema_agree_on_refused_values(schema, tmp_path):
    bad_values = {"format": "other", "format_version": 2, "density_kg_m3": -1.0,
                  "stroke_plane_angle_rad": 7.0, "sides": ["right", "right"],
                  "planform": "moth", "freestream_m_s": [1, 2], "vertical": [0, 0]}
    for key, sub in schema["properties"].items():
        typ = sub.get("type") or schema["$defs"].get(sub.get("$ref", "#//").split("/")[-1],
                                                    {}).get("type")
        cases = [bad_values[key]] if key in bad_values else []
        if typ:
            cases.append(WRONG_TYPE[typ])
        for value in cases:
            doc = {**FULL, key: value}
            assert schema_errors(doc, schema, schema), (key, value)
            with pytest.raises(InputError, match=rf"c\.json.*{key}"):
                load_plain(_case_with(tmp_path, doc))
    doc = {**FULL, "periodc": True}
    assert schema_errors(doc, schema, schema)
    with pytest.raises(InputError, match=r"c\.json.*unknown field.*periodc"):
        load_plain(_case_with(tmp_path, doc))
    table = schema["$defs"]["planform_table"]
    for key in table["required"]:
        planform = {k: v for k, v in FULL["planform"].items() if k != key}
        doc = {**FULL, "planform": planform}
        assert schema_errors(doc, schema, schema)
        with pytest.raises(InputError, match=rf"c\.json.*planform.*{key}"):
            load_plain(_case_with(tmp_path, doc))
    doc = {**FULL, "planform": {**FULL["planform"], "twist": [0, 0, 0]}}
    assert schema_errors(doc, schema, schema)
    with pytest.raises(InputError, match=r"c\.json.*planform.*twist"):
        load_plain(_case_with(tmp_path, doc))


# --------------------------------------------------------------------------
# the worked example of section 6
# --------------------------------------------------------------------------


def test_worked_example_rows_load_to_the_angles_the_spec_says(tmp_path):
    """Each orientation row of §6, padded into a case of 3 identical rows, loads
    to phi = 30 deg, theta = 0, alpha = 60 deg (theta_sp = 0)."""
    section = PLAIN_FORMAT_DOC.split("## 6. Worked example")[1].split("```json")[0]
    pairs = re.findall(r"^    (time_s,\S+)\n    (0\.0,\S+)$", section, re.M)
    assert len(pairs) == 4
    loads = ",".join(f"right_{q}_{x}_{u}" for q, u in (("force", "N"), ("moment", "Nm"))
                     for x in "xyz")
    for i, (header, row) in enumerate(pairs):
        folder = tmp_path / f"row{i}"
        folder.mkdir()
        values = row.split(",")[1:]
        lines = [f"{header},{loads}"] + [",".join([repr(k * 0.001), *values] + ["0.0"] * 6)
                                         for k in range(3)]
        (folder / "c.csv").write_text("\n".join(lines) + "\n")
        (folder / "c.json").write_text(json.dumps(
            {"density_kg_m3": 1.2, "wing_length_m": 0.05, "mean_chord_m": 0.02,
             "frequency_hz": 25.0, "stroke_plane_angle_rad": 0.0, "sides": ["right"],
             "periodic": False}))
        case = load_plain(folder)
        from mjflap.cases.case import eq21_angles

        phi, theta, alpha = eq21_angles(case.wings[0].rotation)
        np.testing.assert_allclose([phi[0], theta[0], alpha[0]],
                                   [math.radians(30), 0.0, math.radians(60)], atol=1e-15)


def test_example_bem_reproduces_its_own_loads_through_the_plain_path(tmp_path):
    """End to end: loads made from the analytic Fourier kinematics (compiled
    path) are read back through span/chord vectors -> eq 2.1 angles -> periodic
    splines -> regressors, and the BEM judges them to 1e-6 (measured 4.5e-7 /
    2.1e-7); the same rows read as a transient miss by > 1e-4 (2.8e-4)."""
    from mjflap.cases.fitting import prepare
    from mjflap.cases.validation import validate

    out = validate([prepare(load_plain(EXAMPLE), skip_cycles=1)])
    assert out["bem"]["force_error"] < 1e-6 and out["bem"]["power_error"] < 1e-6
    assert out["bem"]["force_pcc"] > 1 - 1e-9
    meta = json.loads((EXAMPLE / "table-wing.json").read_text())
    folder = tmp_path / "t"
    folder.mkdir()
    (folder / "t.csv").write_text((EXAMPLE / "table-wing.csv").read_text())
    (folder / "t.json").write_text(json.dumps({**meta, "periodic": False}))
    transient = validate([prepare(load_plain(folder), skip_cycles=0)])
    assert transient["bem"]["force_error"] > 1e-4
