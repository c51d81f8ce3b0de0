"""The version of derivs (one place, read by the package, its files'
provenance and its JSON summaries)."""

__version__ = "0.1.0"

#: Version of the JSON summaries' layout (``derivs run --json``,
#: ``derivs analyze --json``).
SUMMARY_VERSION = 2


def summary_header(kind: str) -> dict[str, object]:
    """The first keys of every JSON summary: what it is and who wrote it."""
    return {"format": kind, "format_version": SUMMARY_VERSION, "creator": "derivs",
            "creator_version": __version__,
            "gain_convention": "c = +K x (python-control: u = -K x)",
            "angle_unit": "rad, except keys ending in _deg"}
