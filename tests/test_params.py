import math

import pytest

from ewip_bullet import EWIPParams


def test_defaults_are_the_papers_table_1():
    p = EWIPParams()
    assert (p.ground_friction, p.wheel_radius, p.wheel_mass) == (0.6, 0.1, 0.25)
    assert (p.link_length_min, p.link_length_max) == (0.25, 0.5)
    assert (p.bob_radius, p.bob_mass) == (0.05, 0.125)
    assert p.wheel_inertia == pytest.approx(0.5 * 0.25 * 0.1**2)  # solid disc
    assert p.bob_inertia == pytest.approx(0.4 * 0.125 * 0.05**2)  # solid sphere


@pytest.mark.parametrize(
    "field, value",
    [("wheel_mass", 0.0), ("bob_mass", -1.0), ("wheel_radius", 0.0), ("bob_radius", -0.01), ("rod_mass", 0.0),
     ("ground_friction", -0.1), ("tau_max", 0.0), ("gravity", math.nan), ("wheel_mass", math.inf),
     ("link_length_min", 0.5), ("link_length_nominal", 0.6), ("wheel_radius", "0.1"), ("bob_mass", True)],
)
def test_invalid_values_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        EWIPParams(**{field: value})


def test_min_link_length_must_be_below_max():
    with pytest.raises(ValueError, match="link_length_min"):
        EWIPParams(link_length_min=0.4, link_length_max=0.4, link_length_nominal=0.4)


def test_replace_validates_and_rejects_unknown_fields():
    assert EWIPParams().replace(bob_mass=0.15).bob_mass == 0.15
    with pytest.raises(ValueError, match="bob_mas"):
        EWIPParams().replace(bob_mas=0.15)
    with pytest.raises(ValueError, match="bob_mass"):
        EWIPParams().replace(bob_mass=-0.15)


def test_params_are_frozen():
    with pytest.raises(AttributeError):
        EWIPParams().wheel_mass = 1.0  # type: ignore[misc]
