"""The installed version of cableid (kept apart from the face so that no module inside the
package needs to import :mod:`cableid` itself)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("cableid")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
