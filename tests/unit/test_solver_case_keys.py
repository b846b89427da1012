"""Solver options reachable from a case file: solver.cell_velocity (and the consistent faces
scheme it selects), solver.poisson_smoother; unset, they leave every case hash as it was."""

import logging

import pytest

from ufvm.case import load_case
from ufvm.case.loader import case_hash
from ufvm.errors import CaseError
from ufvm.loop import Simulation

CASE = "cases/gaussian_vortex/case.toml"


@pytest.fixture(autouse=True)
def _quiet():
    logging.disable(logging.INFO)
    yield
    logging.disable(logging.NOTSET)


def test_cell_velocity_and_poisson_smoother_reach_the_solver():
    c = load_case(CASE, overrides=["solver.cell_velocity=faces", "solver.poisson_smoother=gauss_seidel"])
    s = Simulation(c, None).solver
    assert (s.cell_velocity, s.face_interp, s.pressure_gradient, s.convection_face) == ("faces", "consistent", "fit", "centroid")
    assert s.poisson.smoother == "gauss_seidel"
    assert Simulation(load_case(CASE), None).solver.poisson.smoother == "chebyshev"


def test_unset_keys_keep_the_hash_and_set_keys_change_it():
    h0 = case_hash(load_case(CASE))
    assert case_hash(load_case(CASE, overrides=["solver.cell_velocity=faces"])) != h0
    assert case_hash(load_case(CASE, overrides=["solver.poisson_smoother=gauss_seidel"])) != h0
    from ufvm.case.loader import hashed_view

    # unset, they are not hashed at all: a case hashed before they existed keeps its hash
    solver = hashed_view(load_case(CASE))["solver"]
    assert not {"cell_velocity", "convection_face", "face_fit", "poisson_smoother"} & set(solver)


def test_a_misspelt_choice_names_the_key_and_the_closest_name():
    with pytest.raises(CaseError, match=r"solver\.cell_velocity.*did you mean 'faces'"):
        load_case(CASE, overrides=["solver.cell_velocity=face"])
