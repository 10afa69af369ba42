"""The Khronos glTF validator (npm `gltf-validator`, run with node) on a written GLB."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

from jaxlm.contracts.errors import JaxlmError

# Where scripts/setup.sh installs it: <repository>/.node/node_modules/gltf-validator.
SETUP_VALIDATOR = Path(__file__).resolve().parents[2] / ".node" / "node_modules" / "gltf-validator"
VALIDATOR_ENV = "JAXLM_GLTF_VALIDATOR"   # another install folder of the npm package
ERROR_SEVERITY = 0                       # the validator's severities: 0 error, 1 warning, 2 info, 3 hint


@dataclass(frozen=True)
class Validation:
    """What the validator said: counts per severity, the issues' messages ("code: message
    (JSON pointer)") and, of those, the errors'."""

    errors: int
    warnings: int
    infos: int
    messages: tuple[str, ...]
    error_messages: tuple[str, ...] = ()


def find_validator() -> tuple[str, Path] | None:
    """(node executable, gltf-validator package folder), or None when either is missing."""
    node = shutil.which("node")
    package = Path(os.environ.get(VALIDATOR_ENV) or SETUP_VALIDATOR)
    if node is None or not (package / "package.json").is_file():
        return None
    return node, package


def require_validator() -> tuple[str, Path]:
    """find_validator's answer, or JaxlmError saying how to install the validator."""
    found = find_validator()
    if found is None:
        raise JaxlmError(f"the glTF validator is not installed (node and {SETUP_VALIDATOR}, or ${VALIDATOR_ENV}); "
                         "run scripts/setup.sh")
    return found


def validate_glb(path: str | os.PathLike, timeout: float = 120.0) -> Validation:
    """Run the validator on `path`. JaxlmError when it is not installed (scripts/setup.sh)
    or fails to run; the issues it finds are returned, not raised."""
    node, package = require_validator()
    script = files("jaxlm.exporting").joinpath("validate.js")
    try:
        done = subprocess.run([node, str(script), str(package), str(path)], capture_output=True, text=True,
                              timeout=timeout)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise JaxlmError(f"the glTF validator did not run ({e})") from None
    if done.returncode != 0:
        raise JaxlmError(f"the glTF validator failed: {done.stderr.strip()[:300]}")
    report = json.loads(done.stdout)
    issues = report["issues"]
    text = [f"{m['code']}: {m['message']} ({m.get('pointer', '')})" for m in issues["messages"]]
    errors = [t for t, m in zip(text, issues["messages"]) if m.get("severity") == ERROR_SEVERITY]
    return Validation(issues["numErrors"], issues["numWarnings"], issues["numInfos"], tuple(text), tuple(errors))
