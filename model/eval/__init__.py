"""Evaluation (paper 4.2) and offline transfer.

classifiers.py  content / style classifiers + motion feature extractor, trained once and cached
metrics.py      FMD, KMD, Diversity, accuracies, foot skating, jerk, seam jerk ratio
evaluate.py     validation transfer pairs, any transfer function scored beside the baselines; `umsd eval`
transfer.py     BVH in, stylised BVH out with a checkpoint; `umsd transfer`
viz.py          content | style example | result PNG
"""
