"""One contract for every vehicle's parameter type (the template of omnispin.toolbox.params)."""

import dataclasses

import numpy as np
import pytest
from omnispin.toolbox.monospinner import MonospinnerParams
from omnispin.toolbox.omav import OmavParams
from omnispin.toolbox.params import ParameterError, VehicleParams, file_key

VEHICLES = [MonospinnerParams, OmavParams]


def _specs(kind):
    return [(f.name, f.metadata["spec"]) for f in dataclasses.fields(kind) if "spec" in f.metadata]


@pytest.mark.parametrize("kind", VEHICLES)
def test_reference_round_trips_through_toml(kind, tmp_path):
    ref = kind.reference()
    assert isinstance(ref, VehicleParams)
    path = tmp_path / "vehicle.toml"
    ref.to_toml(path, header="written by the contract test")
    again = kind.from_toml(path)
    assert again == ref
    np.testing.assert_array_equal(again.vector(), ref.vector())
    assert again.vector().shape == (len(kind.LAYOUT),)


@pytest.mark.parametrize("kind", VEHICLES)
def test_file_keys_follow_the_unit_rule(kind):
    data = kind.reference().to_dict()
    assert data["vehicle"]["type"] == kind.VEHICLE_TYPE
    for name, spec in _specs(kind):
        if spec.nested or spec.table == "provenance":
            continue
        key = file_key(name, spec)
        assert key == (f"{name}_{spec.unit}" if spec.unit else name)
        value = getattr(kind.reference(), name)
        if value is not None:
            assert key in data[spec.table], key


@pytest.mark.parametrize("kind", VEHICLES)
def test_replace_validates_every_number(kind):
    ref = kind.reference()
    for name, spec in _specs(kind):
        value = getattr(ref, name)
        if spec.nested or not isinstance(value, float):
            continue
        with pytest.raises(ParameterError) as info:
            ref.replace(**{name: float("nan")})
        assert info.value.field == f"{spec.table}.{file_key(name, spec)}"


@pytest.mark.parametrize("kind", VEHICLES)
def test_unknown_and_missing_fields_are_named(kind):
    data = kind.reference().to_dict()
    data["vehicle"]["mass_typo_kg"] = 1.0
    with pytest.raises(ParameterError, match="vehicle.mass_typo_kg"):
        kind.from_dict(data)
    data = kind.reference().to_dict()
    del data["vehicle"]["mass_kg"]
    with pytest.raises(ParameterError, match="vehicle.mass_kg: is required"):
        kind.from_dict(data)


@pytest.mark.parametrize(("kind", "other"), [VEHICLES, VEHICLES[::-1]])
def test_a_file_of_the_other_vehicle_names_vehicle_type(kind, other, tmp_path):
    path = tmp_path / "other.toml"
    other.reference().to_toml(path)
    with pytest.raises(ParameterError) as info:
        kind.from_toml(path)
    assert info.value.field == "vehicle.type"
    assert other.VEHICLE_TYPE in info.value.constraint


@pytest.mark.parametrize("kind", VEHICLES)
def test_numbers_of_numpy_and_of_toml_integers_beyond_a_double(kind):
    ref = kind.reference()
    again = ref.replace(mass=np.float32(ref.mass), gravity=np.int64(10))
    assert again.mass == pytest.approx(ref.mass) and again.gravity == 10.0
    data = ref.to_dict()
    data["vehicle"]["mass_kg"] = 10**400  # TOML reads it as an integer
    with pytest.raises(ParameterError) as info:
        kind.from_dict(data)
    assert (info.value.field, info.value.constraint) == ("vehicle.mass_kg", "must be finite")


@pytest.mark.parametrize("kind", VEHICLES)
def test_provenance_that_is_not_a_table_is_named(kind):
    data = kind.reference().to_dict()
    data["provenance"] = "measured"
    with pytest.raises(ParameterError) as info:
        kind.from_dict(data)
    assert info.value.field == "provenance"


@pytest.mark.parametrize("kind", VEHICLES)
def test_a_mapping_without_a_name_takes_the_default_name(kind):
    data = kind.reference().to_dict()
    del data["vehicle"]["name"]
    default = next(f.default for f in dataclasses.fields(kind) if f.name == "name")
    assert kind.from_dict(data).name == default
