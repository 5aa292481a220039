"""docs/results.md: its sections (:mod:`.sections`), runner (:mod:`.runner`, also
``python -m tools.make_results``) and page formatters (:mod:`.formatters`)."""
