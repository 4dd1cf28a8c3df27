"""Report of the reproduction: figures, claims, Markdown and self-contained HTML.

Submodules: :mod:`~pneutrack.report.claims` (the paper's claims judged from metrics, no
plotting), :mod:`~pneutrack.report.figures` (matplotlib, imported only when used),
:mod:`~pneutrack.report.markdown` and :mod:`~pneutrack.report.html` (text).
Importing this package imports none of them, so it never loads matplotlib.
"""
