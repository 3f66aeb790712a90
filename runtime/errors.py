"""The project's own error types. The CLI turns them into one line and exit code 2."""

from __future__ import annotations

from pathlib import Path


class BigeError(Exception):
    """Any problem bige can explain to the user in one line (bad input, missing extra, ...)."""


class MotionFileError(BigeError):
    """A motion or storage file that cannot be read: names the file, the line and the problem."""

    def __init__(self, path: str | Path, problem: str, line: int | None = None) -> None:
        self.path = str(path)
        self.line = line
        self.problem = problem
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {problem}")


class MissingExtraError(BigeError):
    """An optional dependency is not installed."""

    def __init__(self, module: str, extra: str) -> None:
        super().__init__(
            f"this needs the '{module}' package: install it with  pip install 'bige[{extra}]'"
        )


def require(module: str, extra: str) -> None:
    """Raise MissingExtraError if `module` cannot be imported (without importing it twice)."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise MissingExtraError(module, extra)
