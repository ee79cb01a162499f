"""The one command-line layer of every `python -m laelaps_dmc.<tool>`: absl flags, one error style, one help style.

    from laelaps_dmc import cli
    flags.DEFINE_integer("episodes", 10, "Episodes per policy.")

    def main(argv):
        cli.no_positional_args(argv)
        cli.check(FLAGS.episodes >= 1, "episodes", FLAGS.episodes, "an integer >= 1")
        ...

    if __name__ == "__main__":
        cli.run(main)

(or, with `define_flags(fv)` and `run(f)` in the tool, `cli.run_tool(define_flags, run)`). An output file flag
goes through `output_file`, which creates its missing parent directories (every tool that writes a file does so).

What `run` adds to `absl.app.run`:
  * `--help` prints the tool's flags and exits 0 (absl exits 1);
  * a `FlagError`, `ValueError` or `FileNotFoundError` from `main` prints one line,
    `python -m laelaps_dmc.<tool>: error: <message>`, to stderr and exits 2 (no traceback): the message names the
    bad value and what is allowed;
  * an integer returned by `main` is the exit status;
  * a `versions.VersionMismatchWarning` prints as one line too, `python -m laelaps_dmc.<tool>: warning: <message>`.
"""

from __future__ import annotations

import json
import os
import sys
import warnings
from typing import Any, Callable, Dict, Optional, Sequence

from absl import app, flags

#: Exit status of a refused command line or input file (as argparse).
USAGE_EXIT = 2


class FlagError(ValueError):
    """A bad flag value or input file; reported as one line without a traceback."""


def tool_name(argv0: Optional[str] = None) -> str:
    """`python -m laelaps_dmc.train` for argv[0] = .../laelaps_dmc/train.py."""
    argv0 = argv0 if argv0 is not None else (sys.argv[0] if sys.argv else "laelaps_dmc")
    module = os.path.splitext(os.path.basename(argv0))[0]
    return f"python -m laelaps_dmc.{module}" if module not in ("", "-c", "__main__") else "laelaps_dmc"


def check(condition: bool, flag: str, value: Any, allowed: str) -> None:
    """Raises FlagError `--flag=value: allowed is <allowed>` unless `condition` holds."""
    if not condition:
        raise FlagError(f"--{flag}={value!r} is not allowed; expected {allowed}")


def no_positional_args(argv: Sequence[str], allowed: int = 0) -> list:
    """The positional arguments after the program name; FlagError when there are more than `allowed`."""
    rest = list(argv[1:])
    if len(rest) > allowed:
        raise FlagError(f"unexpected arguments: {' '.join(rest[allowed:])} (flags start with --; see --help)")
    return rest


def json_dict(flag: str, text: str) -> Dict[str, Any]:
    """Parses a flag holding a JSON object, e.g. --task_kwargs '{"time_limit": 5.0}'."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise FlagError(f"--{flag} is not valid JSON ({e}): {text!r}") from None
    if not isinstance(value, dict):
        raise FlagError(f"--{flag} must be a JSON object (dict), got {text!r}")
    return value


def int_list(flag: str, values: Sequence[str], minimum: int = 1) -> list:
    """A comma-separated list flag as integers >= `minimum`."""
    try:
        out = [int(v) for v in values]
    except (TypeError, ValueError):
        raise FlagError(f"--{flag}={','.join(map(str, values))!r}: expected integers separated by commas") from None
    if not out or min(out) < minimum:
        raise FlagError(f"--{flag}={','.join(map(str, values))!r}: expected integers >= {minimum}")
    return out


def output_file(flag: str, path: str) -> str:
    """`path` of an output-file flag with its missing parent directories created: the one convention of every tool
    that writes a file. FlagError, naming the flag, when `path` is a directory or a parent cannot be made (a file
    in the way, no permission)."""
    path = os.fspath(path)
    check(not os.path.isdir(path), flag, path, "a file name, not a directory")
    parent = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(parent, exist_ok=True)
    except OSError as e:
        raise FlagError(f"--{flag}={path!r}: cannot create its directory {parent} ({e.strerror})") from None
    return path


def _print_help_and_exit() -> None:
    main_module = sys.modules.get("__main__")
    doc = (getattr(main_module, "__doc__", None) or "").strip()
    try:
        if doc:
            print(doc + "\n")
        print(flags.FLAGS.main_module_help())
        sys.stdout.flush()
    except BrokenPipeError:  # `--help | head`: the reader stopped early, which is fine
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    sys.exit(0)


def _parse_flags(argv: list) -> list:
    """absl's flag parsing, with a bad flag reported as one line and exit status 2 (absl: a banner and 1)."""
    try:
        return flags.FLAGS(argv)
    except flags.Error as e:
        print(f"{tool_name(argv[0])}: error: {e}", file=sys.stderr, flush=True)
        sys.exit(USAGE_EXIT)


def run_tool(define_flags: Callable, run_flags: Callable, positional: int = 0) -> None:
    """The `__main__` of a tool: its flags defined on absl's FLAGS, then `run_flags(FLAGS, *positional_args)`.

    A tool module keeps `define_flags(fv)` and `run(f, ...)` (tests call them on a fresh `flags.FlagValues`); its
    last lines are `if __name__ == "__main__": cli.run_tool(define_flags, run)`.
    """
    define_flags(flags.FLAGS)

    def main(argv):
        return run_flags(flags.FLAGS, *no_positional_args(argv, allowed=positional))

    run(main)


def _one_line_warnings(prog: str) -> None:
    """The version warning as one line in the errors' style; every other warning keeps Python's format (file, line
    and source line), which says where a library's deprecation comes from."""
    from laelaps_dmc.versions import VersionMismatchWarning
    python_format = warnings.formatwarning

    def formatwarning(message, category, filename, lineno, line=None):
        if issubclass(category, VersionMismatchWarning):
            return f"{prog}: warning: {message}\n"
        return python_format(message, category, filename, lineno, line)

    warnings.formatwarning = formatwarning


def run(main: Callable[[list], Optional[int]], argv: Optional[Sequence[str]] = None) -> None:
    """`absl.app.run(main)` with `--help` exiting 0 and errors as one line with exit status 2."""
    argv = list(sys.argv if argv is None else argv)
    _one_line_warnings(tool_name(argv[0]))
    if any(a in ("--help", "-h", "--helpshort", "-?", "--helpfull") for a in argv[1:]):
        _print_help_and_exit()

    def _main(args):
        try:
            status = main(args)
        except (FlagError, ValueError, FileNotFoundError) as e:
            print(f"{tool_name(argv[0])}: error: {e}", file=sys.stderr, flush=True)
            sys.exit(USAGE_EXIT)
        sys.exit(int(status or 0))

    app.run(_main, argv=argv, flags_parser=_parse_flags)
