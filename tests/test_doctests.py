"""The docstring examples of every module of the installed package run and say what they show."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import smartbeam_rs

MODULES = sorted(
    name
    for _, name, _ in pkgutil.walk_packages(smartbeam_rs.__path__, prefix="smartbeam_rs.")
    if name != "smartbeam_rs._core"
)


def test_every_module_is_collected():
    assert {"smartbeam_rs.beam", "smartbeam_rs.loads.gusts", "smartbeam_rs.fixed_order"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
