"""What a tuning run reads, by content: the tune config and every file it names (the training
and validation sweeps, the gains and disturbance files each of those names, the start gains),
each as a SHA-256 of its bytes. A checkpoint stores them, so a resumed run that would read a
changed input is refused, naming the file."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from jaxquad.io import toml_io
from jaxquad.tune.config import TuneConfig


def _digest(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as error:
        raise ValueError(f"{str(path)!r}: cannot be read ({error.strerror})") from None


def input_files(config: TuneConfig) -> dict[str, Path]:
    """Each file the run reads, by role: 'train', 'train.gains', 'validation', 'start', ..."""
    files = {}
    for role, relative in (("train", config.train), ("validation", config.validation)):
        path = config.resolve(relative)
        files[role] = path
        data = toml_io.load(path, f"{role} sweep config")
        for key in ("gains", "disturbance"):
            if isinstance(data.get(key), str):
                files[f"{role}.{key}"] = path.parent / data[key]
    if config.start is not None:
        files["start"] = config.resolve(config.start)
    if config.adversarial is not None:
        files["adversarial.attack"] = config.resolve(config.adversarial.attack)
    return files


def digests(config: TuneConfig) -> dict[str, str]:
    """The SHA-256 of the config's canonical JSON ('config') and of each input file, by role."""
    out = {"config": hashlib.sha256(config.model_dump_json().encode()).hexdigest()}
    return out | {role: _digest(path) for role, path in input_files(config).items()}


def run_hash(inputs: dict[str, str]) -> str:
    """One hash of all the inputs."""
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def changed(saved: dict[str, str], now: dict[str, str], config: TuneConfig) -> str:
    """What differs between the inputs a checkpoint was written from and those of now, in words."""
    files = input_files(config)
    roles = sorted(set(saved) | set(now), key=lambda r: (r != "config", r))
    for role in roles:
        if saved.get(role) != now.get(role):
            if role == "config":
                return "the tune config's settings changed"
            where = f" {str(files[role])!r}" if role in files else ""
            verb = "is new" if role not in saved else "is gone" if role not in now else "changed"
            return f"the {role} file{where} {verb}"
    return "the inputs changed"
