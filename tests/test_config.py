"""Config base: typed, validated, TOML-loadable, errors name field and value."""

from dataclasses import dataclass, field

import numpy as np
import pytest

from fsi_core.config import Config, ConfigError, in_range, one_of, positive
from fsi_core.registry import Registry


@dataclass(frozen=True)
class Inner(Config):
    frequency_hz: float = field(default=1.0, metadata={"check": positive})
    damping_ratio: float = field(default=0.0, metadata={"check": in_range(0, 1, hi_open=True)})


@dataclass(frozen=True)
class Outer(Config):
    name: str = "case"
    scheme: str = field(default="rk4", metadata={"check": one_of("rk4", "newmark")})
    steps: int = 10
    inner: Inner = field(default_factory=Inner)


def test_defaults_and_roundtrip():
    c = Outer()
    assert c.inner.frequency_hz == 1.0
    d = c.to_dict()
    assert d == {"name": "case", "scheme": "rk4", "steps": 10,
                 "inner": {"frequency_hz": 1.0, "damping_ratio": 0.0}}
    assert Outer.from_dict(d) == c


def test_int_coerced_to_float():
    assert Inner(frequency_hz=2).frequency_hz == 2.0
    assert isinstance(Inner(frequency_hz=2).frequency_hz, float)


@pytest.mark.parametrize("kw, needle", [
    ({"frequency_hz": -1.0}, "frequency_hz = -1.0"),
    ({"frequency_hz": float("nan")}, "frequency_hz = nan"),
    ({"damping_ratio": 1.0}, "damping_ratio = 1.0"),
    ({"damping_ratio": -0.1}, "damping_ratio = -0.1"),
])
def test_invalid_values_name_field_and_value(kw, needle):
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.")):
        Inner(**kw)


def test_unknown_key_and_nested_path(tmp_path):
    p = tmp_path / "case.toml"
    p.write_text('scheme = "rk4"\n[inner]\nfrequncy_hz = 3.0\n')
    with pytest.raises(ConfigError, match=r"Outer\.inner: unknown key 'frequncy_hz'"):
        Outer.from_toml(p)
    p.write_text('[inner]\nfrequency_hz = -3.0\n')
    with pytest.raises(ConfigError, match=r"Outer\.inner\.frequency_hz = -3\.0"):
        Outer.from_toml(p)
    p.write_text('scheme = "euler"\n')
    with pytest.raises(ConfigError, match="scheme = 'euler'"):
        Outer.from_toml(p)
    p.write_text('steps = "ten"\n')
    with pytest.raises(ConfigError, match="steps: expected an integer"):
        Outer.from_toml(p)


def test_toml_section(tmp_path):
    p = tmp_path / "case.toml"
    p.write_text('[structure]\nfrequency_hz = 2.5\ndamping_ratio = 0.02\n')
    c = Inner.from_toml(p, section="structure")
    assert (c.frequency_hz, c.damping_ratio) == (2.5, 0.02)
    with pytest.raises(ConfigError, match=r"missing section \[fluid\]"):
        Inner.from_toml(p, section="fluid")


def test_registry_lookup_and_errors():
    reg = Registry("limiter")
    reg.add("a", 1)

    @reg.register("b")
    def b():
        return 2

    assert reg.get("b")() == 2 and reg.names() == ["a", "b"]
    with pytest.raises(KeyError, match="unknown limiter 'c'"):
        reg.get("c")
    with pytest.raises(ValueError, match="already registered"):
        reg.add("a", 3)
    assert np.array_equal(np.array(list(reg)), np.array(["a", "b"]))
