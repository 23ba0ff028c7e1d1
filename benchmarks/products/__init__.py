"""Scores of a pipeline's survey products against the dataset's truth products
(:mod:`scenegen.products`): :mod:`.dsm` (vertical errors, completeness), :mod:`.ortho`
(planimetric shift), :mod:`.points` (accuracy, completeness, F-score), :mod:`.stats` (the
bounded-memory statistics) and :mod:`.report` (report.md, report.json, the maps)."""
