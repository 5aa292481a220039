"""swatch.errors: the one-line user error and its parameter subtype."""

import pickle

from swatch.errors import ParameterError, SwatchError


def test_parameter_error_is_a_value_error_naming_the_parameter_and_survives_pickling():
    e = ParameterError("tile_batch", "must be ≥ 1, got 0", fix="use tile_batch=1")
    assert isinstance(e, ValueError) and isinstance(e, SwatchError)
    assert str(e) == "tile_batch must be ≥ 1, got 0 — use tile_batch=1"
    back = pickle.loads(pickle.dumps(e))  # as a worker process hands it back
    assert (back.parameter, back.problem, back.fix, str(back)) == (
        e.parameter,
        e.problem,
        e.fix,
        str(e),
    )
