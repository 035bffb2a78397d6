import copy

import numpy as np
import pytest
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.params import ParameterError


@pytest.fixture(scope="module")
def raw():
    return OmavParams.reference().to_dict()


def test_reference_round_trips_through_toml(tmp_path):
    ref = OmavParams.reference()
    path = tmp_path / "omav.toml"
    ref.to_toml(path)
    again = OmavParams.from_toml(path)
    np.testing.assert_array_equal(again.vector(), ref.vector())
    assert again.mismatch == ref.mismatch
    assert ref.mass == 4.0  # the thesis's 4 kg


@pytest.mark.parametrize(
    ("table", "key", "value", "field"),
    [
        ("vehicle", "mass_kg", -1.0, "vehicle.mass_kg"),
        (
            "vehicle",
            "inertia_kg_m2",
            [[0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.3]],
            "vehicle.inertia_kg_m2",
        ),
        ("vehicle", "arm_length_m", 0.0, "vehicle.arm_length_m"),
        # the allocation's A A^T would be singular or overflow
        ("vehicle", "arm_length_m", 1e-300, "vehicle.arm_length_m"),
        ("vehicle", "arm_length_m", 1e308, "vehicle.arm_length_m"),
        ("actuators", "thrust_max_N", 0.2, "actuators.thrust_max_N"),
        ("actuators", "thrust_max_N", 3.0, "actuators.thrust_max_N"),
        ("actuators", "tilt_min_rad", -4.0, "actuators.tilt_min_rad"),
        ("actuators", "torque_coefficient_m", float("nan"), "actuators.torque_coefficient_m"),
        ("mismatch", "lower_rotor_thrust_ratio", 1.5, "mismatch.lower_rotor_thrust_ratio"),
        ("vehicle", "mass_typo_kg", 1.0, "vehicle.mass_typo_kg"),
    ],
)
def test_invalid_fields_are_named(raw, table, key, value, field):
    data = copy.deepcopy(raw)
    data[table][key] = value
    with pytest.raises(ParameterError) as info:
        OmavParams.from_dict(data)
    assert info.value.field == field


def test_missing_field_is_reported(raw):
    data = copy.deepcopy(raw)
    del data["actuators"]["tilt_rate_max_rad_s"]
    with pytest.raises(ParameterError, match="actuators.tilt_rate_max_rad_s"):
        OmavParams.from_dict(data)
