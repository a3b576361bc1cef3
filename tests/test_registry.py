"""Controllers by name: the registry hands a factory exactly what the caller gave, refuses an unknown name and a
learned controller without a model in one line each, and lists only the controllers a user can name."""

from __future__ import annotations

import pytest

from bipedbc.control import registry
from bipedbc.core.errors import ConfigError


@pytest.fixture
def probe():
    """A factory registered under two names (one learned, one unlisted) that returns what it was called with."""
    calls = []

    def factory(**kw):
        calls.append(kw)
        return kw
    registry.register("probe_learned", needs_model=True)(factory)
    registry.register("probe_hidden", listed=False)(factory)
    yield calls
    for name in ("probe_learned", "probe_hidden"):
        registry._REGISTRY.pop(name)


def test_a_factory_gets_exactly_what_the_caller_gave(probe):
    got = registry.make_controller("probe_learned", model_dir="m", seed=3, operator="human", human="H", gains=7)
    assert got == {"model_dir": "m", "seed": 3, "operator": "human", "human": "H", "gains": 7}
    assert registry.make_controller("probe_hidden") == {"model_dir": None, "seed": 0, "operator": None,
                                                        "human": None}


def test_unknown_names_and_models_missing_are_one_line_and_hidden_ones_are_not_offered(probe):
    with pytest.raises(ConfigError) as e:
        registry.make_controller("probe_learned")
    assert str(e.value) == "controller probe_learned needs a model directory (dcm/ and w/ from bipedbc train), " \
                           "or 'pretrained'"
    with pytest.raises(ConfigError) as e:
        registry.entry("nosuch")
    assert str(e.value) == f"unknown controller 'nosuch' (choose from {', '.join(registry._REGISTRY)})"
    assert "probe_hidden" in str(e.value)
    names = registry.controller_names()
    assert "probe_learned" in names and "probe_hidden" not in names
    assert registry.entry("probe_learned").needs_model and not registry.entry("probe_hidden").listed
    assert not registry.entry("probe_learned").randomised  # the default
    registry.register("probe_random", randomised=True)(lambda **kw: kw)
    try:
        assert registry.entry("probe_random").randomised and not registry.entry("probe_random").needs_model
    finally:
        registry._REGISTRY.pop("probe_random")
