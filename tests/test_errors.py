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


def test_messages_are_capped_and_values_quoted_in_short():
    from swatch.errors import MAX_MESSAGE, excerpt

    e = SwatchError("x" * 100_000 + " tail", path="/data/in.yaml", fix="do this")
    assert len(str(e)) <= MAX_MESSAGE and str(e).startswith("/data/in.yaml: ")
    assert str(e).endswith("do this") and "…" in str(e)
    nested: list = ["lol"] * 9
    for _ in range(8):  # 9^9 strings if it were built whole
        nested = [nested] * 9
    assert len(excerpt(nested)) <= 80
    assert excerpt("short") == "'short'" and excerpt(3.5) == "3.5"
