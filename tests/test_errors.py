"""Every error the project raises reaches the command line's one-line handler through one root."""

from __future__ import annotations

import ast
import builtins
import importlib
from pathlib import Path

import pytest

from cli.main import main
from robots.errors import ParameterError, ProjectError, UnknownNameError

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("robots", "control", "twin", "learning", "cli")


def _exception_classes() -> list[type[BaseException]]:
    """The exception classes defined in the project's packages, found in their source."""
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text())
            names = [node.name for node in tree.body if isinstance(node, ast.ClassDef) and node.bases]
            if not names:
                continue
            module = importlib.import_module(".".join(path.relative_to(ROOT).with_suffix("").parts))
            for name in names:
                cls = getattr(module, name)
                if isinstance(cls, type) and issubclass(cls, BaseException):
                    found.append(cls)
    return found


def test_every_package_error_derives_from_the_one_project_root():
    classes = _exception_classes()
    # Ctrl-C and SIGTERM unwind as interrupts, not as errors.
    errors = [c for c in classes if not issubclass(c, KeyboardInterrupt)]
    assert len(errors) > 30
    assert [c.__qualname__ for c in errors if not issubclass(c, ProjectError)] == []


@pytest.mark.slow
def test_there_is_one_parameter_error_and_each_areas_own_kind_is_one():
    classes = _exception_classes()
    assert [c for c in classes if c.__name__ == "ParameterError"] == [ParameterError]
    from control.errors import ParameterError as control_parameter
    from learning.errors import InvalidParameterError
    from robots.mico.errors import ConfigError
    from twin.errors import ParameterError as twin_parameter

    assert control_parameter is twin_parameter is ParameterError
    assert issubclass(InvalidParameterError, ParameterError) and issubclass(ConfigError, ParameterError)
    assert issubclass(ParameterError, ValueError) and issubclass(UnknownNameError, ValueError)


@pytest.mark.parametrize("argv, error", [
    (["run", "--robot", "nosuch", "--steps", "1"], "Unknown robot policy 'nosuch'"),  # UnknownNameError
    (["evl-plot", "{tmp}", "--out", "{tmp}.png"], "does not exist"),  # twin's RecordingError
    (["train", "--steps", "5", "--posterior-memory", "99", "--out", "{tmp}"], "posterior_memory must be"),
])
@pytest.mark.slow
def test_a_project_error_ends_a_command_with_one_line_and_code_2(argv, error, tmp_path, capsys):
    code = main([a.replace("{tmp}", str(tmp_path / "nothing")) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith(f"twin {argv[0]}: error: ") and error in err[0]
