"""The one-line CLI refusal check shared by the PPO command tests."""


def one_line_error(result, *words):
    """The command failed with exactly one line, click's ``Error: ...``, holding every word."""
    assert result.exit_code != 0
    lines = [ln for ln in result.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:"), result.output
    for w in words:
        assert w in lines[0], lines[0]


def usage_error(result, *words):
    """A usage error (exit status 2, click's usage lines), its ``Error: ...`` line holding every word."""
    assert result.exit_code == 2, result.output
    errors = [ln for ln in result.output.splitlines() if ln.startswith("Error:")]
    assert len(errors) == 1, result.output
    for w in words:
        assert w in errors[0], errors[0]
