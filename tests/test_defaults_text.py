"""``mrcontrol defaults`` and ``--help`` read as plain text: no Python names, no reST markup."""

import re

import pytest

from mrcontrol.cli import _parser
from mrcontrol.toml_text import _plain, default_scenario_toml

#: A Python constant's name (MAX_STEPS; P_0, a symbol, is not one), a reST role or a reST literal.
_INTERNAL = re.compile(r"\b[A-Z][A-Z0-9]*_[A-Z][A-Z0-9_]*\b|``|:\w+:`")


def test_the_default_scenario_names_no_python_constant_and_no_markup():
    text = default_scenario_toml()
    assert _INTERNAL.findall(text) == []
    assert "observer of observer" not in " ".join(text.split())
    assert "# float: Run length, s: a whole number of periods, 1 to 1e6. Default 5." in text
    assert "Bead density ρ_r, kg/m³ (1e-3 to 1e5). Default 8000." in text


@pytest.mark.parametrize(("rest", "plain"), [
    (":data:`~mrcontrol.limits.MAX_STEPS`", "1e6"),
    (":data:`MIN_BEAD_RADIUS`", "1e-7"),
    (":data:`~mrcontrol.limits.MAX_SUBSTEPS`", "100"),
    (":data:`~mrcontrol.limits.MAX_FLOW_FREQUENCY`", "5e5"),        # 0.5 / MIN_SAMPLE_TIME (1e-6 s)
    ("(:data:`~mrcontrol.limits.MIN_DENSITY` to :data:`~mrcontrol.limits.MAX_DENSITY`, 1e-3 to 1e5)",
     "(1e-3 to 1e5)"),
    ("(1 to 2, 1 to 3)", "(1 to 2, 1 to 3)"),                       # two different ranges stay
    ("the observer (:mod:`mrcontrol.blocks.observer`)", "the observer (mrcontrol.blocks.observer)"),
    ("below 1 / (2 L), :func:`check_flow_sampling`).", "below 1 / (2 L))."),
    (":data:`NOT_A_LIMIT`", "NOT_A_LIMIT"),
    ("``x``", "x"),
])
def test_plain_reads_rest_as_a_toml_reader_would(rest, plain):
    assert _plain(rest) == plain


def test_every_help_text_is_free_of_rest_markup():
    parser = _parser()
    texts = [parser.format_help()]
    for action in parser._subparsers._group_actions:
        texts += [sub.format_help() for sub in action.choices.values()]
    assert len(texts) >= 9                       # the program and each of its eight commands
    for text in texts:
        assert not re.search(r"``|:\w+:`", text), text
    assert "The mrcontrol command line." in texts[0]
