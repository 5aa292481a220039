"""Scripts that make the repository's research reports and documents, run from the repository
root as modules (``python -m tools.prior_report``); the product's one entry point is ``swatch``.

* :mod:`tools.prior_report`: a pre-trained prior against trivial predictors;
* :mod:`tools.synth_stats`: statistics of procedural materials against real ones.
"""
