"""Checks shared by the command-line tests: a bad input is one line."""


def one_line_error(capsys, *needles) -> str:
    """The captured stderr, checked to be one ``locad: error:`` line holding ``needles``."""
    err = capsys.readouterr().err
    assert err.startswith("locad: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)
    return err
