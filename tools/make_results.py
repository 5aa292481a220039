"""``python -m tools.make_results``: regenerate docs/results.md (see :mod:`tools.results.runner`)."""

from tools.results.runner import main

if __name__ == "__main__":
    main()
