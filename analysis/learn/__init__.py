"""What the evaluation, `train` and `predict` share: the labelled dataset read from the
index, the SVM pipeline (block scaling, LIBSVM's linear SVC) and its exact fast path."""
