"""Tuning in the browser (``pneutrack tune``): what a setting of the controls computes
(:mod:`~pneutrack.tune.model`, no Bokeh) and the page of one session
(:mod:`~pneutrack.tune.app`). ``docs/tune.md`` describes the page."""
