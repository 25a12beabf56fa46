"""Scene validation: every bad input is a SceneError naming the key, the value and what is allowed."""

import math

import pytest

from wetcloth.model import build_model
from wetcloth.scene import SCHEMA, SceneError, list_scenes, load_scene, parse_override, validate

FLOAT_KEYS = [f"{sec}.{k}" for sec, keys in SCHEMA.items() for k, key in keys.items() if key.kind == "float"]


def _raw(name, value):
    sec, key = name.split(".")
    return {sec: {key: value}}


def _error(raw) -> str:
    with pytest.raises(SceneError) as exc:
        validate(raw)
    return str(exc.value)


def _value_texts(value):
    """The ways a message may show a value: its repr, or as the float it was normalised to."""
    texts = {repr(value), str(value)}
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        texts.add(repr(float(value)))
    return texts


def _assert_names_value(msg, value):
    assert any(t in msg for t in _value_texts(value)), f"{msg!r} does not show the value {value!r}"


# --- unknown names --------------------------------------------------------------------------------


def test_unknown_section_is_named_with_the_allowed_sections():
    """An unknown section names itself and lists the sections that exist."""
    msg = _error({"clothes": {"wetness": 0.5}})
    assert "clothes" in msg
    for sec in SCHEMA:
        assert sec in msg


def test_unknown_key_is_named_with_the_allowed_keys():
    """An unknown key is named as section.key and the section's keys are listed."""
    msg = _error({"cloth": {"wetnes": 0.5}})
    assert "cloth.wetnes" in msg
    for k in SCHEMA["cloth"]:
        assert k in msg


def test_section_that_is_not_a_table():
    """A section given as a plain value (cloth = 1) is rejected, naming the section."""
    msg = _error({"cloth": 1})
    assert "[cloth]" in msg and "table" in msg


# --- types ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", FLOAT_KEYS)
def test_every_float_key_rejects_a_string(name):
    """Every float key given a string names the key, shows the string and says a number is expected."""
    msg = _error(_raw(name, "abc"))
    assert name in msg
    assert "'abc'" in msg
    assert "a number in" in msg
    key = SCHEMA[name.split(".")[0]][name.split(".")[1]]
    assert f"{key.lo:g}, {key.hi:g}]" in msg


@pytest.mark.parametrize("name", FLOAT_KEYS)
def test_every_float_key_rejects_a_bool(name):
    """A TOML boolean is not a number for any float key."""
    msg = _error(_raw(name, True))
    assert name in msg and "True" in msg


@pytest.mark.parametrize("name", FLOAT_KEYS)
def test_every_float_key_rejects_nan_from_an_override(name):
    """`--set KEY=nan` (a TOML float) is rejected for every float key, showing nan."""
    with pytest.raises(SceneError) as exc:
        load_scene(None, [f"{name}=nan"])
    msg = str(exc.value)
    assert name in msg and "nan" in msg


def test_nan_override_is_parsed_as_a_float_nan():
    """parse_override turns the TOML literal nan into a float NaN (so validation, not parsing, rejects it)."""
    sec, key, value = parse_override("cloth.wetness=nan")
    assert (sec, key) == ("cloth", "wetness")
    assert isinstance(value, float) and math.isnan(value)


def test_cloth_wetness_nan_message():
    """cloth.wetness=nan names the key, the value and the range [0, 1]."""
    with pytest.raises(SceneError) as exc:
        load_scene("one_pinch", ["cloth.wetness=nan"])
    msg = str(exc.value)
    assert "cloth.wetness" in msg and "nan" in msg and "[0, 1]" in msg


def test_infinity_only_where_the_range_is_unbounded():
    """inf is rejected for a bounded key but accepted for air.entry_pressure_pa (range up to inf)."""
    with pytest.raises(SceneError, match=r"cloth\.size_m = inf"):
        load_scene(None, ["cloth.size_m=inf"])
    assert load_scene(None, ["air.entry_pressure_pa=inf"])["air"]["entry_pressure_pa"] == math.inf


def test_nan_inside_a_vector_or_a_point():
    """NaN inside object.center_m or a pull point is rejected, naming the key."""
    msg = _error({"object": {"kind": "sphere", "center_m": [math.nan, 0.0, 0.0]}})
    assert "object.center_m" in msg and "nan" in msg and "three numbers" in msg
    msg = _error({"pull": {"points": [[math.nan, 0.5]]}})
    assert "pull.points" in msg and "nan" in msg


# --- ranges and choices -----------------------------------------------------------------------------

RANGE_CASES = [
    ("cloth.size_m", 0, "(0, 10]"),
    ("cloth.size_m", -1, "(0, 10]"),
    ("cloth.size_m", 11, "(0, 10]"),
    ("cloth.resolution", 1, "[2, 500]"),
    ("cloth.resolution", 501, "[2, 500]"),
    ("cloth.resolution", 2.5, "[2, 500]"),
    ("cloth.resolution", True, "[2, 500]"),
    ("cloth.wetness", -0.1, "[0, 1]"),
    ("cloth.wetness", 1.5, "[0, 1]"),
    ("cloth.areal_density_kg_m2", 0, "(0, 10]"),
    ("cloth.stretch_stiffness_n_m", 0, "(0, 1e+06]"),
    ("cloth.stretch_stiffness_n_m", -5, "(0, 1e+06]"),
    ("cloth.bending_rigidity_nm", -1, "[0, 1]"),
    ("air.initial_volume_cm3", -1, "[0, 100000]"),
    ("air.leak_conductance", -1e-9, "[0, 1]"),
    ("air.entry_pressure_pa", 0, "(0, inf]"),
    ("air.entry_pressure_pa", -5, "(0, inf]"),
    ("pull.height_m", -0.1, "[0, 10]"),
    ("pull.speed_m_s", 0, "(0, 100]"),
    ("solver.dt_s", -1, "[0, 0.1]"),
    ("solver.dt_s", 1.0, "[0, 0.1]"),
]


@pytest.mark.parametrize("name,value,bounds", RANGE_CASES, ids=[f"{n}={v!r}" for n, v, _ in RANGE_CASES])
def test_out_of_range_value(name, value, bounds):
    """An out-of-range (or wrongly typed) number names the key, the value and the allowed bounds."""
    msg = _error(_raw(name, value))
    assert name in msg
    _assert_names_value(msg, value)
    assert bounds in msg


def test_resolution_int_message_says_integer():
    """cloth.resolution = 2.5 says an integer is expected, not just a number."""
    assert "an integer" in _error({"cloth": {"resolution": 2.5}})


@pytest.mark.parametrize(
    "name,value",
    [("object.kind", "cone"), ("solver.integrator", "rk4")],
)
def test_bad_choice_lists_the_choices(name, value):
    """A string outside its choices names the key, the value and every allowed choice."""
    msg = _error(_raw(name, value))
    assert name in msg and repr(value) in msg
    sec, key = name.split(".")
    for choice in SCHEMA[sec][key].choices:
        assert repr(choice) in msg


POINTS_CASES = [0.5, "0.5,0.5", [0.5, 0.5], [[1.5, 0.5]], [[0.5, -0.1]], [[0.5]], [[0.5, 0.5, 0.5]], [["a", 0.5]],
                [[True, 0.5]]]


@pytest.mark.parametrize("value", POINTS_CASES, ids=[repr(v) for v in POINTS_CASES])
def test_bad_pull_points(value):
    """pull.points that are not a list of [u, v] pairs in [0, 1] name the key, the value and the rule."""
    msg = _error({"pull": {"points": value}})
    assert "pull.points" in msg
    assert repr(value) in msg
    assert "[u, v]" in msg and "[0, 1]" in msg


# --- object kinds -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kind,key,takes",
    [("plane", "radius_m", "tilt_deg"), ("sphere", "tilt_deg", "radius_m"), ("box", "radius_m", "size_m"),
     ("none", "tilt_deg", "no other keys")],
)
def test_object_key_that_does_not_belong_to_the_kind(kind, key, takes):
    """An object key of another kind names the key, the kind and the keys this kind takes."""
    msg = _error({"object": {"kind": kind, key: 0.2}})
    assert f"object.{key}" in msg and repr(kind) in msg and takes in msg


def test_object_key_of_another_kind_with_the_default_kind():
    """object.radius_m without a kind is checked against the default kind, plane."""
    msg = _error({"object": {"radius_m": 0.2}})
    assert "object.radius_m" in msg and "'plane'" in msg


def test_mesh_without_path():
    """object.kind = 'mesh' without object.path says the path is needed."""
    msg = _error({"object": {"kind": "mesh"}})
    assert "object.path" in msg and "'mesh'" in msg


# --- cross-key rules --------------------------------------------------------------------------------


@pytest.mark.parametrize("lift", [1e-4, 5e-5])
def test_lift_gap_must_exceed_touch_gap(lift):
    """contact.lift_gap_m <= contact.touch_gap_m is rejected, naming both keys and values."""
    msg = _error({"contact": {"touch_gap_m": 1e-4, "lift_gap_m": lift}})
    assert "contact.lift_gap_m" in msg and "contact.touch_gap_m" in msg
    assert repr(lift) in msg and repr(1e-4) in msg


@pytest.mark.parametrize("prefix", ["cloth", "wet"])
def test_kinetic_friction_must_not_exceed_static(prefix):
    """friction_kinetic > friction_static is rejected for the dry and the wet coefficients."""
    msg = _error({prefix: {"friction_static": 0.2, "friction_kinetic": 0.25}})
    assert f"{prefix}.friction_kinetic" in msg and f"{prefix}.friction_static" in msg
    assert "0.25" in msg and "0.2" in msg


def test_equal_friction_coefficients_are_allowed():
    """friction_kinetic == friction_static is allowed (the rule is 'must not exceed')."""
    scene = validate({"cloth": {"friction_static": 0.3, "friction_kinetic": 0.3}})
    assert scene["cloth"]["friction_kinetic"] == 0.3


# --- model-level mistakes (build_model) --------------------------------------------------------------


def test_trapped_air_on_a_dry_cloth_builds_a_dome_without_the_air_model():
    """A cloth too dry to seal starts over its trapped air as a dome but models no air: the air escapes."""
    from wetcloth import Simulation

    scene = load_scene("dry_one_pinch", {"air.initial_volume_cm3": 10.0, "cloth.resolution": 6, "pull.points": []})
    model = build_model(scene)
    assert "air" not in model.effects
    sim = Simulation(model)
    assert sim.summary()["max_height_m"] > 0.0  # the dome
    sim.advance(0.3, record=False)
    assert sim.summary()["max_height_m"] < 1e-3  # fallen: nothing held the air


def test_trapped_air_without_an_object_is_rejected_at_build():
    """air.initial_volume_cm3 > 0 with object.kind = 'none' is rejected, naming the object kind."""
    scene = load_scene("one_pinch", {"air.initial_volume_cm3": 10.0, "object.kind": "none", "cloth.resolution": 6})
    with pytest.raises(SceneError, match=r"air\.initial_volume_cm3.*object\.kind = 'none'"):
        build_model(scene)


@pytest.mark.parametrize(
    "points,radius",
    [([[0.5, 0.5], [0.5, 0.5]], 0.006), ([[0.5, 0.5], [0.6, 0.5]], 0.05)],
    ids=["same-point", "radii-overlap"],
)
def test_overlapping_pinches(points, radius):
    """Two pinches that grab a common point are rejected at build_model, naming pull.points."""
    scene = load_scene("one_pinch", {"pull.points": points, "pull.radius_m": radius, "cloth.resolution": 6})
    with pytest.raises(SceneError, match=r"pull\.points.*overlaps"):
        build_model(scene)


def test_hold_edge_with_a_pinch_on_the_edge():
    """pull.hold_edge with a pinch on the free edge is rejected at build_model."""
    scene = load_scene("one_pinch", {"pull.points": [[0.0, 0.5]], "pull.hold_edge": True, "cloth.resolution": 6})
    with pytest.raises(SceneError, match=r"pull\.hold_edge"):
        build_model(scene)


# --- files, names and override syntax ---------------------------------------------------------------


def test_scene_file_that_is_not_toml(tmp_path):
    """A scene file with a TOML syntax error names the file and says it is not valid TOML."""
    path = tmp_path / "broken.toml"
    path.write_text("[cloth]\nwetness = = 0.5\n")
    with pytest.raises(SceneError) as exc:
        load_scene(path)
    msg = str(exc.value)
    assert str(path) in msg and "not valid TOML" in msg


def test_scene_file_errors_name_the_file(tmp_path):
    """An unknown key in a scene file names the file it came from."""
    path = tmp_path / "mine.toml"
    path.write_text("[cloth]\nwetnes = 0.5\n")
    with pytest.raises(SceneError, match=r"mine\.toml: unknown key cloth\.wetnes"):
        load_scene(path)


def test_unknown_scene_name_lists_the_scenes():
    """A scene name that does not exist is named and every built-in scene is listed."""
    with pytest.raises(SceneError) as exc:
        load_scene("no_such_scene")
    msg = str(exc.value)
    assert "'no_such_scene'" in msg
    scenes = list_scenes()
    assert len(scenes) >= 2
    for name in scenes:
        assert name in msg


@pytest.mark.parametrize(
    "text,fragment",
    [("cloth.wetness", "SECTION.KEY=VALUE"), ("wetness=0.5", "SECTION.KEY"), ("a.b.c=1", "SECTION.KEY"),
     ("pull.points=[[0.5,", "not a TOML value"), ("cloth.wetness=", "not a TOML value")],
)
def test_bad_override_syntax(text, fragment):
    """A malformed --set is rejected, quoting the text and saying what form is expected."""
    with pytest.raises(SceneError) as exc:
        parse_override(text)
    msg = str(exc.value)
    assert repr(text) in msg and fragment in msg


def test_dict_override_without_section():
    """A dict override key without a section is rejected, naming it."""
    with pytest.raises(SceneError, match=r"'wetness'.*SECTION\.KEY"):
        load_scene("one_pinch", {"wetness": 0.5})


def test_bad_value_in_a_dict_override():
    """A dict override is validated like a scene file value."""
    with pytest.raises(SceneError, match=r"cloth\.wetness = 2\.0 is not allowed.*\[0, 1\]"):
        load_scene("one_pinch", {"cloth.wetness": 2.0})


# --- the good path ----------------------------------------------------------------------------------


def test_overrides_apply_and_switch_the_object_kind():
    """A points override and object.kind=sphere give a sphere scene with those points and sphere defaults."""
    scene = load_scene("one_pinch", ["pull.points=[[0.25,0.75]]", "object.kind=sphere"])
    assert scene["pull"]["points"] == [[0.25, 0.75]]
    assert scene["object"]["kind"] == "sphere"
    assert scene["object"]["radius_m"] == SCHEMA["object"]["radius_m"].default
    assert scene["cloth"]["wetness"] == 0.8  # from the scene file, untouched
    model = build_model(load_scene("one_pinch", ["pull.points=[[0.25,0.75]]", "object.kind=sphere",
                                                 "cloth.resolution=6"]))
    assert model.n_points == 36
    assert [p.uv for p in model.pinches] == [(0.25, 0.75)]


def test_switching_kind_drops_the_old_kinds_keys():
    """wall_dry (plane, tilt 90) switched to a sphere drops tilt_deg instead of rejecting it."""
    assert load_scene("wall_dry")["object"]["tilt_deg"] == 90.0
    scene = load_scene("wall_dry", ["object.kind=sphere"])
    assert scene["object"]["kind"] == "sphere"
    assert scene["object"]["tilt_deg"] == SCHEMA["object"]["tilt_deg"].default
    scene = load_scene("sphere_drape", ["object.kind=plane"])
    assert scene["object"]["kind"] == "plane"


def test_same_kind_override_keeps_the_files_keys():
    """object.kind set to the kind the file already names keeps the file's object keys."""
    assert load_scene("wall_dry", ["object.kind=plane"])["object"]["tilt_deg"] == 90.0


def test_dict_overrides_match_string_overrides():
    """Overrides as a dict give the same scene as the same overrides as --set strings."""
    as_list = load_scene("wall_dry", ["pull.points=[[0.25,0.75]]", "object.kind=sphere", "cloth.wetness=0.5"])
    as_dict = load_scene("wall_dry", {"pull.points": [[0.25, 0.75]], "object.kind": "sphere", "cloth.wetness": 0.5})
    assert as_list == as_dict
    assert as_dict["object"]["kind"] == "sphere" and as_dict["object"]["tilt_deg"] == 0.0


def test_integers_are_accepted_for_float_keys():
    """An integer for a float key (cloth.size_m=1) is accepted and stored as a float."""
    value = load_scene(None, ["cloth.size_m=1"])["cloth"]["size_m"]
    assert value == 1.0 and isinstance(value, float)


def test_bare_word_override_is_a_string():
    """--set object.kind=sphere (no quotes) is read as the string 'sphere'."""
    assert parse_override("object.kind=sphere") == ("object", "kind", "sphere")


def test_every_builtin_scene_validates():
    """Every file in assets/scenes loads without error."""
    for name in list_scenes():
        assert load_scene(name)["_dir"].endswith("scenes")


# --- regressions: bugs found while writing these tests, now fixed -------


def test_kind_switch_keeps_an_earlier_object_override():
    """--set object.radius_m=0.2 --set object.kind=sphere keeps the radius the user asked for."""
    scene = load_scene("one_pinch", ["object.radius_m=0.2", "object.kind=sphere"])
    assert scene["object"]["radius_m"] == 0.2


def test_setting_the_default_kind_keeps_the_files_keys(tmp_path):
    """object.kind=plane on a file that gives tilt_deg but no kind (plane by default) keeps the tilt."""
    path = tmp_path / "tilted.toml"
    path.write_text("[object]\ntilt_deg = 30.0\n")
    assert load_scene(path, ["object.kind=plane"])["object"]["tilt_deg"] == 30.0


@pytest.mark.parametrize("raw", [{"cloth": {"wetness": 10**400}}, {"object": {"kind": "sphere", "center_m": [10**400, 0, 0]}}])
def test_huge_integer_is_a_scene_error(raw):
    """An integer too large for a float is a SceneError, not an OverflowError."""
    with pytest.raises(SceneError):
        validate(raw)


def test_scene_file_that_is_not_utf8(tmp_path):
    """A scene file that is not UTF-8 text is a SceneError naming the file."""
    path = tmp_path / "binary.toml"
    path.write_bytes(b"[cloth]\nwetness = 0.5 # \x80\xff\n")
    with pytest.raises(SceneError, match="binary.toml"):
        load_scene(path)


def test_bare_word_override_may_be_a_file_name():
    """--set object.path=bowl_bump.obj (no quotes) is taken as the string it plainly is."""
    scene = load_scene("mesh_drape", ["object.path=bowl_bump.obj"])
    assert scene["object"]["path"] == "bowl_bump.obj"
