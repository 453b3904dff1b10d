"""Reading and writing the small TOML files of jaxquad (gains, disturbances, sweep configs).

Reading uses the standard library's ``tomllib``; writing covers what these files hold
(tables of numbers, strings, booleans and lists of them, nested tables) with arrays kept
on one line, which is what makes a gains file readable.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any


def load(path: str | Path, what: str) -> dict:
    """Parse a TOML file; errors name the file and say what it should have been."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{what} {str(path)!r}: no such file") from None
    except IsADirectoryError:
        raise ValueError(f"{what} {str(path)!r}: is a folder, not a file") from None
    except OSError as error:
        raise ValueError(f"{what} {str(path)!r}: cannot be read ({error.strerror})") from None
    except UnicodeDecodeError:
        raise ValueError(f"{what} {str(path)!r}: not a text file (not UTF-8)") from None
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{what} {str(path)!r}: not valid TOML ({error})") from None


def _value(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        return ("inf" if x > 0 else "-inf") if math.isinf(x) else repr(x)
    if isinstance(x, str):
        return json.dumps(x)
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_value(v) for v in x) + "]"
    if isinstance(x, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in x.items()) + "}"
    raise TypeError(f"cannot write {type(x).__name__} to TOML")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def dumps(data: dict, _prefix: str = "") -> str:
    """TOML text of a mapping: plain keys first, then one [table] per nested mapping (mappings
    inside lists become inline tables)."""
    plain = [f"{_key(k)} = {_value(v)}\n" for k, v in data.items() if not isinstance(v, dict)]
    text = "".join(plain)
    for key, value in data.items():
        if isinstance(value, dict):
            name = f"{_prefix}{_key(key)}"
            body = dumps(value, f"{name}.")
            text += ("\n" if text else "") + f"[{name}]\n" + body
    return text
