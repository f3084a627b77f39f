"""The entry points' JAX configuration knobs (``ripjax.cli.entry``): ``RIPJAX_CPU_DEVICES``."""

import pytest
from conftest import run_captured

from ripjax.cli.entry import cpu_devices
from ripjax.errors import InputError


@pytest.mark.parametrize("value,expected", [(None, None), ("", None), ("1", 1), (" 3 ", 3)])
def test_cpu_devices_reads_a_positive_whole_number(monkeypatch, value, expected):
    if value is None:
        monkeypatch.delenv("RIPJAX_CPU_DEVICES", raising=False)
    else:
        monkeypatch.setenv("RIPJAX_CPU_DEVICES", value)
    assert cpu_devices() == expected


@pytest.mark.parametrize("value", ["0", "-2", "two", "1.5"])
def test_a_bad_cpu_device_count_is_refused_in_one_line(monkeypatch, here, value):
    monkeypatch.setenv("RIPJAX_CPU_DEVICES", value)
    with pytest.raises(InputError, match="RIPJAX_CPU_DEVICES must be a positive whole number"):
        cpu_devices()
    ran = run_captured(["sweep", "--poles", "C2", "--points", "3", "--t-final", "0.5", "--out", "o"])
    assert ran.returncode == 2
    assert ran.stderr.strip().splitlines() == [
        f"ripjax sweep: error: RIPJAX_CPU_DEVICES must be a positive whole number of CPU devices, got {value!r}"]
    assert not (here / "o").exists()  # refused before any work


def test_the_designer_refuses_a_bad_cpu_device_count_in_one_line(monkeypatch, capsys):
    pytest.importorskip("bokeh")
    from ripjax.design import main

    monkeypatch.setenv("RIPJAX_CPU_DEVICES", "none")
    assert main(["--no-browser", "--port", "0"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "ripjax design: error: RIPJAX_CPU_DEVICES must be a positive whole number of CPU devices, got 'none'"]
