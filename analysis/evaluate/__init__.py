"""`knotlog evaluate`: the paper's Table 1 protocol on the indexed dataset, then nested
cross-validation, a paired test, a label-permutation control, learning and
semi-supervised curves, written as report.md, report.json and the index's
`evaluations` table."""
