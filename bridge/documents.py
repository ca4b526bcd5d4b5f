"""User files read as documents (scenario JSON, sweep specs and law files in TOML): one place
turns a file that cannot be read or parsed into the caller's error, naming the file."""

import json
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

_FORMATS: dict[str, tuple[Callable[[str], Any], type[ValueError], str]] = {
    "json": (json.loads, json.JSONDecodeError, "JSON"),
    "toml": (tomllib.loads, tomllib.TOMLDecodeError, "TOML")}


def read_document(path: Path, what: str, error: type[Exception], fmt: str) -> Any:
    """``path`` parsed as ``fmt`` ("json" or "toml"); ``error`` says "cannot read {what}
    {path}" or "{what} {path} is not valid {format}"."""
    parse, malformed, name = _FORMATS[fmt]
    try:
        return parse(path.read_text())
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror}") from None
    except malformed as exc:
        raise error(f"{what} {path} is not valid {name}: {exc}") from None
