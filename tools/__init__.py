"""Scripts that make the repository's documents and research reports, run from the repository
root as modules (``python -m tools.make_results``); the product's one entry point is ``swatch``.

* :mod:`tools.make_results`: docs/results.md, every table and figure of it (the package
  :mod:`tools.results`: its sections, runner and formatters);
* :mod:`tools.write_benchmarks_doc`: docs/benchmarks.md from the benchmark JSON files;
* :mod:`tools.prior_report`: a pre-trained prior against trivial predictors;
* :mod:`tools.synth_stats`: statistics of procedural materials against real ones.
"""
