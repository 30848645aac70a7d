import subprocess
import sys

import pytest

from navlit import config


@pytest.mark.parametrize("value,expected", [("1", True), ("yes", True), ("0", False), ("", False),
                                            ("false", False), ("OFF", False)])
def test_quick_flag_read_from_environment(value, expected):
    code = "from navlit import config; print(config.QUICK, config.pick(full='F', quick='Q'))"
    out = subprocess.run([sys.executable, "-c", code], env={"NAVLIT_QUICK": value, "PATH": ""},
                         capture_output=True, text=True, check=True).stdout.split()
    assert out == [str(expected), "Q" if expected else "F"]


def test_pick_requires_both_keywords():
    with pytest.raises(TypeError):
        config.pick(1, 2)
    assert config.pick(full=10, quick=1) == (1 if config.QUICK else 10)


def test_results_path_and_seed():
    p = config.results_path("intro", "gridnav.json")
    assert p.parts[-3:] == ("results", "intro", "gridnav.json")
    assert isinstance(config.SEED, int)
    assert config.rng().integers(1 << 30) == config.rng().integers(1 << 30)
    for bad in ("", "../x", ".hidden"):
        with pytest.raises(ValueError, match="chapter"):
            config.results_path(bad, "a.json")
