"""Writers of the generated pages in ``docs/`` (not installed with the
package; run from the repository root as ``python -m tools.NAME``).

They may import anything of :mod:`flapcfd` and :mod:`derivs`; nothing in
``src/`` imports them.
"""
