"""Shared fixtures: catalogue specimens and their trims (computed once)."""

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402

from samara_ctrl.plant import CATALOGUE, specimen, trim  # noqa: E402


@pytest.fixture(scope="session")
def norberg():
    return specimen("norberg")


@pytest.fixture(scope="session")
def norberg_trim(norberg):
    return trim(norberg)


@pytest.fixture(scope="session")
def catalogue_trims():
    return {name: trim(specimen(name)) for name in CATALOGUE}
