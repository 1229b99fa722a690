# One benchmark program per stage; each prints a table. Results: bench/RESULTS.md.
