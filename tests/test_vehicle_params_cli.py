"""``omnispin VEHICLE params``: the reference file as shipped, or a changed and validated one."""

import json
from importlib import resources

import pytest
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.monospinner import MonospinnerParams
from omnispin.toolbox.omav import OmavParams

VEHICLES = [("omav", OmavParams, "vehicle.mass_kg", 7.0, "mass"),
            ("monospinner", MonospinnerParams, "vehicle.mass_kg", 0.25, "mass")]  # fmt: skip


@pytest.mark.parametrize(("group", "kind", "key", "value", "field"), VEHICLES)
def test_without_options_the_shipped_file_is_printed_as_it_is(capsys, group, kind, key, value,
                                                              field):  # fmt: skip
    assert main([group, "params"]) == 0
    shipped = resources.files("omnispin.toolbox.data").joinpath(kind.REFERENCE_FILE)
    assert capsys.readouterr().out == shipped.read_text(encoding="utf-8")


@pytest.mark.parametrize(("group", "kind", "key", "value", "field"), VEHICLES)
def test_a_changed_file_reads_back_as_the_changed_vehicle(capsys, tmp_path, group, kind, key,
                                                          value, field):  # fmt: skip
    out = tmp_path / "variant.toml"
    assert main([group, "params", "--set", f"{key}={value}", "--out", str(out)]) == 0
    expected = kind.reference().replace(**{field: value})
    assert kind.from_toml(out) == expected
    assert out.read_text().startswith(f"# {kind.VEHICLE_TYPE} parameters: the reference vehicle")
    # Nothing is lost: an existing file is kept unless --force.
    assert main([group, "params", "--set", f"{key}={2 * value}", "--out", str(out)]) == 2
    assert kind.from_toml(out) == expected
    assert main([group, "params", "--params", str(out), "--set", "vehicle.name=twice",
                 "--out", str(out), "--force"]) == 0  # fmt: skip
    assert kind.from_toml(out) == expected.replace(name="twice")
    capsys.readouterr()
    assert main([group, "params", "--params", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(
        expected.replace(name="twice").to_dict()))  # fmt: skip


@pytest.mark.parametrize(
    ("setting", "message"),
    [("vehicle.mass_kg=-1", "vehicle.mass_kg: must be > 0"),
     ("vehicle.mass=1", "vehicle.mass: is not a known field"),
     ("wings.span_m=1", "wings: is not a known table"),
     ("mass_kg=1", "mass_kg: must be TABLE.KEY"),
     ("vehicle.mass_kg", "--set: must be TABLE.KEY=VALUE")],
)  # fmt: skip
def test_bad_settings_are_named(capsys, setting, message):
    assert main(["omav", "params", "--set", setting]) == 2
    err = capsys.readouterr().err
    assert f"omnispin: error: {message}" in err and "Traceback" not in err
