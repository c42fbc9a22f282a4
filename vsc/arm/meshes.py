"""Where a URDF's meshes may come from, and vsc's filename handler for yourdfpy.

A mesh URI is resolved as Pinocchio resolves it (:class:`MeshResolver`), and by default
it must lie inside the robot's own folders (:func:`mesh_roots`): meshes are embedded
into shareable files such as ``animation.html``.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from vsc.arm.catalogue import example_robot_data_dirs
from vsc.exceptions import MeshLocationError

_PACKAGE = "package://"
_FILE = "file://"


def _inside(path: str, roots: Sequence[str]) -> bool:
    """Whether ``path`` (after ``realpath``, so symlinks are followed) lies in a root."""
    real = os.path.realpath(path)
    for root in roots:
        try:
            if os.path.commonpath([real, root]) == root:
                return True
        except ValueError:  # different drives
            continue
    return False


@dataclass(frozen=True)
class MeshResolver:
    """vsc's ``filename_handler``: Pinocchio's rule for mesh URIs, confined to ``roots``.

    ``package://NAME/x`` is looked up as ``<dir>/NAME/x`` in each package folder, the
    first existing file winning, as Pinocchio's ``retrieveResourcePath`` does (yourdfpy's
    own handlers look for ``<dir>/x``, dropping NAME, and so can name another file than
    the one Pinocchio loads and embeds). A relative URI is looked up the same way
    without the scheme, ``file://`` and absolute URIs name their file.

    Attributes:
        urdf_path: The URDF file (for the error).
        package_dirs: The folders ``package://`` and relative URIs are looked up in.
        roots: The folders a resolved mesh must lie in (``None``: anywhere).
    """

    urdf_path: Path
    package_dirs: tuple[str, ...]
    roots: tuple[str, ...] | None = None

    def resolve(self, uri: str) -> str:
        """The file a mesh URI names (the first existing candidate, else the first one).

        Args:
            uri: The ``filename`` of a ``<mesh>`` as written in the URDF.

        Returns:
            The path [file system path], not necessarily existing.
        """
        if uri.startswith(_PACKAGE):
            rest = uri[len(_PACKAGE):]
        elif uri.startswith(_FILE):
            return os.path.abspath(uri[len(_FILE):])
        elif os.path.isabs(uri):
            return uri
        else:
            rest = uri
        candidates = [os.path.join(folder, rest) for folder in self.package_dirs]
        for candidate in candidates:
            if os.path.isfile(candidate):
                return candidate
        return os.path.normpath(candidates[0]) if candidates else os.path.abspath(rest)

    def __call__(self, fname: str, link: str = "?") -> str:
        """Resolve a mesh URI and refuse it outside :attr:`roots` (yourdfpy's signature).

        Args:
            fname: The mesh URI.
            link: The link whose visual or collision names it (for the error).

        Returns:
            The resolved path.

        Raises:
            MeshLocationError: If :attr:`roots` is set and the file lies outside them.
        """
        resolved = self.resolve(fname)
        if self.roots is not None and not _inside(resolved, self.roots):
            raise MeshLocationError(self.urdf_path, link, fname, os.path.realpath(resolved),
                                    self.roots)
        return resolved


def mesh_roots(urdf_path: Path, package_dirs: Sequence[str],
               uris: Iterable[str]) -> tuple[str, ...]:
    """The folders whose files a URDF's meshes may be: its own tree and its packages.

    These are the URDF's folder; example-robot-data's ``share`` folder; an ancestor of
    the URDF among the package search folders that holds a ``package.xml`` (a ROS
    package); and for each ``package://NAME/...`` URI the folder ``<dir>/NAME`` it is
    resolved in, when that folder holds the URDF or a ``package.xml``.

    Args:
        urdf_path: The URDF file.
        package_dirs: The package search folders.
        uris: Every mesh URI of the URDF.

    Returns:
        The folders, real paths, without duplicates.
    """
    urdf_dir = os.path.realpath(urdf_path.parent)
    roots = [urdf_dir]
    erd = example_robot_data_dirs()
    if erd:
        roots.append(os.path.realpath(erd[1]))
    for folder in package_dirs:
        real = os.path.realpath(folder)
        if _inside(urdf_dir, [real]) and os.path.isfile(os.path.join(real, "package.xml")):
            roots.append(real)
    for uri in uris:
        if not uri.startswith(_PACKAGE):
            continue
        name = uri[len(_PACKAGE):].split("/", 1)[0]
        if name in ("", ".", ".."):
            continue
        for folder in package_dirs:
            candidate = os.path.realpath(os.path.join(folder, name))
            if os.path.isdir(candidate) and (
                    _inside(urdf_dir, [candidate])
                    or os.path.isfile(os.path.join(candidate, "package.xml"))):
                roots.append(candidate)
    return tuple(dict.fromkeys(roots))


@functools.lru_cache(maxsize=1)
def _mesh_loader():
    import coal  # shipped with Pinocchio

    return coal.CachedMeshLoader()
