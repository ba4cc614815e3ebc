"""Override values typed on the command line are read as a user means them."""

import pytest

from seatctl.config import load_config
from seatctl.errors import ConfigError


@pytest.mark.parametrize("text", ["1e6", "1E6", "1.0e6", "+1e+6", "1000000"])
def test_exponent_without_a_dot_is_a_number(text: str) -> None:
    # YAML 1.1 reads "1e6" as a string; a float key must take it as the number it is.
    config = load_config(None, [f"controller.predict_filter_hz={text}"])
    assert config.controller.predict_filter_hz == 1e6


@pytest.mark.parametrize("text", ["e6", "1e", "fast", "1e6Hz"])
def test_text_that_is_not_a_number_is_refused_naming_the_key(text: str) -> None:
    with pytest.raises(ConfigError, match=r"predict_filter_hz.*expected a number"):
        load_config(None, [f"controller.predict_filter_hz={text}"])
