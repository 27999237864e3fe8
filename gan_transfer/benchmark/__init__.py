"""The transfer benchmark: every method of thesis chapter 6 on held-out maps, exact metrics, report."""
