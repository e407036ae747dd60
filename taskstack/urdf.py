"""URDF files as files: their text, the mesh files they name, and edited copies.

The robot's model is Pinocchio's (:mod:`taskstack.robot_model`); nothing here reads a URDF's
kinematics or inertias. What is here is what taskstack does to a robot's *file*, standard library
only:

* :func:`read_urdf_text`: the text, or a TaskError naming the file;
* :func:`resolve_mesh`: a ``<mesh filename>`` to the file it names, as Pinocchio resolves it
  (``package://pkg/rest`` against the robot's package directories, ``file://`` URIs, paths
  relative to the URDF's folder, absolute paths; Pinocchio's resolver is not in its Python API),
  for the simulators that load meshes themselves (MuJoCo);
* :func:`write_variant`: an edited copy (fixed joints, repaired inertias, a simulator's or a
  fault's changes) that every backend loads the same way.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable
from pathlib import Path
from urllib.parse import unquote

from taskstack.errors import TaskError


def read_urdf_text(path: Path, label: str = "") -> str:
    """The text of the URDF file ``path``; TaskError naming the file if it cannot be read."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise TaskError(f"{_prefix(label)}cannot read the URDF {path}: {reason}") from None


def resolve_mesh(
    filename: str, urdf_path: Path, package_dirs: Iterable[Path] = (), label: str = ""
) -> Path:
    """The absolute path of the existing mesh file that a URDF ``<mesh filename>`` names.

    * ``package://pkg/rest``: the first ``dir/pkg/rest`` that exists, ``dir`` in ``package_dirs``
      (``RobotDescription.package_dirs``), in order;
    * ``file:///abs/path`` (percent-escapes decoded) and absolute paths: as they are;
    * any other path: relative to the folder of the URDF ``urdf_path``.

    Raises TaskError naming the URDF, the mesh and the places looked at, if no file exists there.
    """
    urdf_path = Path(urdf_path).absolute()
    if filename.startswith("package://"):
        relative = filename[len("package://") :]
        candidates = [Path(directory) / relative for directory in package_dirs]
        if not candidates:
            raise TaskError(
                f"{_prefix(label)}mesh {filename!r} of {urdf_path} not found: no package "
                "directories to resolve package:// against (RobotDescription.package_dirs)"
            )
    else:
        if filename.startswith("file://"):
            filename = unquote(filename[len("file://") :])
        path = Path(filename)
        candidates = [path if path.is_absolute() else urdf_path.parent / path]
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    raise TaskError(
        f"{_prefix(label)}mesh {filename!r} of {urdf_path} not found; looked at "
        f"{', '.join(str(c) for c in candidates)}"
    )


def write_variant(
    robot_name: str, urdf_path: Path, root: ET.Element, package_dirs: Iterable[Path] = ()
) -> Path:
    """Write the edited URDF ``root`` of the file ``urdf_path`` as a copy every backend loads the
    same way, and return its path: mesh filenames made absolute (the copy lives elsewhere), in a
    per-user folder of the temporary directory, named by a hash of its text (rewritten
    atomically when absent or not what it should be)."""
    import hashlib
    import os
    import tempfile

    dirs = tuple(package_dirs)
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename:  # package:// too: not every simulator is given the package folders
            mesh.set("filename", str(resolve_mesh(filename, urdf_path, dirs)))
    text = ET.tostring(root, encoding="unicode")
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
    user = os.getuid() if hasattr(os, "getuid") else "user"
    folder = Path(tempfile.gettempdir()) / f"taskstack-robots-{user}"
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in robot_name) or "robot"
    path = folder / f"{safe}-{digest}.urdf"
    try:
        current = path.read_text(encoding="utf-8") if path.is_file() else None
    except (OSError, UnicodeDecodeError):
        current = None
    if current != text:
        handle, partial = tempfile.mkstemp(dir=folder, prefix=path.stem, suffix=".tmp")
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(partial, path)  # readers see the old file or the new one, never half
    return path


def _prefix(label: str) -> str:
    return f"{label}: " if label else ""
