"""One readable line, with the line and column, from a YAML syntax error.

PyYAML's messages span several lines (the context, a caret drawing, the problem); a user needs
``line 7 column 3: mapping values are not allowed here``. Line and column are 1-based, as in an
editor.
"""

from __future__ import annotations

import yaml


def yaml_problem(exc: BaseException) -> str:
    """``"line L column C: <problem>"`` for a :class:`yaml.MarkedYAMLError`, else its first line.

    A :class:`UnicodeDecodeError` (a binary file) reads as ``"not UTF-8 text (byte N)"``.
    """
    if isinstance(exc, UnicodeDecodeError):
        return f"not UTF-8 text (byte {exc.start})"
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "syntax error"
        if mark is not None:
            return f"line {mark.line + 1} column {mark.column + 1}: {problem}"
        return str(problem)
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
